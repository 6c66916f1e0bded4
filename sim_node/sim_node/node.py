"""sim node: the core's plant side (railmpc_core.loop) on the graph's topics.

At step k it publishes the sensor readings s[k] (``publish_sensors``), m[k] on /railmpc/vehicle, then
/railmpc/step, /clock, /railmpc/vehicle/suspension; it advances with the command answering m[k] and w[k]:
the arithmetic of `railmpc simulate --engine step`, so a lock-step run equals it to the bit. The rules
(lock-step handshake, real-time ticks, timeouts, late and stale inputs, faults) are the core's
`LockstepStepper` and `RealtimeTicker`; this node decodes, calls them, publishes what they return, and
asks the operating system for what a 1 kHz loop needs (railmpc_msgs_py.runtime.RealtimeTuning).
At the end it writes sim_run.npz and sim_summary.json into ``output_dir`` and logs one line with the
counts; it exits 0 after a complete run, 1 when the run stopped with a fault or never connected.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Any

from railmpc_core.errors import EXIT_FAILED, EXIT_OK
from railmpc_core.loop.lockstep import LockstepStepper, LockstepTimeouts
from railmpc_core.loop.plant_run import PlantRun, StepOutput
from railmpc_core.loop.realtime import RealtimeLimits, RealtimeTicker
from railmpc_core.loop.samples import Rejections
from railmpc_core.params import load_params
from railmpc_core.sensors import SensorModel
from railmpc_msgs_py.params import declare, sensor_config
from railmpc_msgs_py.runtime import (
    HotLoop,
    RealtimeTuning,
    SubscriberGate,
    hot_publishers,
    request_stop,
    run_node,
    spin_in_thread,
    stop_thread,
)
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.utilities import ok as ros_ok

from railmpc_msgs_py import contract as c
from railmpc_msgs_py import convert as m
from sim_node.params import PARAMS
from sim_node.realtime import run_realtime

NODE_NAME = "sim"


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = self.p = declare(self, PARAMS, self.on_param)
        self.mode: str = p["mode"]
        self.tuning = RealtimeTuning.for_node(p, NODE_NAME, self.mode == "realtime", self.get_logger())
        vehicle = load_params(p["vehicle_params"] or None)
        source = f"node '{NODE_NAME}' parameter 'duration'"
        self.plant = PlantRun.for_vehicle(vehicle, p["duration"], self.mode, time.monotonic, source,
                                          c.ACTUATOR_TOPIC, c.TRACK_TOPIC)
        self.sensors = SensorModel(vehicle, sensor_config(p, f"node '{NODE_NAME}'")) if p["publish_sensors"] else None
        self.stepper: LockstepStepper | RealtimeTicker
        if self.mode == "lockstep":
            timeouts = LockstepTimeouts(p["lockstep_command_timeout"], p["track_timeout"], c.RESEND_PERIOD)
            self.stepper = LockstepStepper(self.plant, timeouts, c.STEP_EVERY)
        else:
            limits = RealtimeLimits(p["command_timeout"], p["track_hold"])
            self.stepper = RealtimeTicker(self.plant, limits, c.STEP_EVERY)
        self.done = False
        self.lock = threading.RLock()  # the hot loop's thread and the executor's (timers)
        self.rejections = Rejections(self.get_logger())
        sensor_topics = [] if self.sensors is None else c.sensor_topics(self.plant.with_sensors(self.sensors).names)
        topics = (c.VEHICLE_TOPIC, c.SUSPENSION_TOPIC, c.STEP_TOPIC, c.CLOCK_TOPIC, *(t for t, _ in sensor_topics))
        self.pub = hot_publishers(self, topics)
        self.pub_diag = self.create_publisher(c.DiagnosticArray, c.DIAGNOSTICS_TOPIC, c.DIAGNOSTICS_QOS)
        # m[0] waits for the controller, and for a recorder when one is awaited (railmpc up --record)
        awaited = [(self.pub[c.VEHICLE_TOPIC], p["min_vehicle_subscribers"]),
                   (self.pub[c.SUSPENSION_TOPIC], p["min_suspension_subscribers"]),
                   *((self.pub[t], p["min_sensor_subscribers"]) for t, _ in sensor_topics)]
        self.start_gate = SubscriberGate(awaited, settle=awaited[0][1] > 1 or awaited[1][1] > 0)
        # the per-step inputs go through the hot loop (railmpc_msgs_py.runtime.HotLoop) on a node of their own
        self.hot = HotLoop.beside(self)
        events = c.hot_subscription_events()
        self.sub_track = self.hot.subscribe(c.JointState, c.TRACK_TOPIC, self.on_track, c.TRACK_QOS,
                                            event_callbacks=events)
        self.sub_cmd = self.hot.subscribe(c.JointState, c.ACTUATOR_TOPIC, self.on_command, c.CONTROL_QOS,
                                          event_callbacks=events)
        self.create_timer(p["diagnostics_period"], self.publish_diagnostics)
        self.get_logger().info(f"{self.mode}: {self.plant.n} steps of {self.plant.clock.dt_ns} ns")
        self.tuning.apply()
        if isinstance(self.stepper, LockstepStepper):
            self.create_timer(c.RESEND_PERIOD / 2, self.on_lockstep_timer)
            if self.start_gate.ready():  # else the timer publishes step 0 once they are
                self.publish(self.stepper.begin())

    def on_param(self, name: str, value: Any) -> None:
        if name == ("lockstep_command_timeout" if self.mode == "lockstep" else "command_timeout"):
            with self.lock:
                self.stepper.set_command_timeout(float(value))

    def on_track(self, msg: c.JointState) -> None:
        with self.lock:
            try:
                sample = m.decode_track(msg)
                self.publish(self.stepper.on_track(sample.stamp_ns, sample.velocity))
            except m.MessageError as err:
                self.rejections.note(err)

    def on_command(self, msg: c.JointState) -> None:
        now = time.monotonic()
        with self.lock:
            try:
                cmd = m.decode_actuator(msg)
                self.publish(self.stepper.on_command(cmd.stamp_ns, cmd.forces, cmd.safety, now))
            except m.MessageError as err:
                self.rejections.note(err)

    def publish(self, outputs: list[StepOutput]) -> None:
        """Each step's messages (the vehicle first: it is on the critical path); the end of the run."""
        for out in outputs:
            stamp = out.stamp_ns
            for topic, msg in m.encode_sensors(stamp, self.sensors, out.readings):  # an estimating controller's
                self.pub[topic].publish(msg)
            self.pub[c.VEHICLE_TOPIC].publish(m.encode_vehicle(stamp, out.measurement))
            if out.announce:
                self.pub[c.STEP_TOPIC].publish(m.encode_step(stamp, self.plant.run))
            self.pub[c.CLOCK_TOPIC].publish(m.encode_clock(stamp))
            if self.p["publish_suspension"]:
                susp = m.encode_suspension(stamp, out.deflection, out.deflection_rate, out.applied)
                self.pub[c.SUSPENSION_TOPIC].publish(susp)
        if self.plant.finished:
            self.finish()

    def on_lockstep_timer(self) -> None:
        assert isinstance(self.stepper, LockstepStepper)
        with self.lock:
            outputs, warning = self.stepper.on_timer(self.start_gate.ready())
            self.publish(outputs)
        if warning is not None:
            self.get_logger().warning(warning)

    def run(self, executor: Executor) -> None:
        """The process's loop (called by run_node): this thread runs the hot loop (commands and track
        samples, taken as soon as they arrive) and, in realtime, the ticks between them; the executor
        (parameters, timers, /diagnostics) spins in a thread of its own."""
        thread = spin_in_thread(executor)
        try:
            if isinstance(self.stepper, RealtimeTicker):
                try:
                    run_realtime(self, self.stepper)
                finally:
                    self.finish()
                time.sleep(0.3)  # let the last /diagnostics out
            else:
                self.hot.spin()
        finally:
            stop_thread(executor, thread)

    def finish(self) -> None:
        """Once: stop the run, save it, report it in one line, and exit (0 complete or interrupted, 1 failed)."""
        if self.done:
            return
        self.done = True
        self.plant.stop()
        summary = self.plant.summary({**self.tuning.values(), "rejections": self.rejections.as_values()})
        out_dir = Path(self.p["output_dir"] or time.strftime("sim-%Y%m%d-%H%M%S")).resolve()
        self.plant.save(out_dir, {**summary, "output_dir": str(out_dir)})
        self.publish_diagnostics()
        line = self.plant.report(summary, self.rejections.total, out_dir)
        if ros_ok():
            (self.get_logger().error if self.plant.fault else self.get_logger().info)(line)
        else:  # stopped by a signal: rosout is gone
            print(f"[sim] {line}", file=sys.stderr, flush=True)
        status = EXIT_FAILED if self.plant.fault else EXIT_OK
        if self.p["exit_when_done"] and self.mode == "lockstep" and ros_ok():  # let /diagnostics out first
            self.create_timer(0.3, lambda: request_stop(status))
        elif self.p["exit_when_done"] or status != EXIT_OK:
            request_stop(status)  # run() lingers 0.3 s in real time

    def publish_diagnostics(self) -> None:
        if not ros_ok():
            return  # stopping: the context is gone
        run = self.plant
        values: dict[str, object] = {"step": run.k, "steps": run.n, "finished": run.finished, "fault": run.fault or ""}
        values.update({**vars(run.counters), **self.tuning.values(), **self.rejections.as_values()})
        level = "error" if run.fault else "warn" if self.rejections.total or run.counters.command_timeouts else "ok"
        self.pub_diag.publish(m.encode_diagnostics(time.time_ns(), NODE_NAME, level, run.fault or self.mode, values))

    def close(self) -> None:
        self.finish()  # a stop by a signal mid-run still saves what was run
        self.hot.destroy()
        self.tuning.release()


def main() -> int:
    return run_node(SimNode)


if __name__ == "__main__":
    raise SystemExit(main())
