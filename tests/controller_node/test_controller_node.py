"""The controller node as a process: watchdog on a stalled loop, e-stop (released by the operator only),
refused parameter changes (a safety limit may only be tightened at run time)."""

from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from railmpc_msgs_py.convert import decode_actuator, encode_estop, encode_vehicle
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from std_srvs.srv import Trigger

from railmpc_msgs_py import contract as c
from tests.railmpc_bringup.graph import Graph, Probe, next_domain, wait_for


def call(probe: Probe, srv_type: type, name: str, request: object, timeout: float = 10.0) -> object:
    client = probe.node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=timeout), f"service {name} not available"
    future = client.call_async(request)
    wait_for(future.done, timeout, f"answer of {name}")
    return future.result()


def measurement(k: int) -> object:
    m = np.zeros(15)
    m[0] = 0.01  # body vertical velocity: the ideal skyhook commands -c * 0.01 at both ends
    return encode_vehicle(k * 1_000_000, m)


class SensorStream:
    """measurement(k), k = 0, 1, 2, ..., published `period` s apart (a sim's sensor stream)."""

    def __init__(self, publisher: Any, period: float) -> None:
        self.publisher, self.period, self.k = publisher, period, 0

    def send(self, n: int) -> None:
        for _ in range(n):
            self.publisher.publish(measurement(self.k))
            self.k += 1
            time.sleep(self.period)


FAULT_DRIVERS = Path(__file__).parent / "fault_drivers"  # a driver installed as a third party's would be


# a safety zero as the stalling_topic driver reports it (fault_drivers/railmpc_fault_drivers.py: SAFETY_ZERO):
# timed on the controller process's monotonic clock from the fresh command written before it
SAFETY_ZERO = re.compile(r"safety zero written ([0-9.]+) ms after the command stamped ([0-9]+) ns")
HANG = "the control loop hangs at step 200"


def safety_zeros(log: str) -> list[tuple[float, int]]:
    """(s since the last fresh command, that command's stamp) of each safety zero the driver wrote."""
    return [(float(gap_ms) * 1e-3, int(stamp)) for gap_ms, stamp in SAFETY_ZERO.findall(log)]


def zeros_after_hang(log: str) -> list[tuple[float, int]]:
    return safety_zeros(log.split(HANG, 1)[1]) if HANG in log else []


@pytest.mark.realtime
def test_watchdog_commands_zero_when_the_control_loop_stalls(tmp_path: Path) -> None:
    """The watchdog is judged by the controller's own clock (the driver's report of each write), not by when
    the probe received the messages: a probe the host descheduled drains its queue late, and its best-effort
    queue of one may even lose the last fresh command to the zero that follows it."""
    timeout = 0.01
    domain = next_domain()
    with Graph(domain, tmp_path) as graph, Probe(domain) as probe:
        graph.env.update(PYTHONPATH=str(FAULT_DRIVERS), RAILMPC_STALL_AT_STEP="200")
        commands = probe.record(c.ACTUATOR_TOPIC, c.JointState, c.CONTROL_QOS, decode_actuator)
        pub = probe.publisher(c.VEHICLE_TOPIC, c.JointState, c.CONTROL_QOS)
        graph.start(
            "controller",
            controller="skyhook",
            skyhook_corner_hz=0.0,
            mode="realtime",
            driver="stalling_topic",
            watchdog_timeout=timeout,
            realtime_priority=20,
        )
        wait_for(
            lambda: pub.get_subscription_count() > 0 and probe.node.count_publishers(c.ACTUATOR_TOPIC) > 0,
            20.0,
            "the controller",
        )
        time.sleep(0.5)
        SensorStream(pub, 0.001).send(400)  # 1 kHz; the loop hangs at its 200th measurement
        wait_for(lambda: bool(zeros_after_hang(graph.log("controller"))), 5.0, "the watchdog's zero")
        _, last_stamp = zeros_after_hang(graph.log("controller"))[0]
        wait_for(lambda: any(cmd.safety and cmd.stamp_ns == last_stamp for _, cmd in commands), 5.0, "the zero")
    # By the controller's clock: every zero (one per stall of the commands; a gap in the probe's own stream
    # before the hang may trip the watchdog too) came the watchdog timeout after the command before it, never
    # earlier (less the command's own path from the safety layer's clock to the driver's: up to 2 ms on a loaded
    # host), and at most 5 ms later; the hang gives exactly one.
    log = graph.log("controller")
    for gap, stamp in safety_zeros(log):
        assert timeout - 0.002 <= gap <= timeout + 0.005, (
            f"zero force {1e3 * gap:.1f} ms after the command stamped {stamp} ns (watchdog {1e3 * timeout:g} ms)"
        )
    after_hang = zeros_after_hang(log)
    assert len(after_hang) == 1, f"one safety zero expected after the hang, got {len(after_hang)}"
    # On /railmpc/actuator as the probe got it: the ideal skyhook's commands, then that zero, marked as a
    # safety zero and stamped as the last command it supersedes; the last message of the run.
    fresh = [(t, cmd) for t, cmd in commands if not cmd.safety]
    assert fresh and np.allclose(fresh[-1][1].forces, -800.0), "ideal skyhook: -80 kN s/m * 0.01 m/s"
    t_zero, zero = commands[-1]
    assert zero.safety and zero.stamp_ns == last_stamp and not zero.forces.any()
    # the gap between the probe's receive times includes its own scheduling (a loose bound); the
    # watchdog's timing is the controller-side check above
    assert 0.0 < t_zero - fresh[-1][0] <= 0.5, f"zero force {1e3 * (t_zero - fresh[-1][0]):.1f} ms after (probe)"


@pytest.mark.realtime
def test_estop_latches_zero_until_reset_and_parameter_changes_are_checked(tmp_path: Path) -> None:
    domain = next_domain()
    with Graph(domain, tmp_path) as graph, Probe(domain) as probe:
        commands = probe.record(c.ACTUATOR_TOPIC, c.JointState, c.CONTROL_QOS, decode_actuator)
        pub = probe.publisher(c.VEHICLE_TOPIC, c.JointState, c.CONTROL_QOS)
        estop = probe.publisher(c.ESTOP_TOPIC, c.Bool, c.ESTOP_QOS)
        release = tmp_path / "estop-release"
        graph.start("controller", controller="skyhook", skyhook_corner_hz=0.0, watchdog_timeout=1.0,
                    estop_release_file=str(release))
        wait_for(
            lambda: pub.get_subscription_count() > 0 and probe.node.count_publishers(c.ACTUATOR_TOPIC) > 0,
            20.0,
            "the controller",
        )
        time.sleep(0.5)
        send = SensorStream(pub, 0.002).send
        send(20)
        wait_for(lambda: len(commands) >= 15, 5.0, "commands")
        assert np.allclose(commands[-1][1].forces, -800.0)

        # Refused run-time changes: out of range, not finite, read-only. The node keeps its values.
        def value(name: str, v: float | str) -> Parameter:
            if isinstance(v, str):
                return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v))
            return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v))

        for param, reason in (
            (value("max_force", -5.0), "out of range"),
            (value("max_force", float("nan")), "out of range"),
            (value("watchdog_timeout", 5.0), "out of range"),
            (value("controller", "passive"), "read-only"),
        ):
            result = call(probe, SetParameters, "/controller/set_parameters", SetParameters.Request(parameters=[param]))
            assert not result.results[0].successful, param
            assert reason in result.results[0].reason, result.results[0].reason
        got = call(
            probe,
            GetParameters,
            "/controller/get_parameters",
            GetParameters.Request(names=["max_force", "watchdog_timeout", "controller"]),
        )
        assert [got.values[0].double_value, got.values[1].double_value, got.values[2].string_value] == [
            50e3,
            1.0,
            "skyhook",
        ]
        # An accepted change takes effect: a 500 N clamp.
        ok = call(
            probe,
            SetParameters,
            "/controller/set_parameters",
            SetParameters.Request(parameters=[value("max_force", 500.0)]),
        )
        assert ok.results[0].successful
        send(20)
        wait_for(lambda: np.allclose(commands[-1][1].forces, -500.0), 5.0, "the clamp at 500 N")
        # ... but no peer may loosen a safety limit at run time: that needs a restart by the operator
        for name, looser in (("max_force", 50e3), ("max_slew_rate", 1e12)):
            result = call(probe, SetParameters, "/controller/set_parameters",
                          SetParameters.Request(parameters=[value(name, looser)]))
            assert not result.results[0].successful, name
            assert "loosens the safety limit" in result.results[0].reason, result.results[0].reason
        send(20)
        wait_for(lambda: np.allclose(commands[-1][1].forces, -500.0), 5.0, "the clamp still at 500 N")

        estop.publish(encode_estop(True))
        wait_for(lambda: commands[-1][1].safety, 5.0, "the e-stop zero")
        n_before = len(commands)
        send(20)
        wait_for(lambda: len(commands) >= n_before + 15, 5.0, "commands after the e-stop")
        assert all(not cmd.forces.any() for _, cmd in commands[n_before:]), "e-stop must latch zero force"
        estop.publish(encode_estop(False))  # false never releases
        send(10)
        time.sleep(0.1)
        assert not commands[-1][1].forces.any()
        release.write_text("stale")  # written before the stop would not count; this one is after it
        release.chmod(0o666)  # writable by others: refused
        reset = call(probe, Trigger, "/controller/reset_estop", Trigger.Request())
        assert not reset.success and "writable by group or others" in reset.message
        release.unlink()
        reset = call(probe, Trigger, "/controller/reset_estop", Trigger.Request())  # any peer, no file: refused
        assert not reset.success and "is not there" in reset.message
        send(10)
        assert not commands[-1][1].forces.any(), "still stopped"
        release.write_text("operator")  # the operator, on this machine
        release.chmod(0o600)
        reset = call(probe, Trigger, "/controller/reset_estop", Trigger.Request())
        assert reset.success, reset.message
        assert not release.exists(), "one release per file"
        send(20)
        wait_for(lambda: np.allclose(commands[-1][1].forces, -500.0), 5.0, "force after the reset")
        assert graph.procs["controller"].poll() is None, "the controller kept running"
    log = graph.log("controller")
    assert "refused" in log and "emergency stop engaged" in log


def test_bad_start_parameter_is_refused_with_exit_status_2(tmp_path: Path) -> None:
    domain = next_domain()
    with Graph(domain, tmp_path) as graph:
        graph.start("controller", controller="mpcx")
        assert graph.wait("controller", 30.0) == 2
        assert "parameter 'controller' = 'mpcx' is not one of" in graph.log("controller")
        graph.start("track", track="wobbly")
        assert graph.wait("track", 30.0) == 2
        assert "unknown track 'wobbly'" in graph.log("track")
        graph.start("sim", cpu_affinity=1)  # an integer for the text parameter (the CPU list "1")
        assert graph.wait("sim", 30.0) == 2
        assert "parameter 'cpu_affinity'" in graph.log("sim") and "expecting type 'STRING'" in graph.log("sim")
        assert "Traceback" not in graph.log("sim"), "one line, not a stack trace"
