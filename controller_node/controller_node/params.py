"""The controller node's parameters, and the controller they build (the core's, as `railmpc simulate` does).

The MPC's defaults are the core's (railmpc_core.lmi); a constraint of 0 is off. In lock-step the MPC is
railmpc_core.controllers.mpc.MpcController (the LMI solved inline every step, so the graph equals the core
to the bit); in real time railmpc_core.controllers.mpc_realtime.RealtimeMpcController (the SDP in a
process of its own).
"""

from __future__ import annotations

from typing import Any

from railmpc_core.actuator import ActuatorParams, parse_actuator
from railmpc_core.controllers.base import Controller
from railmpc_core.controllers.factory import CONTROLLER_NAMES, STATE_SOURCES, ControllerOptions, make_controller
from railmpc_core.controllers.mpc import (
    DEFAULT_MAX_GAIN_AGE,
    INLOOP_PHASES,
    MAX_PREDICTION_HORIZON,
    MAX_SOLVER_PRIORITY,
)
from railmpc_core.controllers.skyhook import DEFAULT_CORNER, DEFAULT_GAIN
from railmpc_core.errors import ConfigError
from railmpc_core.estimator import DELAY_MODELS
from railmpc_core.graph import MODES
from railmpc_core.lmi.config import BACKENDS, DEFAULT_BACKEND, DEFAULT_WBAR, LmiConfig
from railmpc_core.lmi.weights import DEFAULT_GAMMA2, DEFAULT_Q1, DEFAULT_Q2, DEFAULT_R1
from railmpc_core.loop.safety import SafetyLimits
from railmpc_core.params import VehicleParams
from railmpc_msgs_py.params import SENSOR_PARAMS, ParamSpec, sensor_config
from railmpc_msgs_py.runtime import AFFINITY_PARAM, CPU_LATENCY_PARAM, PRIORITY_PARAM

NODE_NAME = "controller"
LIMITS = SafetyLimits()
SAFETY_PARAMS = ("max_force", "max_slew_rate", "watchdog_timeout")
MPC_PARAMS = (
    ParamSpec("mpc_gamma2", DEFAULT_GAMMA2, "LMI-MPC H-infinity level gamma^2", read_only=True, low=1e-6, high=1e12),
    ParamSpec("mpc_q1", DEFAULT_Q1, "weight on body accelerations, (m/s^2)^-2", True, low=0.0, high=1e12),
    ParamSpec("mpc_q2", DEFAULT_Q2, "weight on secondary deflections, m^-2", read_only=True, low=0.0, high=1e12),
    ParamSpec("mpc_r1", DEFAULT_R1, "weight on actuator forces, N^-2", read_only=True, low=0.0, high=1e6),
    ParamSpec("mpc_wbar", DEFAULT_WBAR, "disturbance bound ||w||_2, m/s", read_only=True, low=1e-9, high=1e3),
    ParamSpec("mpc_u_max", 0.0, "force constraint per actuator, N (0: off)", read_only=True, low=0.0, high=1e7),
    ParamSpec("mpc_defl_max", 0.0, "secondary deflection constraint, m (0: off)", read_only=True, low=0.0, high=1.0),
    ParamSpec(
        "mpc_backend",
        DEFAULT_BACKEND,
        "SDP backend: those that pass the accuracy tests (railmpc_core.lmi.config.BACKENDS)",
        read_only=True,
        choices=BACKENDS,
    ),
    ParamSpec("mpc_actuator_aware", "", "the unconstrained MPC gain designed for these actuators: a first-order "
              "lag spec, lag:FC_HZ (as railmpc simulate --mpc-actuator-aware --actuator; empty: off)", read_only=True),
    ParamSpec(
        "mpc_max_gain_age",
        DEFAULT_MAX_GAIN_AGE,
        "realtime: SDP gains solved for older states leave the certified bank (samples)",
        True,
        1,
        100000,
    ),
    ParamSpec(
        "mpc_inloop_budget",
        0,
        "realtime: IPM iterations at x[k] inside the cycle, applied where certified (0: off)",
        True,
        0,
        50,
    ),
    ParamSpec(
        "mpc_inloop_phase",
        "before",
        "realtime: the in-loop iterations before the command (their gain applied at x[k]) or after it (applied "
        "from the next sample where certified there)",
        read_only=True,
        choices=INLOOP_PHASES,
    ),
    ParamSpec("mpc_solver_process", True, "realtime: the SDPs in a process of their own (false: none; the bank then "
              "holds the rest gain and the in-loop gains of mpc_inloop_phase after)", read_only=True),
    ParamSpec(
        "mpc_solver_budget",
        0,
        "realtime: IPM iterations per state in the solver process, from the last state's iterate (0: full solves)",
        True,
        0,
        50,
    ),
    ParamSpec(
        "mpc_solver_priority",
        0,
        "realtime: SCHED_FIFO priority of the solver process, below realtime_priority (0: normal scheduling)",
        True,
        0,
        MAX_SOLVER_PRIORITY,
    ),
    ParamSpec(
        "mpc_prediction_horizon",
        0,
        "realtime: the solver process solves for the state predicted this many samples ahead (0: for x[k])",
        True,
        0,
        MAX_PREDICTION_HORIZON,
    ),
)
PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("vehicle_params", "", "vehicle parameter YAML (empty: the core's shipped set)", read_only=True),
    ParamSpec("controller", "skyhook", "controller: passive | skyhook | mpc", read_only=True, choices=CONTROLLER_NAMES),
    ParamSpec(
        "mode", "lockstep", "lockstep or realtime (the MPC solves out of process in realtime)", True, choices=MODES
    ),
    ParamSpec("skyhook_gain", DEFAULT_GAIN, "skyhook damping per end, N s/m", read_only=True, low=0.0, high=1e7),
    ParamSpec(
        "skyhook_corner_hz",
        DEFAULT_CORNER,
        "practical skyhook corner, Hz (0: ideal)",
        read_only=True,
        low=0.0,
        high=100.0,
    ),
    ParamSpec("state_source", "full", "full: the state from /railmpc/vehicle; estimated: a Kalman filter on the "
              "sensor topics only", read_only=True, choices=STATE_SOURCES),
    ParamSpec("delay_model", "line", "estimated: the filter's trailing input, line (delay line) or white",
              read_only=True, choices=DELAY_MODELS),
    *SENSOR_PARAMS,
    ParamSpec("driver", "topic", "actuator driver (entry point in railmpc.actuator_drivers)", read_only=True),
    ParamSpec("max_force", LIMITS.max_force, "force clamp per actuator, N (run time: lower only)", low=1.0, high=1e6,
              tighten_only=True),
    ParamSpec("max_slew_rate", LIMITS.max_slew_rate, "force slew-rate limit, N/s (run time: lower only)", low=1.0,
              high=1e12, tighten_only=True),
    ParamSpec(
        "watchdog_timeout",
        LIMITS.watchdog_timeout,
        "zero force after this long without a command, s (run time: lower only)",
        low=0.001,
        high=1.0,
        tighten_only=True,
    ),
    ParamSpec(
        "estop_release_file",
        "",
        "the e-stop is released (~/reset_estop) only when the operator has written this file on this machine "
        "after the stop, owned by the node's user and writable by no one else (empty: only a restart releases it)",
        read_only=True,
    ),
    PRIORITY_PARAM,
    CPU_LATENCY_PARAM,
    AFFINITY_PARAM,
    ParamSpec("diagnostics_period", 1.0, "period of /diagnostics, s", read_only=True, low=0.05, high=60.0),
)
PARAMS = PARAMS + MPC_PARAMS


def mpc_config(p: dict[str, Any]) -> LmiConfig:
    """The LMI-MPC configuration from the mpc_* parameters (0 = constraint off)."""
    cfg = LmiConfig(
        gamma2=float(p["mpc_gamma2"]),
        q1=float(p["mpc_q1"]),
        q2=float(p["mpc_q2"]),
        r1=float(p["mpc_r1"]),
        wbar=float(p["mpc_wbar"]),
        u_max=float(p["mpc_u_max"]) or None,
        defl_max=float(p["mpc_defl_max"]) or None,
        backend=str(p["mpc_backend"]),
    )
    return cfg.validated(f"node '{NODE_NAME}' mpc_* parameters")


def design_actuator(p: dict[str, Any]) -> ActuatorParams | None:
    """The actuators the MPC is designed for (mpc_actuator_aware), None when off or for another controller."""
    if p["controller"] != "mpc" or not p["mpc_actuator_aware"]:
        return None
    return parse_actuator(p["mpc_actuator_aware"], f"node '{NODE_NAME}' parameter 'mpc_actuator_aware'")


def build_controller(vehicle: VehicleParams, p: dict[str, Any]) -> Controller:
    """The controller the parameters name; in real time the MPC's SDPs run in a process of their own, on the
    state or on its estimate (not for the gain designed for the actuators: that one is linear)."""
    aware = design_actuator(p)
    solver_priority, loop_priority = int(p["mpc_solver_priority"]), int(p["realtime_priority"])
    solver_process = p["mode"] == "realtime" and p["controller"] == "mpc" and bool(p["mpc_solver_process"])
    if solver_process and solver_priority > 0 and solver_priority >= loop_priority:
        raise ConfigError(f"node '{NODE_NAME}': mpc_solver_priority = {solver_priority} must be below "
                          f"realtime_priority = {loop_priority}, or the solver process would preempt the loop")
    estimated = p["state_source"] == "estimated"
    sensors = sensor_config(p, f"node '{NODE_NAME}'") if estimated else None
    age = int(p["mpc_max_gain_age"]) if p["mode"] == "realtime" and aware is None else None
    options = ControllerOptions(p["skyhook_gain"], p["skyhook_corner_hz"], mpc_config(p), p["state_source"], sensors,
                                p["delay_model"], aware, age, int(p["mpc_inloop_budget"]), int(p["mpc_solver_budget"]),
                                int(p["mpc_prediction_horizon"]), int(p["mpc_solver_priority"]), p["mpc_inloop_phase"],
                                bool(p["mpc_solver_process"]))
    return make_controller(p["controller"], vehicle, options)
