"""controller node: a core controller (railmpc_core.controllers.factory.make_controller) in the graph.

For every new measurement m[k] on /railmpc/vehicle it computes u[k] = controller.step(m[k]) and hands
it to the safety layer (controller_node.safety.SafeActuator: clamp, slew, watchdog, latched e-stop),
which writes it through the actuator driver chosen by the parameter ``driver`` (entry-point group
``railmpc.actuator_drivers``: topic, null, can, or a user's own). A repeated stamp (the lock-step sim
re-asking) re-sends the cached command, so the controller is stepped exactly once per sample. A
measurement that breaks the contract is rejected and counted; nothing of it reaches the driver.

/railmpc/estop (std_msgs/Bool, true) latches zero force; the service ``~/reset_estop``
(std_srvs/Trigger) releases it. /diagnostics carries: path used, solve time, deadline misses, safety
counters, driver status and rejections.
"""

from __future__ import annotations

import time
from typing import Any

import rclpy
from railmpc_core.controllers.factory import CONTROLLER_NAMES, ControllerOptions, make_controller
from railmpc_core.controllers.skyhook import DEFAULT_CORNER, DEFAULT_GAIN
from railmpc_core.params import load_params
from railmpc_msgs_py.convert import (
    MessageError,
    Rejections,
    StampGuard,
    decode_estop,
    decode_vehicle,
    encode_diagnostics,
)
from railmpc_msgs_py.params import ParamSpec, declare
from railmpc_msgs_py.runtime import (
    AFFINITY_PARAM,
    CPU_LATENCY_PARAM,
    PRIORITY_PARAM,
    HotLoop,
    RealtimeTuning,
    quiet_gc,
    run_node,
    spin_in_thread,
    stop_thread,
)
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.utilities import ok as ros_ok
from std_srvs.srv import Trigger

from controller_node.drivers.base import ActuatorDriver, DriverError, load_driver
from controller_node.mpc import PARAMS as MPC_PARAMS
from controller_node.mpc import RealtimeMpc, lockstep_mpc
from controller_node.safety import SafeActuator, SafetyLimits
from railmpc_msgs_py import contract as c

NODE_NAME = "controller"
LIMITS = SafetyLimits()
PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("vehicle_params", "", "vehicle parameter YAML (empty: the core's shipped set)", read_only=True),
    ParamSpec("controller", "skyhook", "controller: passive | skyhook | mpc", read_only=True, choices=CONTROLLER_NAMES),
    ParamSpec(
        "mode", "lockstep", "lockstep or realtime (the MPC solves out of process in realtime)", True, choices=c.MODES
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
    ParamSpec("driver", "topic", "actuator driver (entry point in railmpc.actuator_drivers)", read_only=True),
    ParamSpec("max_force", LIMITS.max_force, "force clamp per actuator, N", low=1.0, high=1e6),
    ParamSpec("max_slew_rate", LIMITS.max_slew_rate, "force slew-rate limit, N/s", low=1.0, high=1e12),
    ParamSpec(
        "watchdog_timeout",
        LIMITS.watchdog_timeout,
        "zero force after this long without a command, s",
        low=0.001,
        high=1.0,
    ),
    PRIORITY_PARAM,
    CPU_LATENCY_PARAM,
    AFFINITY_PARAM,
    ParamSpec(
        "debug_stall_at_step", -1, "testing: hang the control loop at this step (-1: never)", True, -1, 2**31 - 1
    ),
    ParamSpec("diagnostics_period", 1.0, "period of /diagnostics, s", read_only=True, low=0.05, high=60.0),
)
PARAMS = PARAMS + MPC_PARAMS
SAFETY_PARAMS = ("max_force", "max_slew_rate", "watchdog_timeout")


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = declare(self, PARAMS, self.on_param)
        self.p = p
        self.realtime = p["mode"] == "realtime"
        # what the process asks of the OS: checked before anything starts (applied below)
        self.tuning = RealtimeTuning.for_node(p, NODE_NAME, self.realtime, self.get_logger())
        vehicle = load_params(p["vehicle_params"] or None)
        self.dt = vehicle.sample_time
        try:
            self.driver: ActuatorDriver = load_driver(p["driver"], f"node '{NODE_NAME}' parameter 'driver'")
            self.driver.configure(self, dict(p))
        except DriverError as exc:
            raise ValueError(str(exc)) from None
        # the controller after the driver: a driver that fails then leaves no LMI solver process behind
        self.controller: Any
        if p["controller"] == "mpc" and p["mode"] == "realtime":
            self.controller = RealtimeMpc(vehicle, p)  # the SDP runs in a process of its own
        elif p["controller"] == "mpc":
            self.controller = lockstep_mpc(vehicle, p)
        else:
            options = ControllerOptions(skyhook_gain=p["skyhook_gain"], skyhook_corner_hz=p["skyhook_corner_hz"])
            self.controller = make_controller(p["controller"], vehicle, options)
        self.controller.reset()
        limits = SafetyLimits(p["max_force"], p["max_slew_rate"], p["watchdog_timeout"])
        self.safety = SafeActuator(
            self.driver, limits, self.get_logger(), safety_zero_applied=p["mode"] == "realtime", dt=self.dt
        )
        self.rejections = Rejections(self.get_logger())
        self.guard = StampGuard(c.VEHICLE_TOPIC)
        self.steps = 0
        self.deadline_misses = 0
        self.solve_last = 0.0
        self.solve_max = 0.0
        self.solve_sum = 0.0
        self.stall_at = int(p["debug_stall_at_step"])
        # the measurements go through the hot loop (railmpc_msgs_py.runtime.HotLoop) on a node of their own
        self.hot = HotLoop(rclpy.create_node(f"{NODE_NAME}_io", context=self.context, start_parameter_services=False))
        self.hot.subscribe(
            c.JointState, c.VEHICLE_TOPIC, self.on_vehicle, c.CONTROL_QOS, event_callbacks=c.hot_subscription_events()
        )
        self.create_subscription(c.Bool, c.ESTOP_TOPIC, self.on_estop, c.ESTOP_QOS)
        self.create_service(Trigger, f"~/{c.ESTOP_RESET_SERVICE}", self.on_reset_estop)
        self.pub_diag = self.create_publisher(c.DiagnosticArray, c.DIAGNOSTICS_TOPIC, c.DIAGNOSTICS_QOS)
        self.create_timer(p["diagnostics_period"], self.publish_diagnostics)
        self.safety.start()
        self.tuning.apply()
        if self.realtime:
            quiet_gc()  # here, not at the first sample: a full collection takes ~15 ms
        self.get_logger().info(f"controller '{self.controller.name}', driver '{p['driver']}', mode {p['mode']}")

    def on_param(self, name: str, value: Any) -> None:
        if name in SAFETY_PARAMS:
            self.safety.set_limits(**{name: float(value)})
            self.get_logger().info(f"safety limit {name} = {value!r}")

    def on_vehicle(self, msg: c.JointState) -> None:
        t0 = time.perf_counter()
        try:
            meas = decode_vehicle(msg)
            repeat = self.guard.check(meas.stamp_ns)
        except MessageError as err:
            self.rejections.note(err)
            return
        if repeat:
            cached = self.safety.cached
            if cached is not None and cached[0] == meas.stamp_ns:
                self.safety.command(meas.stamp_ns, cached[1])
            return
        if self.steps == self.stall_at:
            self.get_logger().warning(f"debug_stall_at_step: control loop hangs at step {self.steps}")
            while ros_ok():
                time.sleep(0.05)
            return
        if self.steps == 0 and self.realtime:
            self.tuning.apply()  # again: DDS may have started threads since (a few 10 us)
            t0 = time.perf_counter()
        u = self.controller.step(meas.values)
        self.safety.command(meas.stamp_ns, u)
        self.steps += 1
        elapsed = time.perf_counter() - t0
        self.solve_last = elapsed
        self.solve_max = max(self.solve_max, elapsed)
        self.solve_sum += elapsed
        if elapsed > self.dt:
            self.deadline_misses += 1

    def on_estop(self, msg: c.Bool) -> None:
        try:
            engaged = decode_estop(msg)
        except MessageError as err:
            self.rejections.note(err)
            return
        if engaged:
            self.safety.engage_estop()

    def on_reset_estop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.safety.reset_estop()
        response.success = True
        response.message = "emergency stop released"
        return response

    def path(self) -> str:
        """The path that produced the last command: linear | certificate | sdp | oracle | fallback | ..."""
        ctrl = self.controller
        if hasattr(ctrl, "last_path"):
            return str(ctrl.last_path)
        result = getattr(ctrl, "last_result", None)
        return str(result.path) if result is not None else ("linear" if ctrl.name != "mpc" else "none")

    def path_values(self) -> dict[str, object]:
        counts = getattr(self.controller, "path_counts", None) or {}
        return {f"path_{k}": v for k, v in sorted(counts.items())}

    def publish_diagnostics(self) -> None:
        status = self.driver.status()
        values: dict[str, object] = {
            "controller": self.controller.name,
            "driver": self.p["driver"],
            "steps": self.steps,
            "path": self.path(),
            "solve_time_ms": 1e3 * self.solve_last,
            "solve_time_max_ms": 1e3 * self.solve_max,
            "solve_time_mean_ms": 1e3 * self.solve_sum / max(self.steps, 1),
            "gain_age": getattr(self.controller, "gain_age", 0),
            **self.path_values(),
            "deadline_misses": self.deadline_misses,
            **self.safety.values(),
            **{f"driver_{k}": v for k, v in status.values.items()},
            "driver_fault": status.fault,
        }
        values.update(self.tuning.values())
        values.update(self.rejections.as_values())
        level = "error" if status.fault or self.safety.latched else ("warn" if self.rejections.total else "ok")
        message = status.message or ("estop latched" if self.safety.latched else self.path())
        self.pub_diag.publish(encode_diagnostics(time.time_ns(), NODE_NAME, level, message, values))

    def run(self, executor: Executor) -> None:
        """The process's loop (called by run_node): the control loop is the hot loop on this thread; the
        executor (e-stop, parameters, services, /diagnostics) spins in another; the watchdog in a third."""
        thread = spin_in_thread(executor)
        try:
            self.hot.spin()
        finally:
            stop_thread(executor, thread)

    def close(self) -> None:
        self.hot.destroy()
        self.tuning.release()
        self.safety.stop()
        close = getattr(self.controller, "close", None)
        if callable(close):
            close()


def main() -> int:
    return run_node(ControllerNode)


if __name__ == "__main__":
    raise SystemExit(main())
