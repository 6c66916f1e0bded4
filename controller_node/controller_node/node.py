"""controller node: a core controller behind the safety layer and an actuator driver, on the graph's topics.

For every new measurement m[k] on /railmpc/vehicle (with ``state_source: estimated``: every complete frame
of sensor readings s[k] from the sensor topics, and no subscription to /railmpc/vehicle) the core's
ControlLoop (railmpc_core.loop.control) computes u[k] = controller.step(m[k]) and hands it to the safety
layer (railmpc_core.loop.safety: clamp, slew, watchdog, latched e-stop), which writes it through the driver
named by ``driver`` (entry-point group ``railmpc.actuator_drivers``: topic, null, can, or a user's own). A
repeated stamp re-sends the cached command; a measurement from any writer but the one pinned (the sim), or
that breaks the contract (or is off the sample grid, or older than the newest), is rejected and counted,
and nothing of it reaches the driver; a second writer raises the alarm on /diagnostics. A driver
that reports what its actuators applied (``reports_measured``: can) has it published on
/railmpc/actuator/measured, stamped with the command it answers, to close the loop through the sim.

/railmpc/estop (std_msgs/Bool, true) latches zero force; the service ``~/reset_estop`` (std_srvs/Trigger)
releases it only when the operator armed the release on this machine (``estop_release_file``,
railmpc_core.loop.operator); safety limits may only be lowered at run time. /diagnostics carries the
gain path and its counts, step time, deadline misses, the safety counters, the driver's status and the
rejections.
"""

from __future__ import annotations

import time
from functools import partial
from typing import Any

from railmpc_core.arrays import Vector
from railmpc_core.controllers.estimated import ScreenedEstimator
from railmpc_core.loop.control import ControlLoop
from railmpc_core.loop.operator import ReleaseFile
from railmpc_core.loop.safety import SafeActuator, SafetyLimits
from railmpc_core.loop.samples import Rejections, SampleClock
from railmpc_core.params import load_params
from railmpc_msgs_py.convert import (
    MessageError,
    SensorInput,
    decode_estop,
    decode_vehicle,
    encode_diagnostics,
    encode_measured,
)
from railmpc_msgs_py.params import declare
from railmpc_msgs_py.runtime import HotLoop, RealtimeTuning, quiet_gc, run_node
from railmpc_msgs_py.writer import matched_writers
from rclpy.executors import Executor
from rclpy.node import Node
from std_srvs.srv import Trigger

from controller_node.drivers.base import ActuatorDriver, DriverError, load_driver
from controller_node.params import NODE_NAME, PARAMS, SAFETY_PARAMS, build_controller
from railmpc_msgs_py import contract as c


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = self.p = declare(self, PARAMS, self.on_param)
        self.realtime = p["mode"] == "realtime"
        self.solver_failure_logged = False
        # what the process asks of the OS: checked before anything starts (applied below)
        self.tuning = RealtimeTuning.for_node(p, NODE_NAME, self.realtime, self.get_logger())
        vehicle = load_params(p["vehicle_params"] or None)
        try:
            self.driver: ActuatorDriver = load_driver(p["driver"], f"node '{NODE_NAME}' parameter 'driver'")
            self.driver.configure(self, dict(p))
        except DriverError as exc:
            raise ValueError(str(exc)) from None
        if self.driver.reports_measured:  # what the actuators applied, for a sim with force_source:=measured
            measured = self.create_publisher(c.JointState, c.ACTUATOR_MEASURED_TOPIC, c.CONTROL_QOS,
                                             event_callbacks=c.hot_publisher_events())
            self.driver.measured_sink = lambda stamp, forces: measured.publish(encode_measured(stamp, forces))
        # the controller after the driver: a driver that fails then leaves no LMI solver process behind
        self.controller = build_controller(vehicle, p)
        self.controller.reset()
        limits = SafetyLimits(p["max_force"], p["max_slew_rate"], p["watchdog_timeout"])
        dt = vehicle.sample_time
        self.safety = SafeActuator(self.driver, limits, self.get_logger(), safety_zero_applied=self.realtime, dt=dt)
        self.loop = ControlLoop(self.controller, self.safety, SampleClock.from_seconds(dt), dt, c.VEHICLE_TOPIC)
        self.rejections = Rejections(self.get_logger())
        # the measurements go through the hot loop (railmpc_msgs_py.runtime.HotLoop) on a node of their own
        self.hot = HotLoop.beside(self)
        events = c.hot_subscription_events()
        if isinstance(self.controller, ScreenedEstimator):  # the sensor topics only, never /railmpc/vehicle
            self.sensor_input = SensorInput(self.controller.inner.sensor_names)
            for i, (topic, _) in enumerate(self.sensor_input.topics):
                self.hot.subscribe(c.TOPIC_TYPES[topic], topic, partial(self.on_sensor, i), c.CONTROL_QOS,
                                   event_callbacks=events)
        else:
            self.hot.subscribe(c.JointState, c.VEHICLE_TOPIC, self.on_vehicle, c.CONTROL_QOS, with_writer=True,
                               event_callbacks=events)
        self.create_subscription(c.Bool, c.ESTOP_TOPIC, self.on_estop, c.ESTOP_QOS)
        self.create_service(Trigger, f"~/{c.ESTOP_RESET_SERVICE}", self.on_reset_estop)
        self.release, self.release_refused = ReleaseFile(p["estop_release_file"]), 0
        self.pub_diag = self.create_publisher(c.DiagnosticArray, c.DIAGNOSTICS_TOPIC, c.DIAGNOSTICS_QOS)
        self.create_timer(p["diagnostics_period"], self.publish_diagnostics)
        self.safety.start()
        self.tuning.apply()
        self.keep_solver_below_the_loop()
        if self.realtime:
            quiet_gc()  # here, not at the first sample: a full collection takes ~15 ms
        self.get_logger().info(f"controller '{self.controller.name}', driver '{p['driver']}', mode {p['mode']}")

    def on_param(self, name: str, value: Any) -> None:
        if name in SAFETY_PARAMS:
            self.safety.set_limits(**{name: float(value)})
            self.get_logger().info(f"safety limit {name} = {value!r}")

    def on_vehicle(self, msg: c.JointState, writer: bytes) -> None:
        try:
            self.loop.writer.admit(writer, lambda: matched_writers(self.hot.node, c.VEHICLE_TOPIC))
            meas = decode_vehicle(msg)
        except MessageError as err:
            self.rejections.note(err)
            return
        self.on_sample(meas.stamp_ns, meas.values)

    def on_sensor(self, index: int, msg: object) -> None:
        for stamp, readings in self.sensor_input.take(index, msg, self.rejections.note):
            self.on_sample(stamp, readings)

    def on_sample(self, stamp_ns: int, values: Vector) -> None:
        """m[k] (or the sensor frame s[k]) to the control loop."""
        try:
            if self.loop.steps == 0 and self.realtime:
                self.tuning.apply()  # again: DDS may have started threads since (a few 10 us)
            self.loop.on_measurement(stamp_ns, values)
        except MessageError as err:
            self.rejections.note(err)

    def keep_solver_below_the_loop(self) -> None:
        """A solver process granted SCHED_FIFO (mpc_solver_priority) while this loop's own was refused would preempt
        the loop: it goes back to normal scheduling, with a warning."""
        law = self.loop.reporter
        if self.realtime and not self.tuning.fifo and law is not None and law.solver_priority > 0:
            from railmpc_core.controllers.mpc_realtime import RealtimeMpcController

            if isinstance(law, RealtimeMpcController):
                law.solver_normal_scheduling()
                self.get_logger().warning("mpc_solver_priority: the control loop did not get SCHED_FIFO, so the "
                                          "solver process runs on normal scheduling too")

    def on_estop(self, msg: c.Bool) -> None:
        try:
            engaged = decode_estop(msg)
        except MessageError as err:
            self.rejections.note(err)
            return
        if engaged:
            self.safety.engage_estop()

    def on_reset_estop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Released only when the operator armed it on this machine (railmpc_core.loop.operator.ReleaseFile)."""
        refusal = self.release.refusal(self.safety.latched_at) if self.safety.latched else None
        if refusal is not None:
            self.release_refused += 1
            self.get_logger().warning(f"reset_estop refused: {refusal}")
        else:
            self.safety.reset_estop()
        response.success, response.message = refusal is None, refusal or "emergency stop released"
        return response

    def publish_diagnostics(self) -> None:
        if not isinstance(self.controller, ScreenedEstimator):
            self.loop.writer.observe(matched_writers(self.hot.node, c.VEHICLE_TOPIC))
        status = self.driver.status()
        values: dict[str, object] = {
            "driver": self.p["driver"],
            **self.loop.values(),
            **{f"driver_{k}": v for k, v in status.values.items()},
            "driver_fault": status.fault,
            "estop_release_refused": self.release_refused,
            **self.tuning.values(),
            **self.rejections.as_values(),
        }
        alarm = self.loop.writer.alarm
        solver_failed = bool(values.get("solver_failed"))
        if solver_failed and not self.solver_failure_logged:
            self.solver_failure_logged = True
            self.get_logger().error("the LMI solver process died: the MPC goes on with the certificate, the gains "
                                    "it holds, its in-loop iterations and the F_inf fallback")
        warn = self.rejections.total or solver_failed
        level = "error" if status.fault or self.safety.latched or alarm else ("warn" if warn else "ok")
        message = status.message or alarm or ("estop latched" if self.safety.latched else
                                               "solver process died" if solver_failed else self.loop.path)
        self.pub_diag.publish(encode_diagnostics(time.time_ns(), NODE_NAME, level, message, values))

    def run(self, executor: Executor) -> None:
        """The process's loop (called by run_node): the control loop is the hot loop on this thread; the
        executor (e-stop, parameters, services, /diagnostics) spins in another; the watchdog in a third."""
        self.hot.spin_beside(executor)

    def close(self) -> None:
        self.hot.destroy()
        self.tuning.release()
        self.safety.stop()
        close = getattr(self.loop.law, "close", None)  # the real-time MPC's solver process
        if callable(close):
            close()


def main() -> int:
    return run_node(ControllerNode)


if __name__ == "__main__":
    raise SystemExit(main())
