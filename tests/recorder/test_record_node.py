"""The recorder node between real processes over DDS: read back by rosbags, SIGINT/SIGTERM/SIGKILL, an
unwritable directory, a write failure at run time, and a replayed log recorded again."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from publisher import TOPIC_ARGS
from recorder.analyse import analyse_run, load_run, read_log
from recorder.control import RecorderFailed, start_recorder
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from synthetic import write_run
from test_analyse import sinusoid_run

from railmpc_msgs_py import contract as c

HERE = Path(__file__).resolve().parent
RECORDED = [a.split("=", 1)[1] for a in TOPIC_ARGS]  # /test/joint (best effort), /test/imu (reliable)


def publish(env: dict[str, str], *args: str, timeout: float = 60.0) -> dict[str, int]:
    result = subprocess.run(
        [sys.executable, str(HERE / "publisher.py"), *args], env=env, capture_output=True, text=True, timeout=timeout
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])["published"]


def test_recorded_file_read_back_by_rosbags(tmp_path: Path, ros_env: dict[str, str]) -> None:
    rec = start_recorder(tmp_path, env=ros_env, topics=RECORDED, run_config={"controller": "test", "seed": 11})
    published = publish(ros_env, "--count", "1000", "--rate", "1000")
    assert rec.wait_matched(timeout=1.0)
    result = rec.stop()
    assert result.returncode == 0 and result.error is None
    assert result.counts == published == {"/test/joint": 1000, "/test/imu": 1000, "/diagnostics": 10}
    assert result.path.parent == tmp_path and result.path.suffix == ".mcap"
    # rosbags, with no type of its own (types from the file's schemas): every message decoded.
    with AnyReader([result.path], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == published
        values: dict[str, list[float]] = {t: [] for t in published}
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/test/joint":
                values[conn.topic].append(msg.position[0])
            elif conn.topic == "/test/imu":
                values[conn.topic].append(msg.linear_acceleration.z)
            else:
                values[conn.topic].append(float(msg.status[0].message.split()[-1]))
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert values["/test/joint"] == values["/test/imu"] == [float(k) for k in range(1000)]
    assert values["/diagnostics"] == [float(k) for k in range(0, 1000, 100)]
    assert [q.reliability.name for q in qos["/test/joint"]] == ["BEST_EFFORT"]
    assert [q.reliability.name for q in qos["/test/imu"]] == ["RELIABLE"]
    contents = read_log(result.path)
    hashes = {c.topic: c.metadata["topic_type_hash"] for c in contents.channels.values()}
    share = json.loads((Path(sys.prefix) / "share/sensor_msgs/msg/JointState.json").read_text())
    assert hashes["/test/joint"] == share["type_hashes"][0]["hash_string"]
    assert all(m.log_time >= m.publish_time > 0 for m in contents.messages)  # receive after send
    config = contents.metadata["railmpc"]
    assert config["controller"] == "test" and config["seed"] == "11" and json.loads(config["config"])["seed"] == 11
    assert "recorder" in json.loads(config["packages"]) and config["ros_domain_id"] == ros_env["ROS_DOMAIN_ID"]
    assert config["dds_profile"].endswith("fastdds_localhost.xml")  # the larger SHM queue was in effect
    bag = yaml.safe_load(contents.metadata["rosbag2"]["serialized_metadata"])
    assert bag["message_count"] == 2010 and bag["relative_file_paths"] == [result.path.name]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_finish_the_file(tmp_path: Path, ros_env: dict[str, str], sig: int) -> None:
    rec = start_recorder(tmp_path / "run.mcap", env=ros_env, topics=RECORDED)
    pub = subprocess.Popen(
        [sys.executable, str(HERE / "publisher.py"), "--forever", "--rate", "500"],
        env=ros_env,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert rec.wait_matched(timeout=10.0)
        time.sleep(1.5)
        rec.process.send_signal(sig)
        assert rec.process.wait(timeout=10) == 0
    finally:
        pub.kill()
        pub.wait()
    result = rec.stop()
    assert result.error is None and result.counts["/test/joint"] > 300
    contents = read_log(result.path)
    assert contents.complete and contents.truncated is None  # summary and footer written
    with AnyReader([result.path], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == result.counts


def test_sigkill_leaves_a_readable_file_missing_at_most_one_second(tmp_path: Path, ros_env: dict[str, str]) -> None:
    rec = start_recorder(tmp_path / "run.mcap", env=ros_env, topics=RECORDED)
    pub = subprocess.Popen(
        [sys.executable, str(HERE / "publisher.py"), "--forever", "--rate", "1000"],
        env=ros_env,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert rec.wait_matched(timeout=10.0)
        time.sleep(2.5)
        killed_at = time.time_ns()
        rec.process.kill()
        rec.process.wait(timeout=5)
    finally:
        pub.kill()
        pub.wait()
    # The mcap library's own record reader: every complete chunk, every message decoded by mcap_ros2.
    decoders = DecoderFactory()
    schemas, channels, decoded, last_log = {}, {}, 0, 0
    with open(rec.path, "rb") as f, pytest.raises(Exception) as cut:  # noqa: PT011 - the file has no end
        for record in StreamReader(f).records:
            if type(record).__name__ == "Schema":
                schemas[record.id] = record
            elif type(record).__name__ == "Channel":
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels[record.channel_id]
                decoder = decoders.decoder_for(channel.message_encoding, schemas[channel.schema_id])
                assert decoder is not None
                decoder(record.data)
                decoded += 1
                last_log = max(last_log, record.log_time)
    assert type(cut.value).__name__ == "EndOfFile"
    assert decoded > 2000
    lost = (killed_at - last_log) / 1e9
    print(f"SIGKILL: {decoded} messages readable, the last {lost:.3f} s before the kill lost")
    assert lost <= 1.0, f"lost {lost:.2f} s of data"
    contents = read_log(rec.path)  # the analyser's reader says what happened
    assert contents.truncated is not None and "not finished" in contents.truncated
    # Finished by recorder.repair, the readable part opens in rosbags too (which needs a file's end).
    from recorder.repair import repair

    counts = repair(rec.path, tmp_path / "repaired.mcap")
    assert sum(counts.values()) == decoded
    with AnyReader([tmp_path / "repaired.mcap"], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        assert sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype)) == decoded


def test_unwritable_directory_is_a_clear_error_at_start(tmp_path: Path, ros_env: dict[str, str]) -> None:
    if os.geteuid() == 0:  # root writes anywhere on a normal file system; sysfs refuses file creation
        target = "/sys/fs/railmpc-run.mcap"
    else:
        (tmp_path / "ro").mkdir(mode=0o500)
        target = str(tmp_path / "ro" / "run.mcap")
    with pytest.raises(RecorderFailed) as failed:
        start_recorder(target, env=ros_env, topics=RECORDED)
    assert "record: error:" in str(failed.value) and target in str(failed.value)
    assert "Permission denied" in str(failed.value) or "not writable" in str(failed.value)


def test_write_failure_while_recording_stops_with_the_error(tmp_path: Path, ros_env: dict[str, str]) -> None:
    # The file size limit makes write() fail with EFBIG the way a full disk fails with ENOSPC.
    path = tmp_path / "run.mcap"
    code = (
        "import resource, runpy, sys\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (120_000, 120_000))\n"
        f"sys.argv = ['record', '--output', {str(path)!r}, '--chunk-size', '8192'] + {TOPIC_ARGS!r}\n"
        "runpy.run_module('recorder.record_node', run_name='__main__')\n"
    )
    rec = subprocess.Popen([sys.executable, "-c", code], env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    pub = subprocess.Popen(
        [sys.executable, str(HERE / "publisher.py"), "--forever", "--rate", "1000"], env=ros_env, stdout=subprocess.PIPE
    )
    try:
        out, err = rec.communicate(timeout=30)
    finally:
        pub.kill()
        pub.wait()
    assert rec.returncode == 1, err.decode()
    assert f"writing log file '{path}' failed" in err.decode() and "File too large" in err.decode()
    finished = json.loads(out.decode().strip().splitlines()[-1])
    assert finished["event"] == "finished" and "File too large" in finished["error"]
    contents = read_log(path)
    assert len(contents.messages) > 300 and contents.truncated is not None


def test_replayed_log_recorded_again_gives_the_same_rms(tmp_path: Path, ros_env: dict[str, str]) -> None:
    m, u = sinusoid_run(6.0)
    original = write_run(tmp_path / "original.mcap", m, u, 1e-3, controller="replayed")
    topics = [f"{t}:sensor_msgs/msg/JointState:best_effort" for t in ("/railmpc/vehicle", "/railmpc/actuator")]
    rec = start_recorder(tmp_path / "again.mcap", env=ros_env, topics=topics, run_config={"controller": "replayed"})
    replay = subprocess.run(
        [sys.executable, "-m", "recorder.replay", str(original), "--topics", "/railmpc/vehicle", "/railmpc/actuator",
         "--json"],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert replay.returncode == 0, replay.stderr
    assert json.loads(replay.stdout.strip().splitlines()[-1])["published"] == {
        "/railmpc/vehicle": 6000,
        "/railmpc/actuator": 6000,
    }
    result = rec.stop()
    assert result.counts == {"/railmpc/vehicle": 6000, "/railmpc/actuator": 6000, "/diagnostics": 0}
    again = load_run(result.path)
    assert again.run_config["controller"] == "replayed"
    assert analyse_run(again, 1.0).to_json() == analyse_run(load_run(original), 1.0).to_json()
    log_times = [x.log_time for x in read_log(result.path).messages]
    assert 5.5 < (max(log_times) - min(log_times)) / 1e9 < 7.0  # original timing: 6 s of log take ~6 s


def test_lockstep_replay_keeps_the_track_within_the_lookahead(tmp_path: Path, ros_env: dict[str, str]) -> None:
    from recorder.replay import recorded_track
    from synthetic import write_track

    n = 300
    w = np.column_stack([np.arange(n) * 1e-3, -np.arange(n) * 1e-3])
    log = write_track(tmp_path / "track.mcap", w, 1e-3)
    stamps, values = recorded_track(log)  # the library form, no ROS
    np.testing.assert_array_equal(values, w)
    assert list(stamps) == [k * 1_000_000 for k in range(n)]
    stepper = subprocess.Popen(
        [sys.executable, str(HERE / "stepper.py"), str(n)], env=ros_env, stdout=subprocess.PIPE, text=True
    )
    replay = subprocess.run(
        [sys.executable, "-m", "recorder.replay", str(log), "--lockstep", "--lookahead", "8"],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    out, _ = stepper.communicate(timeout=60)
    assert replay.returncode == 0, replay.stderr
    got = json.loads(out.strip().splitlines()[-1])
    assert got["received"] == list(range(n)) and got["values"] == list(w[:, 0])
    assert got["ahead"] <= c.LOOKAHEAD + 1  # never more than LOOKAHEAD samples past the newest step (+1 before step 0)


def test_a_type_without_definition_is_a_clear_error_at_start(tmp_path: Path, ros_env: dict[str, str]) -> None:
    with pytest.raises(RecorderFailed) as failed:
        start_recorder(tmp_path / "run.mcap", env=ros_env, topics=["/x:nope_msgs/msg/Thing"])
    assert "topic /x: no nope_msgs/msg/Thing.msg under share/" in str(failed.value)
    assert not (tmp_path / "run.mcap").exists()  # no file for a recording that cannot start
