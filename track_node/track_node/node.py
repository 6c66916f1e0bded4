"""track node: the core's track generator (railmpc_core.track.make_track) on /railmpc/track.

The whole track w[0..n-1] is generated at start from (track, duration, seed, vehicle_params), exactly as
`railmpc simulate` generates it, or read from a recorded run (`track: replay:RUN.mcap`).
The node is paced by the sim: on every /railmpc/step stamped t_k it
publishes the samples up to k + lookahead it has not sent yet; a repeated step stamp (the sim is
waiting, a sample may have been lost) re-sends w[k..]. So the sim always holds w[k] when it needs it,
in lock-step and in real time, and the reliable track stream is never more than `lookahead` ahead.
"""

from __future__ import annotations

import time

import numpy as np
from railmpc_core.errors import ConfigError
from railmpc_core.params import VehicleParams, load_params
from railmpc_core.track import TRACK_KINDS, Track, make_track, n_samples
from railmpc_msgs_py.convert import (
    MessageError,
    Rejections,
    SampleClock,
    StampGuard,
    decode_step,
    encode_diagnostics,
    encode_track,
)
from railmpc_msgs_py.params import ParamSpec, declare
from railmpc_msgs_py.runtime import PRIORITY_PARAM, SubscriberGate, run_node, set_realtime_priority
from rclpy.node import Node

from railmpc_msgs_py import contract as c

NODE_NAME = "track"
PARAMS = (
    ParamSpec("vehicle_params", "", "vehicle parameter YAML (empty: the core's shipped set)", read_only=True),
    ParamSpec("track", "random", f"track spec: {' | '.join(TRACK_KINDS)} | replay:RUN.mcap", read_only=True),
    ParamSpec("duration", 2.0, "run length, s", read_only=True, low=0.001, high=1e5),
    ParamSpec("seed", 1, "random track seed (numpy PCG64)", read_only=True, low=0, high=2**31 - 1),
    ParamSpec(
        "lookahead", c.LOOKAHEAD, "samples published ahead of the sim's step", read_only=True, low=1, high=c.LOOKAHEAD
    ),
    PRIORITY_PARAM,
    ParamSpec("diagnostics_period", 1.0, "period of /diagnostics, s", read_only=True, low=0.05, high=60.0),
    ParamSpec(
        "min_track_subscribers",
        1,
        "the first sample waits until the track topic has this many matched subscribers (2: sim and recorder)",
        read_only=True,
        low=0,
        high=100,
    ),
)


REPLAY = "replay:"


def replayed_track(path: str, vehicle: VehicleParams, duration: float, source: str) -> Track:
    """The track input w[k] of a recorded run (its /railmpc/track samples), for k = 0 .. duration/dt - 1.

    The log must hold every sample of that span, stamped k dt at this vehicle's dt, so that a new controller
    is driven by exactly the old run's input; anything else is a ConfigError naming the file."""
    from recorder.analyse import LogError
    from recorder.replay import recorded_track

    dt = vehicle.sample_time
    try:
        stamps, w = recorded_track(path)
    except (LogError, OSError) as exc:
        raise ConfigError(f"{source}: replay:{path}: {exc}") from None
    n = n_samples(duration, dt, source)
    expected = np.arange(n, dtype=np.int64) * int(round(dt * 1e9))
    if stamps.size < n or not np.array_equal(stamps[:n], expected):
        have = int(np.searchsorted(stamps, expected[-1], side="right")) if stamps.size else 0
        raise ConfigError(
            f"{source}: replay:{path} holds {stamps.size} track samples, {have} of the {n} needed "
            f"(t = 0 .. {(n - 1) * dt:g} s every {dt:g} s); record the run with `railmpc up --record`"
        )
    return Track(leading=w[:n, 0].copy(), trailing=w[:n, 1].copy(), dt=dt, description=f"replay of {path}")


class TrackNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = declare(self, PARAMS)
        source = f"node '{NODE_NAME}' parameter"
        vehicle = load_params(p["vehicle_params"] or None)
        if p["track"].startswith(REPLAY):
            self.track = replayed_track(p["track"][len(REPLAY) :], vehicle, p["duration"], f"{source} 'track'")
        else:
            self.track = make_track(p["track"], vehicle, p["duration"], p["seed"], source=f"{source} 'track'")
        self.w = self.track.inputs()
        self.clock = SampleClock.from_seconds(vehicle.sample_time)
        self.lookahead = int(p["lookahead"])
        self.sent = -1  # highest sample index published
        self.resent = 0
        self.rejections = Rejections(self.get_logger())
        self.guard = StampGuard(c.STEP_TOPIC)
        self.pub = self.create_publisher(
            c.JointState, c.TRACK_TOPIC, c.TRACK_QOS, event_callbacks=c.hot_publisher_events()
        )
        # w[0] waits for the sim, and for a recorder when one is awaited (railmpc up --record)
        min_subscribers = int(p["min_track_subscribers"])
        self.start_gate = SubscriberGate([(self.pub, min_subscribers)], settle=min_subscribers > 1)
        self.create_subscription(
            c.Header, c.STEP_TOPIC, self.on_step, c.STEP_QOS, event_callbacks=c.hot_subscription_events()
        )
        self.diag = self.create_publisher(c.DiagnosticArray, c.DIAGNOSTICS_TOPIC, c.DIAGNOSTICS_QOS)
        self.create_timer(p["diagnostics_period"], self.publish_diagnostics)
        if p["realtime_priority"] > 0:
            set_realtime_priority(int(p["realtime_priority"]), self.get_logger())
        self.get_logger().info(f"{self.track.description}: {len(self.w)} samples at {vehicle.sample_time:g} s")

    def on_step(self, msg: c.Header) -> None:
        try:
            stamp, mode = decode_step(msg)
            k = self.clock.step(stamp, c.STEP_TOPIC)
            if mode == "lockstep" and k > self.sent + 1:  # a lock-step sim cannot be past what it was sent
                raise MessageError(c.STEP_TOPIC, "stamp", f"step {k} is beyond the samples sent (up to {self.sent})")
            repeat = self.guard.check(stamp)
        except MessageError as err:
            self.rejections.note(err)
            return
        if self.sent < 0 and not self.start_gate.ready():
            return  # the sim re-sends its step until we answer
        n = len(self.w)
        if repeat:  # the sim is still waiting: re-send what it may have lost
            for j in range(k, min(self.sent, n - 1) + 1):
                self.pub.publish(encode_track(self.clock.stamp(j), self.w[j]))
                self.resent += 1
        for j in range(max(self.sent + 1, k), min(k + self.lookahead, n - 1) + 1):
            self.pub.publish(encode_track(self.clock.stamp(j), self.w[j]))
            self.sent = j

    def publish_diagnostics(self) -> None:
        values = {"samples": len(self.w), "published": self.sent + 1, "resent": self.resent}
        values.update(self.rejections.as_values())
        level = "warn" if self.rejections.total else "ok"
        self.diag.publish(encode_diagnostics(time.time_ns(), NODE_NAME, level, self.track.description, values))


def main() -> int:
    return run_node(TrackNode)


if __name__ == "__main__":
    raise SystemExit(main())
