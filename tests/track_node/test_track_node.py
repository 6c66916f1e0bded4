"""The track node as a process: paced by /railmpc/step, it serves exactly the core's track."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from railmpc_core.params import load_params
from railmpc_core.track import make_track
from railmpc_msgs_py.convert import decode_track, encode_step

from railmpc_msgs_py import contract as c
from tests.railmpc_bringup.graph import Graph, Probe, next_domain, wait_for


def test_track_follows_the_step_handshake(tmp_path: Path) -> None:
    domain = next_domain()
    csv = tmp_path / "profile.csv"
    csv.write_text("distance_m, vertical_position_m\n0, 0\n50, 0.01\n100, 0\n200, 0\n")
    with Graph(domain, tmp_path) as graph, Probe(domain) as probe:
        samples = probe.record(c.TRACK_TOPIC, c.JointState, c.TRACK_QOS, decode_track)
        step = probe.publisher(c.STEP_TOPIC, c.Header, c.STEP_QOS)
        graph.start("track", track=f"csv:{csv}", duration=0.5)
        wait_for(lambda: step.get_subscription_count() > 0, 30.0, "the track node")
        step.publish(encode_step(0, "lockstep"))
        wait_for(lambda: len(samples) == c.LOOKAHEAD + 1, 10.0, "the look-ahead window")
        step.publish(encode_step(4_000_000, "lockstep"))
        wait_for(lambda: len(samples) == c.LOOKAHEAD + 5, 10.0, "the window moving on")
        step.publish(encode_step(4_000_000, "lockstep"))  # a repeat: the sim is waiting, re-send w[4..]
        wait_for(lambda: len(samples) == 2 * c.LOOKAHEAD + 6, 10.0, "the re-sent samples")
        time.sleep(0.1)
    got = [s for _, s in samples]
    track = make_track(f"csv:{csv}", load_params(), 0.5, 1).inputs()
    assert [s.stamp_ns for s in got[: c.LOOKAHEAD + 5]] == [k * 1_000_000 for k in range(c.LOOKAHEAD + 5)]
    for s in got:
        assert np.array_equal(s.velocity, track[s.stamp_ns // 1_000_000])
    assert [s.stamp_ns // 1_000_000 for s in got[c.LOOKAHEAD + 5 :]] == list(range(4, 4 + c.LOOKAHEAD + 1))
