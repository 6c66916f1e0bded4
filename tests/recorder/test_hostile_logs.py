"""Logs and options a careless or hostile user gives `railmpc analyse` and `railmpc replay`: one line on stderr
naming the value, exit 2 for a usage error and 1 for a failed replay, no traceback, never NaN printed.

The logs are written without ROS (CDR from `rosbags`, tests/recorder/synthetic.py; a JSON channel with the
`mcap` library's own writer); the replay tests publish on real DDS, with a probe standing in for the sim's
step publisher where the test needs one."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer
from railmpc_core.measurement import N_MEASUREMENTS
from synthetic import write_run, write_track

RAILMPC = [sys.executable, "-m", "railmpc_core.cli.main"]
DT = 1e-3


def railmpc(*argv: str, env: dict[str, str] | None = None, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*RAILMPC, *argv], capture_output=True, text=True, timeout=timeout, env=env, check=False)


def one_line(done: subprocess.CompletedProcess[str], status: int, *words: str) -> None:
    assert done.returncode == status, done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    for word in words:
        assert word in done.stderr, done.stderr


def small_run(tmp_path: Path, bad: float | None = None) -> Path:
    m, u = np.zeros((2000, N_MEASUREMENTS)), np.zeros((2000, 2))
    m[:, 10] = np.sin(np.arange(2000) * 0.01)
    if bad is not None:
        m[700, 11] = bad
    return write_run(tmp_path / "run.mcap", m, u, DT, diagnostics=True)


def test_a_role_topic_of_another_type_is_refused(tmp_path: Path) -> None:
    path = small_run(tmp_path)
    done = railmpc("analyse", str(path), "--skip", "0", "--actuator-topic", "/railmpc/vehicle/suspension")
    assert done.returncode == 0, "a JointState topic is accepted"
    done = railmpc("analyse", str(path), "--skip", "0", "--actuator-topic", "/diagnostics")
    one_line(done, 2, "the actuator topic /diagnostics (--actuator-topic) carries diagnostic_msgs/msg/DiagnosticArray")


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_samples_are_refused_not_printed(tmp_path: Path, bad: float) -> None:
    path = small_run(tmp_path, bad)
    for extra in ((), ("--json",)):
        done = railmpc("analyse", str(path), "--skip", "0", *extra)
        one_line(done, 2, str(path), "1 samples hold NaN or Inf values (the first stamped 0.7 s)")
        assert done.stdout == ""


def json_log(path: Path) -> Path:
    """A log whose only channel carries JSON messages, as foxglove tools write them."""
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("railmpc/Fake", "jsonschema", b"{}")
        channel = writer.register_channel("/railmpc/track", "json", schema)
        for k in range(5):
            writer.add_message(channel, k, b'{"velocity": [0, 0]}', k)
        writer.finish()
    return path


def test_replay_refuses_a_channel_that_is_not_cdr(tmp_path: Path, ros_env: dict[str, str]) -> None:
    path = json_log(tmp_path / "foreign.mcap")
    one_line(railmpc("replay", str(path), env=ros_env), 2, "/railmpc/track holds 'json' messages", "'cdr'")


@pytest.mark.parametrize(
    ("option", "words"),
    [
        (["--rate", "1e-300"], ["--rate 1e-300 is outside [0.001, 1000]"]),
        (["--lockstep", "--step-topic", "bad topic!!"], ["--step-topic 'bad topic!!': not a ROS topic name"]),
    ],
)
def test_replay_refuses_bad_options(
    tmp_path: Path, ros_env: dict[str, str], option: list[str], words: list[str]
) -> None:
    path = write_track(tmp_path / "track.mcap", np.zeros((50, 2)), DT)
    one_line(railmpc("replay", str(path), *option, env=ros_env), 2, *words)


def test_lockstep_replay_without_a_sim_says_so(tmp_path: Path, ros_env: dict[str, str]) -> None:
    path = write_track(tmp_path / "track.mcap", np.zeros((50, 2)), DT)
    start = time.monotonic()
    done = railmpc("replay", str(path), "--lockstep", "--step-timeout", "1", "--wait-subscribers", "0", env=ros_env)
    one_line(done, 1, "--lockstep: no step message on /railmpc/step for 1 s: no sim is answering")
    assert time.monotonic() - start < 30


def test_lockstep_replay_ends_when_the_sim_it_feeds_has_finished(tmp_path: Path, ros_env: dict[str, str]) -> None:
    """A stand-in sim publishes steps 0..9 on the contract's step topic, then its publisher goes away (the sim's
    process ended); the replay of a 500-sample log stops there with exit 0 instead of waiting for ever."""
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    from railmpc_msgs_py import contract as c

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "railmpc_bringup"))
    from graph import Probe, wait_for

    path = write_track(tmp_path / "track.mcap", np.zeros((500, 2)), DT)
    replay = subprocess.Popen(
        [*RAILMPC, "replay", str(path), "--lockstep", "--step-timeout", "20", "--wait-subscribers", "0"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    with Probe(int(ros_env["ROS_DOMAIN_ID"]), "stand_in_sim") as probe:
        step = probe.publisher(c.STEP_TOPIC, Header, c.STEP_QOS)
        wait_for(lambda: step.get_subscription_count() > 0, 30.0, "the replay's step subscription")
        for k in range(10):
            step.publish(Header(stamp=Time(sec=0, nanosec=k * 1_000_000)))
            time.sleep(0.05)
        probe.node.destroy_publisher(step)
        out, err = replay.communicate(timeout=30)
    assert replay.returncode == 0, err
    assert "the sim finished" in err and "messages left unpublished" in err, err
    assert "Traceback" not in err
