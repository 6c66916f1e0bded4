"""Build a controller by name from options: the one place CLI, simulation and ROS nodes get one."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from railmpc_core.controllers.base import Controller
from railmpc_core.controllers.passive import passive
from railmpc_core.controllers.skyhook import DEFAULT_CORNER, DEFAULT_GAIN, ideal_skyhook, practical_skyhook
from railmpc_core.errors import ConfigError
from railmpc_core.params import VehicleParams
from railmpc_core.sensors import SensorConfig, load_sensors

if TYPE_CHECKING:
    from railmpc_core.actuator import ActuatorParams
    from railmpc_core.controllers.mpc import MpcConfig

CONTROLLER_NAMES = ("passive", "skyhook", "mpc")
STATE_SOURCES = ("full", "estimated")


@dataclass(frozen=True)
class ControllerOptions:
    """Controller settings. skyhook_corner_hz = 0 selects the ideal skyhook (state feedback); mpc None
    is the paper's best row with constraints off (railmpc_core.controllers.mpc.MpcConfig defaults).
    state_source "estimated" runs the law from the sensors `sensors` (None: data/sensors.yaml) through the
    Kalman filter with `delay_model` (railmpc_core.estimator); the skyhook is then the ideal law on the
    estimated velocities (the estimate replaces the practical skyhook's leaky integrator). design_actuator
    (mpc only): the unconstrained LMI-MPC gain designed with these actuators (a first-order lag) in its model
    (railmpc_core.controllers.actuator_aware). realtime_max_gain_age (mpc): the real-time MPC, its SDPs in a
    process of their own and only certified gains applied (railmpc_core.controllers.mpc_realtime), with this
    age limit in samples; None solves the LMI inline at every step (exact, as `railmpc simulate`)."""

    skyhook_gain: float = DEFAULT_GAIN  # N s/m per end
    skyhook_corner_hz: float = DEFAULT_CORNER  # Hz, leaky-integrator corner of the practical skyhook
    mpc: MpcConfig | None = None
    state_source: str = "full"
    sensors: SensorConfig | None = None
    delay_model: str = "line"
    design_actuator: ActuatorParams | None = None
    realtime_max_gain_age: int | None = None
    realtime_inloop_budget: int = 0  # real-time MPC: IPM iterations at x[k] inside the cycle (0: off)
    realtime_solver_budget: int = 0  # real-time MPC: IPM iterations per state in the solver process (0: full)
    realtime_prediction_horizon: int = 0  # real-time MPC: the solver process solves for x[k + this] predicted
    realtime_solver_priority: int = 0  # real-time MPC: SCHED_FIFO priority of the solver process (0: normal)
    realtime_inloop_phase: str = "before"  # real-time MPC: the in-loop iterations before the command or after it
    realtime_solver_process: bool = True  # real-time MPC: SDPs in a process of their own (False: none)


def make_controller(name: str, p: VehicleParams, options: ControllerOptions | None = None) -> Controller:
    """passive | skyhook (practical, or ideal when skyhook_corner_hz == 0) | mpc."""
    o = options or ControllerOptions()
    if o.state_source not in STATE_SOURCES:
        raise ConfigError(f"state_source: '{o.state_source}' is not one of: {', '.join(STATE_SOURCES)}")
    if o.state_source == "estimated":
        return estimated_controller(name, p, o)
    if name == "passive":
        return passive()
    if name == "skyhook":
        if o.skyhook_corner_hz == 0.0:
            return ideal_skyhook(o.skyhook_gain, p.half_bogie_spacing)
        return practical_skyhook(o.skyhook_gain, o.skyhook_corner_hz, p.sample_time)
    if name == "mpc" and o.design_actuator is not None:
        from railmpc_core.controllers.actuator_aware import actuator_aware_mpc
        from railmpc_core.controllers.mpc import MpcConfig

        return actuator_aware_mpc(p, o.mpc or MpcConfig(), o.design_actuator)
    if name == "mpc" and o.realtime_max_gain_age is not None:
        from railmpc_core.controllers.mpc import MpcConfig
        from railmpc_core.controllers.mpc_realtime import RealtimeMpcController

        return RealtimeMpcController(p, o.mpc or MpcConfig(), o.realtime_max_gain_age,
                                     inloop_budget=o.realtime_inloop_budget,
                                     solver_budget=o.realtime_solver_budget,
                                     prediction_horizon=o.realtime_prediction_horizon,
                                     solver_priority=o.realtime_solver_priority,
                                     inloop_phase=o.realtime_inloop_phase,
                                     solver_process=o.realtime_solver_process)
    if name == "mpc":  # imported here: the LMI machinery is not needed by the other controllers
        from railmpc_core.controllers.mpc import mpc_from_args

        return mpc_from_args(p, config=o.mpc)
    raise ConfigError(f"--controller: unknown controller '{name}' (expected one of: {', '.join(CONTROLLER_NAMES)})")


def estimated_controller(name: str, p: VehicleParams, o: ControllerOptions) -> Controller:
    """The law `name` on the Kalman estimate from the sensors of `o` (see ControllerOptions)."""
    from railmpc_core.controllers.estimated import EstimatedStateController, ScreenedEstimator
    from railmpc_core.estimator import design_filter, design_sigma
    from railmpc_core.vehicle import discrete_model

    sensors = o.sensors or load_sensors()
    law = make_controller(name, p, replace(o, state_source="full", skyhook_corner_hz=0.0))
    kalman = design_filter(p, sensors, o.delay_model)
    warmup = design_filter(p, sensors, "white") if o.delay_model == "line" and p.delay_samples > 0 else None
    inner = EstimatedStateController(law, kalman, discrete_model(p), sensors.names, warmup)
    return ScreenedEstimator(inner, design_sigma(p, sensors), sensors.sigma(p.sample_time) > 0)
