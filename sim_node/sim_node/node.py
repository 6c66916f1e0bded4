"""sim node: the core's discrete vehicle (railmpc_core.plant.Plant) as the plant of the graph.

At step k it publishes m[k] = plant.measure() on /railmpc/vehicle (then /railmpc/step, /clock and
/railmpc/vehicle/suspension), and advances with plant.advance(u, w[k]) -- the exact arithmetic of
`railmpc simulate --engine step`, so a lock-step run equals it to the bit.

Modes (parameter ``mode``):

- ``lockstep``: event driven. Step k advances as soon as the sim holds both w[k] (from the track node)
  and the command stamped t_k (answering m[k]); nothing depends on wall time, so the same seed gives the
  same data on any machine. If it has waited RESEND_PERIOD it re-publishes m[k] and the step message (a
  best-effort sample may have been lost); if no command arrives within ``lockstep_command_timeout`` it
  applies zero force for that step and counts a late command.
- ``realtime``: a 1 kHz wall-clock loop (waiting for each deadline in the hot loop, so commands are taken
  the moment they arrive, on the same thread). At tick k it applies the newest command it
  holds (late when that command does not answer m[k-1]), zero force when the newest command is older
  than ``command_timeout`` (the actuator-side watchdog: a dead controller cannot leave a force applied),
  then publishes m[k]. A late command whose measurement m[k-1] the sim itself published more than a
  quarter period behind its deadline (the sim was stalled, and its catch-up left the controller less than
  a period) is also counted in ``late_commands_sim_behind``. Sensor-to-command latency is measured per
  step (receive time of the first command stamped t_k minus the publish time of m[k], both on this
  process's monotonic clock). The process asks
  the operating system for what a 1 kHz loop needs (railmpc_msgs_py.runtime.RealtimeTuning: SCHED_FIFO,
  the PM QoS CPU wake-up latency, CPU affinity; parameters realtime_priority, cpu_latency_us, cpu_affinity).

At the end of the run (``duration``) the sim writes, when ``output_dir`` is set, ``sim_run.npz``
(measurements m[k] (n, 15), forces u[k] applied (n, 2), inputs w[k] used (n, 2), latency_s (n,),
publish_time_s (n,): when m[k] went out, monotonic s from m[0]) and
``sim_summary.json`` (steps, steps_per_s, late_commands, ... see `SimNode.summary`), which is how
`railmpc up` obtains its results, and exits if ``exit_when_done``.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from railmpc_core.measurement import DEFLECTIONS, N_MEASUREMENTS
from railmpc_core.params import load_params
from railmpc_core.plant import Plant
from railmpc_core.track import n_samples
from railmpc_core.vehicle import I_BODY_VEL, I_BOGIE_VEL_L, I_BOGIE_VEL_R, I_PITCH_RATE, N_INPUTS, discrete_model
from railmpc_msgs_py.convert import (
    MessageError,
    Rejections,
    SampleClock,
    StampGuard,
    decode_actuator,
    decode_track,
    encode_clock,
    encode_diagnostics,
    encode_step,
    encode_suspension,
    encode_vehicle,
)
from railmpc_msgs_py.params import ParamSpec, declare
from railmpc_msgs_py.runtime import (
    AFFINITY_PARAM,
    CPU_LATENCY_PARAM,
    PRIORITY_PARAM,
    HotLoop,
    RealtimeTuning,
    SubscriberGate,
    quiet_gc,
    request_stop,
    run_node,
    spin_in_thread,
    stop_requested,
    stop_thread,
)
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.utilities import ok as ros_ok

from railmpc_msgs_py import contract as c

NODE_NAME = "sim"
PARAMS = (
    ParamSpec("vehicle_params", "", "vehicle parameter YAML (empty: the core's shipped set)", read_only=True),
    ParamSpec("mode", "lockstep", "lockstep (deterministic) or realtime (1 kHz wall clock)", True, choices=c.MODES),
    ParamSpec("duration", 2.0, "run length, s", read_only=True, low=0.001, high=1e5),
    ParamSpec(
        "command_timeout",
        0.01,
        "realtime: zero force when the newest command is older than this, s",
        low=0.001,
        high=1.0,
    ),
    ParamSpec(
        "lockstep_command_timeout",
        30.0,
        "lockstep: wall time to wait for the command of a step before applying zero force, s",
        low=0.1,
        high=3600.0,
    ),
    ParamSpec("start_timeout", 30.0, "realtime: wait this long for the graph to connect, s", True, 1.0, 600.0),
    PRIORITY_PARAM,
    CPU_LATENCY_PARAM,
    AFFINITY_PARAM,
    ParamSpec("publish_suspension", True, "publish /railmpc/vehicle/suspension every step", read_only=True),
    ParamSpec("output_dir", "", "write sim_run.npz and sim_summary.json here at the end (empty: none)", True),
    ParamSpec("exit_when_done", True, "exit after the last step", read_only=True),
    ParamSpec("diagnostics_period", 1.0, "period of /diagnostics, s", read_only=True, low=0.05, high=60.0),
    ParamSpec(
        "min_vehicle_subscribers",
        1,
        "step 0 waits until the vehicle topic has this many matched subscribers (2: controller and recorder)",
        read_only=True,
        low=0,
        high=100,
    ),
    ParamSpec(
        "min_suspension_subscribers",
        0,
        "step 0 waits until the suspension topic has this many matched subscribers (1 with a recorder)",
        read_only=True,
        low=0,
        high=100,
    ),
)
ZERO = np.zeros(N_INPUTS)
SIM_BEHIND = 0.25  # realtime: m[k] published later than this many periods after its deadline: the sim ran behind


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = declare(self, PARAMS, self.on_param)
        self.p = p
        self.vehicle = load_params(p["vehicle_params"] or None)
        self.model = discrete_model(self.vehicle)
        self.plant = Plant(self.model)
        self.clock = SampleClock.from_seconds(self.vehicle.sample_time)
        self.dt = self.vehicle.sample_time
        self.n = n_samples(p["duration"], self.dt, f"node '{NODE_NAME}' parameter 'duration'")
        self.mode: str = p["mode"]
        self.tuning = RealtimeTuning.for_node(p, NODE_NAME, self.mode == "realtime", self.get_logger())
        self.command_timeout: float = p["command_timeout"]
        self.lockstep_timeout: float = p["lockstep_command_timeout"]
        lv = self.vehicle.half_bogie_spacing
        self.rate_x = np.zeros((2, 10))  # deflection rates from the state: Z3c' +/- lv theta' - Z1i'
        self.rate_x[0, [I_BODY_VEL, I_PITCH_RATE, I_BOGIE_VEL_L]] = [1.0, lv, -1.0]
        self.rate_x[1, [I_BODY_VEL, I_PITCH_RATE, I_BOGIE_VEL_R]] = [1.0, -lv, -1.0]

        # records
        self.m_rec = np.zeros((self.n, N_MEASUREMENTS))
        self.u_rec = np.zeros((self.n, N_INPUTS))
        self.w_rec = np.zeros((self.n, N_INPUTS))
        self.pub_time = np.full(self.n, math.nan)
        self.latency = np.full(self.n, math.nan)
        self.counters = dict.fromkeys(
            (
                "late_commands",
                "late_commands_sim_behind",
                "command_timeouts",
                "superseded_commands",
                "safety_zeros",
                "resends",
                "late_track",
                "stale_track",
                "sim_overruns",
            ),
            0,
        )
        self.k = 0
        self.finished = False
        self.warned_at = -1
        self.t_first: float | None = None  # monotonic time the first step completed
        self.t_last: float | None = None
        self.t_published = time.monotonic()
        self.published_k = -1  # the newest step whose m[k] went out
        self.t_waiting = time.monotonic()

        self.track_buf: dict[int, np.ndarray] = {}
        self.cmd_for_k: np.ndarray | None = None  # lockstep: the command stamped t_k
        self.newest: tuple[int, np.ndarray, float] | None = None  # realtime: (stamp, forces, receive time)
        self.lock = threading.RLock()  # the hot loop / 1 kHz thread and the executor thread (timers)
        self.rejections = Rejections(self.get_logger())
        self.cmd_guard = StampGuard(c.ACTUATOR_TOPIC)

        pub_events = c.hot_publisher_events()
        self.pub_vehicle = self.create_publisher(
            c.JointState, c.VEHICLE_TOPIC, c.CONTROL_QOS, event_callbacks=pub_events
        )
        self.pub_susp = self.create_publisher(
            c.JointState, c.SUSPENSION_TOPIC, c.CONTROL_QOS, event_callbacks=pub_events
        )
        # m[0] waits for the controller, and for a recorder when one is awaited (railmpc up --record)
        awaited = [(self.pub_vehicle, p["min_vehicle_subscribers"]), (self.pub_susp, p["min_suspension_subscribers"])]
        self.start_gate = SubscriberGate(awaited, settle=awaited[0][1] > 1 or awaited[1][1] > 0)
        self.pub_step = self.create_publisher(c.Header, c.STEP_TOPIC, c.STEP_QOS, event_callbacks=pub_events)
        self.pub_clock = self.create_publisher(c.Clock, c.CLOCK_TOPIC, c.CLOCK_QOS, event_callbacks=pub_events)
        self.pub_diag = self.create_publisher(c.DiagnosticArray, c.DIAGNOSTICS_TOPIC, c.DIAGNOSTICS_QOS)
        # the per-step inputs go through the hot loop (railmpc_msgs_py.runtime.HotLoop) on a node of their own
        self.hot = HotLoop(rclpy.create_node(f"{NODE_NAME}_io", context=self.context, start_parameter_services=False))
        self.sub_track = self.hot.subscribe(
            c.JointState, c.TRACK_TOPIC, self.on_track, c.TRACK_QOS, event_callbacks=c.hot_subscription_events()
        )
        self.sub_cmd = self.hot.subscribe(
            c.JointState, c.ACTUATOR_TOPIC, self.on_command, c.CONTROL_QOS, event_callbacks=c.hot_subscription_events()
        )
        self.create_timer(p["diagnostics_period"], self.publish_diagnostics)
        self.get_logger().info(f"{self.mode}: {self.n} steps of {self.dt:g} s")
        self.tuning.apply()
        if self.mode == "lockstep":
            self.create_timer(c.RESEND_PERIOD / 2, self.on_lockstep_timer)
            if self.start_gate.ready():  # else the timer publishes step 0 once they are
                self.publish_step()

    # ---- parameters --------------------------------------------------------------------------
    def on_param(self, name: str, value: Any) -> None:
        if name == "command_timeout":
            self.command_timeout = float(value)
        elif name == "lockstep_command_timeout":
            self.lockstep_timeout = float(value)

    # ---- inputs --------------------------------------------------------------------------------
    def on_track(self, msg: c.JointState) -> None:
        with self.lock:
            self._on_track(msg)

    def _on_track(self, msg: c.JointState) -> None:
        try:
            sample = decode_track(msg)
            j = self.clock.step(sample.stamp_ns, c.TRACK_TOPIC)
        except MessageError as err:
            self.rejections.note(err)
            return
        with self.lock:
            if j < self.k:  # a re-sent sample (lock-step) or a late one (real time): not used, counted
                self.counters["stale_track"] += 1
                return
            if j < self.n:
                self.track_buf[j] = sample.velocity
        if self.mode == "lockstep":
            self.advance_lockstep()

    def on_command(self, msg: c.JointState) -> None:
        now = time.monotonic()
        with self.lock:
            self._on_command(msg, now)

    def _on_command(self, msg: c.JointState, now: float) -> None:
        try:
            cmd = decode_actuator(msg)
            j = self.clock.step(cmd.stamp_ns, c.ACTUATOR_TOPIC)
            if j > self.k or j >= self.n:
                raise MessageError(
                    c.ACTUATOR_TOPIC,
                    "stamp",
                    f"command stamp {cmd.stamp_ns} ns answers no measurement yet (at step {self.k})",
                )
            self.cmd_guard.check(cmd.stamp_ns)
        except MessageError as err:
            self.rejections.note(err)
            return
        if cmd.safety:
            self.counters["safety_zeros"] += 1
        if self.mode == "lockstep":
            if cmd.safety:
                return  # a watchdog/e-stop zero answers no step; lock-step waits for the command of step k
            if j == self.k and self.cmd_for_k is None and not self.finished:
                self.cmd_for_k = cmd.forces
                self.advance_lockstep()
            else:
                self.counters["superseded_commands"] += 1
            return
        with self.lock:
            self.newest = (j, cmd.forces, now)
            if not cmd.safety and j < self.n and math.isnan(self.latency[j]):
                self.latency[j] = now - self.pub_time[j]

    # ---- stepping ------------------------------------------------------------------------------
    def publish_step(self, resend: bool = False) -> None:
        """Measure m[k] and publish it (vehicle first: it is on the critical path)."""
        k = self.k
        m = self.plant.measure()
        self.m_rec[k] = m
        stamp = self.clock.stamp(k)
        self.pub_time[k] = time.monotonic()
        self.pub_vehicle.publish(encode_vehicle(stamp, m))
        if resend or k % c.STEP_EVERY == 0 or k not in self.track_buf:
            self.pub_step.publish(encode_step(stamp, self.mode))
        self.pub_clock.publish(encode_clock(stamp))
        if self.p["publish_suspension"]:
            x = m[:10]
            self.pub_susp.publish(encode_suspension(stamp, m[DEFLECTIONS], self.rate_x @ x, self.plant.u_prev))
        self.t_published = self.pub_time[k]
        self.published_k = k

    def apply(self, u: np.ndarray, w: np.ndarray) -> None:
        k = self.k
        self.u_rec[k], self.w_rec[k] = u, w
        self.plant.advance(u, w)
        self.t_last = time.monotonic()
        if self.t_first is None:
            self.t_first = self.t_last
        self.k += 1

    def advance_lockstep(self) -> None:
        while not self.finished and self.cmd_for_k is not None and self.k in self.track_buf:
            u, w = self.cmd_for_k, self.track_buf.pop(self.k)
            self.cmd_for_k = None
            self.apply(u, w)
            self.t_waiting = time.monotonic()
            if self.k < self.n:
                self.publish_step()
            else:
                self.finish()

    def on_lockstep_timer(self) -> None:
        with self.lock:
            self._on_lockstep_timer()

    def _on_lockstep_timer(self) -> None:
        if self.finished or (self.k == 0 and self.t_first is None and not self.start_gate.ready()):
            return
        now = time.monotonic()
        if self.cmd_for_k is None and self.t_first is not None and now - self.t_waiting > self.lockstep_timeout:
            self.counters["late_commands"] += 1
            self.counters["command_timeouts"] += 1
            self.cmd_for_k = ZERO.copy()
            self.advance_lockstep()
            return
        if self.published_k < self.k:  # m[0] held by the start gate until now: its first publication
            self.publish_step()
        elif now - self.t_published > c.RESEND_PERIOD:
            self.counters["resends"] += 1
            self.publish_step(resend=True)
        if now - self.t_waiting > 2.0 and self.warned_at != self.k:
            self.warned_at = self.k
            missing = [
                what
                for what, ok in (("command", self.cmd_for_k is not None), ("track", self.k in self.track_buf))
                if not ok
            ]
            self.get_logger().warning(f"lock-step: step {self.k} waits for {' and '.join(missing)} (re-sending)")

    def run(self, executor: Executor) -> None:
        """The process's loop (called by run_node): this thread runs the hot loop (commands and track
        samples, taken as soon as they arrive) and, in realtime, the 1 kHz ticks between them (it waits in
        the hot loop until each deadline); the executor (parameters, timers, /diagnostics) spins in a thread
        of its own."""
        thread = spin_in_thread(executor)
        try:
            if self.mode == "realtime":
                self.realtime_main()
            else:
                self.hot.spin()
            if self.mode == "realtime":  # let the last /diagnostics out
                time.sleep(0.3)
        finally:
            stop_thread(executor, thread)

    def close(self) -> None:
        self.hot.destroy()
        self.tuning.release()

    def wait(self, seconds: float) -> None:
        """Wait `seconds`, taking the hot loop's messages (commands, track samples) as they come."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0 and ros_ok():
            self.hot.spin_once(left)

    def realtime_main(self) -> None:
        try:
            if self.wait_for_graph():
                quiet_gc()
                self.realtime_loop()
        except Exception:
            if ros_ok() and not stop_requested():
                raise  # a real fault; a stop (SIGINT/SIGTERM) mid-publish is not one
        finally:
            self.finish()

    def wait_for_graph(self) -> bool:
        """realtime: wait until controller and track are connected and w[0] is here."""
        deadline = time.monotonic() + self.p["start_timeout"]
        while time.monotonic() < deadline and ros_ok() and not stop_requested():
            connected = (
                self.pub_vehicle.get_subscription_count() > 0
                and self.start_gate.ready()
                and self.sub_cmd.get_publisher_count() > 0
                and self.sub_track.get_publisher_count() > 0
            )
            if connected and 0 in self.track_buf:
                self.wait(0.5)  # let the reverse direction of discovery settle
                self.tuning.apply()  # again: DDS may have started threads since
                return True
            self.pub_step.publish(encode_step(0, self.mode))
            self.wait(0.05)
        self.get_logger().error("realtime: graph did not connect within start_timeout")
        return False

    def realtime_loop(self) -> None:
        dt = self.dt
        w_hold = ZERO.copy()
        t0 = time.monotonic()
        self.publish_step()
        for k in range(1, self.n + 1):
            deadline = t0 + k * dt
            now = time.monotonic()
            if now < deadline:
                self.wait(deadline - now)
            elif now > deadline + dt:
                self.counters["sim_overruns"] += 1
            if stop_requested() or not ros_ok():
                return
            now = time.monotonic()
            with self.lock:
                newest = self.newest
                w = self.track_buf.pop(k - 1, None)
            j = k - 1  # the sample being completed: apply the command answering m[k-1]
            late = True
            if newest is None or now - newest[2] > self.command_timeout:
                u = ZERO
                if newest is not None:
                    self.counters["command_timeouts"] += 1
            else:
                u = newest[1]
                late = newest[0] < j
            if late:
                self.counters["late_commands"] += 1
                if self.pub_time[j] - (t0 + j * dt) > SIM_BEHIND * dt:  # m[k-1] itself went out late
                    self.counters["late_commands_sim_behind"] += 1
            if w is None:
                self.counters["late_track"] += 1
                w = w_hold
            w_hold = w
            with self.lock:
                self.apply(u, w)
            if self.k < self.n:
                self.publish_step()

    # ---- end of run ----------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        steps = self.k
        wall = (self.t_last - self.t_first) if self.t_first is not None and self.t_last is not None else 0.0
        lat = self.latency[~np.isnan(self.latency)]
        out: dict[str, Any] = {
            "mode": self.mode,
            "steps": steps,
            "wall_time_s": wall,
            "steps_per_s": (steps - 1) / wall if wall > 0 else 0.0,
            **self.counters,
            "rejections": self.rejections.as_values(),
        }
        out.update(self.tuning.values())
        if self.mode == "realtime":
            out["late_share"] = self.counters["late_commands"] / max(steps, 1)
            out["latency_ms"] = (
                {q: float(1e3 * np.percentile(lat, v)) for q, v in (("p50", 50), ("p99", 99), ("max", 100))}
                if lat.size
                else None
            )
        return out

    def finish(self) -> None:
        if self.finished:
            return
        self.finished = True
        out_dir = self.p["output_dir"]
        summary = self.summary()
        if out_dir:
            path = Path(out_dir)
            path.mkdir(parents=True, exist_ok=True)
            n = self.k
            np.savez(
                path / "sim_run.npz",
                measurements=self.m_rec[:n],
                forces=self.u_rec[:n],
                inputs=self.w_rec[:n],
                latency_s=self.latency[:n],
                publish_time_s=self.pub_time[:n] - self.pub_time[0],
                dt=self.dt,
            )
            tmp = path / "sim_summary.json.tmp"
            tmp.write_text(json.dumps(summary, indent=1))
            tmp.replace(path / "sim_summary.json")
        self.publish_diagnostics()
        done = f"done: {summary['steps']} steps, {summary['steps_per_s']:.0f} steps/s"
        if ros_ok():
            self.get_logger().info(done)
        else:  # stopped by a signal: rosout is gone
            print(f"[sim] {done}", file=sys.stderr, flush=True)
        if self.p["exit_when_done"] and self.mode == "lockstep":  # after a moment: let /diagnostics out
            self.create_timer(0.3, request_stop)
        elif self.p["exit_when_done"]:
            request_stop()  # run() lingers 0.3 s

    def publish_diagnostics(self) -> None:
        if not ros_ok():
            return  # stopping: the context is gone
        values: dict[str, object] = {"step": self.k, "steps": self.n, "finished": self.finished, **self.counters}
        values.update(self.tuning.values())
        values.update(self.rejections.as_values())
        level = "warn" if self.rejections.total or self.counters["command_timeouts"] else "ok"
        self.pub_diag.publish(encode_diagnostics(time.time_ns(), NODE_NAME, level, self.mode, values))


def main() -> int:
    return run_node(SimNode)


if __name__ == "__main__":
    raise SystemExit(main())
