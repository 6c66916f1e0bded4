"""The track node as a process: paced by /railmpc/step, it serves exactly the core's track."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from railmpc_core.loop.handshake import RunDescriptor
from railmpc_core.params import load_params
from railmpc_core.track import make_track
from railmpc_msgs_py.convert import decode_track, encode_step

from railmpc_msgs_py import contract as c
from tests.railmpc_bringup.graph import Graph, Probe, next_domain, wait_for


def test_track_follows_the_step_handshake(tmp_path: Path) -> None:
    """The node makes its track for the run the sim announces (500 steps) and sends it ahead of each step."""
    run = RunDescriptor("lockstep", 500, load_params().fingerprint)
    domain = next_domain()
    csv = tmp_path / "profile.csv"
    csv.write_text("distance_m, vertical_position_m\n0, 0\n50, 0.01\n100, 0\n200, 0\n")
    with Graph(domain, tmp_path) as graph, Probe(domain) as probe:
        samples = probe.record(c.TRACK_TOPIC, c.JointState, c.TRACK_QOS, decode_track)
        step = probe.publisher(c.STEP_TOPIC, c.Header, c.STEP_QOS)
        graph.start("track", track=f"csv:{csv}")
        reader = next(s for s in probe.node.subscriptions if s.topic_name == c.TRACK_TOPIC)
        wait_for(lambda: step.get_subscription_count() > 0 and reader.get_publisher_count() > 0, 30.0, "the track node")
        # both directions matched, as the sim waits before step 0 (contract.START_SETTLE): a track sample sent
        # before the node's writer has matched this reader is lost for it (volatile), and the count is exact
        time.sleep(c.START_SETTLE)
        step.publish(encode_step(0, run))
        wait_for(lambda: len(samples) == c.LOOKAHEAD + 1, 10.0, "the look-ahead window")
        step.publish(encode_step(4_000_000, run))
        wait_for(lambda: len(samples) == c.LOOKAHEAD + 5, 10.0, "the window moving on")
        step.publish(encode_step(4_000_000, run))  # a repeat: the sim is waiting, re-send w[4..]
        wait_for(lambda: len(samples) == 2 * c.LOOKAHEAD + 6, 10.0, "the re-sent samples")
        time.sleep(0.1)
    got = [s for _, s in samples]
    track = make_track(f"csv:{csv}", load_params(), 0.5, 1).inputs()
    assert [s.stamp_ns for s in got[: c.LOOKAHEAD + 5]] == [k * 1_000_000 for k in range(c.LOOKAHEAD + 5)]
    for s in got:
        assert np.array_equal(s.velocity, track[s.stamp_ns // 1_000_000])
    assert [s.stamp_ns // 1_000_000 for s in got[c.LOOKAHEAD + 5 :]] == list(range(4, 4 + c.LOOKAHEAD + 1))


def test_a_sim_with_another_duration_or_vehicle_is_refused_in_one_line(tmp_path: Path) -> None:
    """Set explicitly, the track node's duration must agree with the sim's (both values named); the
    vehicle parameters always must (fingerprints named). Exit status 2, nothing published."""
    fingerprint = load_params().fingerprint
    cases = {
        "duration": (RunDescriptor("lockstep", 60_000, fingerprint), {"duration": 2.0},
                     "this node's duration gives 2000 steps, the sim's 60000"),
        "vehicle": (RunDescriptor("lockstep", 2000, "ffffffff"), {},
                    f"the sim's vehicle parameters (fingerprint ffffffff) differ from this node's ({fingerprint})"),
    }
    for name, (run, params, message) in cases.items():
        domain = next_domain()
        (tmp_path / name).mkdir()
        with Graph(domain, tmp_path / name) as graph, Probe(domain) as probe:
            samples = probe.record(c.TRACK_TOPIC, c.JointState, c.TRACK_QOS, decode_track)
            step = probe.publisher(c.STEP_TOPIC, c.Header, c.STEP_QOS)
            graph.start("track", **params)
            wait_for(lambda s=step: s.get_subscription_count() > 0, 30.0, "the track node")
            step.publish(encode_step(0, run))
            assert graph.wait("track", 20.0) == 2
        errors = [line for line in graph.log("track").splitlines() if "ERROR" in line or "error" in line]
        assert len(errors) == 1 and message in errors[0], graph.log("track")
        assert samples == []
