"""The controller side (ControlLoop) without DDS: one controller step per sample, repeats re-sent, bad
stamps refused before anything reaches the driver, and the gain paths counted in one vocabulary."""

from __future__ import annotations

import numpy as np
import pytest
from railmpc_core.controllers.factory import make_controller
from railmpc_core.controllers.gain_path import GainPath
from railmpc_core.controllers.mpc import MpcConfig, MpcController
from railmpc_core.loop.control import ControlLoop
from railmpc_core.loop.safety import SafeActuator, SafetyLimits
from railmpc_core.loop.samples import InputError, SampleClock
from railmpc_core.params import load_params

DT_NS = 1_000_000


class Driver:
    """Records every write (what an actuator would receive)."""

    def __init__(self) -> None:
        self.writes: list[tuple[int, list[float]]] = []

    def activate(self) -> None: ...
    def deactivate(self) -> None: ...
    def emergency_stop(self) -> None: ...
    def release_estop(self) -> None: ...

    def write_forces(self, stamp_ns: int, forces: np.ndarray) -> None:
        self.writes.append((stamp_ns, forces.tolist()))


def loop_for(controller: object) -> tuple[ControlLoop, Driver]:
    driver = Driver()
    safety = SafeActuator(driver, SafetyLimits(), safety_zero_applied=False)
    return ControlLoop(controller, safety, SampleClock(DT_NS), 0.001, "/railmpc/vehicle"), driver  # type: ignore[arg-type]


def measurement(v: float) -> np.ndarray:
    m = np.zeros(15)
    m[0] = v  # body velocity: the ideal skyhook answers -80 kN s/m * v at both ends
    return m


def test_each_sample_steps_the_controller_once_and_a_repeat_resends_its_command() -> None:
    p = load_params()
    loop, driver = loop_for(make_controller("passive", p))
    loop.on_measurement(0, measurement(0.01))
    assert loop.on_measurement(0, measurement(0.02)) is not None
    assert [w[0] for w in driver.writes] == [0, 0] and loop.steps == 1
    assert loop.values()["path"] == "linear" and loop.values()["path_linear"] == 1


def test_old_or_off_grid_stamps_reach_no_actuator() -> None:
    loop, driver = loop_for(make_controller("passive", load_params()))
    loop.on_measurement(5 * DT_NS, measurement(0.01))
    for stamp, kind in ((4 * DT_NS, "out_of_order"), (5 * DT_NS + 1, "stamp")):
        with pytest.raises(InputError) as err:
            loop.on_measurement(stamp, measurement(0.01))
        assert err.value.kind == kind
    assert len(driver.writes) == 1 and loop.steps == 1


def test_the_mpc_reports_its_gain_paths_and_they_add_up_to_the_steps() -> None:
    loop, _ = loop_for(MpcController(load_params(), MpcConfig()))
    for k in range(5):
        loop.on_measurement(k * DT_NS, measurement(0.001 * k))
    values = loop.values()
    assert values["path"] == GainPath.CERTIFICATE and values["gain_age"] == 0
    assert values["path_certificate"] == values["steps"] == 5


def test_the_real_time_mpc_on_the_estimate_reports_its_gain_paths_too() -> None:
    """The controller node in real time with state_source estimated: the law behind the Kalman filter is the
    real-time MPC (railmpc_core.controllers.mpc_realtime), and its paths reach /diagnostics as with full state."""
    from railmpc_core.controllers.factory import ControllerOptions
    from railmpc_core.controllers.mpc_realtime import RealtimeMpcController
    from railmpc_core.sensors import load_sensors

    options = ControllerOptions(state_source="estimated", realtime_max_gain_age=10)
    controller = make_controller("mpc", load_params(), options)
    loop, driver = loop_for(controller)
    assert isinstance(loop.law, RealtimeMpcController)
    readings = np.zeros(len(load_sensors().names))
    for k in range(5):
        loop.on_measurement(k * DT_NS, readings + 1e-3 * k)
    values = loop.values()
    assert values["path"] == GainPath.CERTIFICATE and values["path_certificate"] == values["steps"] == 5
    assert values["sensor_non_finite"] == 0 and len(driver.writes) == 5


def test_a_controller_that_prepares_ahead_is_asked_after_its_command_is_written() -> None:
    """The real-time iteration's preparation (RealtimeMpcController.prepare: the in-loop solver's factors for
    the next sample) runs once per step, after the driver has the command, and is not counted as step time."""
    events: list[str] = []

    class Preparing:
        name = "preparing"

        def step(self, m: np.ndarray) -> np.ndarray:
            events.append("step")
            return np.zeros(2)

        def prepare(self) -> None:
            events.append(f"prepare after {len(driver.writes)} writes")

    loop, driver = loop_for(Preparing())
    for k in range(3):
        loop.on_measurement(k * DT_NS, measurement(0.0))
    loop.on_measurement(2 * DT_NS, measurement(0.0))  # a repeat: the cached command, no step, nothing prepared
    assert events == ["step", "prepare after 1 writes", "step", "prepare after 2 writes", "step",
                      "prepare after 3 writes"]
    assert "prepare_time_mean_ms" in loop.values()
    assert "prepare_time_mean_ms" not in loop_for(make_controller("passive", load_params()))[0].values()
