"""The MCAP writer without ROS processes: files read back by independent readers (rosbags, mcap), schema
text as rosbag2 builds it, QoS YAML, crash and write-failure behaviour."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from mcap.records import Message
from mcap.stream_reader import StreamReader
from recorder.analyse import read_log
from recorder.mcap_writer import McapWriter, OfferedQos, RecordingError, qos_yaml
from recorder.msg_definitions import DELIMITER, MessageDefinitionCache
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from synthetic import TYPESTORE, joint_state_cdr

SHARE = Path(sys.prefix) / "share"


def msg_text(pkg: str, name: str) -> str:
    return (SHARE / pkg / "msg" / f"{name}.msg").read_bytes().decode()


def test_schema_text_is_rosbag2s_concatenation() -> None:
    # rosbag2_storage_mcap's message_definition_cache: root text, then per dependency (sorted, depth
    # first, each once) "\n" + 80 '=' + "\nMSG: pkg/Type\n" + its text.
    cache = MessageDefinitionCache([Path(sys.prefix)])
    expected = (
        msg_text("sensor_msgs", "JointState")
        + "\n" + DELIMITER + "MSG: std_msgs/Header\n" + msg_text("std_msgs", "Header")
        + "\n" + DELIMITER + "MSG: builtin_interfaces/Time\n" + msg_text("builtin_interfaces", "Time")
    )  # fmt: skip
    assert cache.full_text("sensor_msgs/msg/JointState") == expected
    text = cache.full_text("diagnostic_msgs/msg/DiagnosticArray")
    order = [line[5:] for line in text.splitlines() if line.startswith("MSG: ")]
    assert order == [
        "diagnostic_msgs/DiagnosticStatus",
        "diagnostic_msgs/KeyValue",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ]
    assert len(DELIMITER) == 81 and text.startswith(msg_text("diagnostic_msgs", "DiagnosticArray"))
    with pytest.raises(LookupError, match="no nope_msgs/msg/Thing.msg"):
        cache.full_text("nope_msgs/msg/Thing")
    with pytest.raises(ValueError, match="'not a type'"):
        cache.full_text("not a type")


def test_qos_yaml_has_the_nine_keys_with_jazzy_strings() -> None:
    text = qos_yaml([OfferedQos(history="unknown", depth=0, reliability="best_effort")])
    (profile,) = yaml.safe_load(text)
    assert list(profile) == [
        "history",
        "depth",
        "reliability",
        "durability",
        "deadline",
        "lifespan",
        "liveliness",
        "liveliness_lease_duration",
        "avoid_ros_namespace_conventions",
    ]
    assert profile["reliability"] == "best_effort" and profile["history"] == "unknown"
    assert profile["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert qos_yaml([]) == "[]" and not text.endswith("\n")


def write_sample(path: Path, n: int = 2000, **kw) -> list[bytes]:
    payloads = []
    with McapWriter(path, run_config={"controller": "test", "seed": "4"}, **kw) as w:
        qos = [OfferedQos(history="unknown", depth=0, reliability="best_effort")]
        joint = w.add_topic("/test/joint", "sensor_msgs/msg/JointState", qos, "RIHS01_" + "ab" * 32)
        diag = w.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", [OfferedQos()])
        for k in range(n):
            data = joint_state_cdr(k * 1_000_000, ["a"], position=[float(k)])
            payloads.append(data)
            w.write(joint, data, 10_000 + k * 1_000_000, 9_000 + k * 1_000_000, k + 1)
            if k % 100 == 0:
                msg = TYPESTORE.types["diagnostic_msgs/msg/DiagnosticArray"](
                    header=TYPESTORE.types["std_msgs/msg/Header"](
                        stamp=TYPESTORE.types["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id=""
                    ),
                    status=[],
                )
                w.write(diag, bytes(TYPESTORE.serialize_cdr(msg, "diagnostic_msgs/msg/DiagnosticArray")), k, k)
    return payloads


def test_rosbags_reads_every_message(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    payloads = write_sample(path)
    # rosbags builds its types from the schemas in the file (empty default store): nothing of ours.
    with AnyReader([path], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {"/test/joint": 2000, "/diagnostics": 20}
        joint = next(c for c in reader.connections if c.topic == "/test/joint")
        (qos,) = joint.ext.offered_qos_profiles
        assert qos.reliability.name == "BEST_EFFORT" and qos.depth == 0
        positions, times = [], []
        for conn, t, raw in reader.messages(connections=[joint]):
            positions.append(reader.deserialize(raw, conn.msgtype).position[0])
            times.append(t)
        decoded_diag = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages() if c.topic[1] == "d"]
    assert positions == [float(k) for k in range(2000)]
    assert times == [10_000 + k * 1_000_000 for k in range(2000)]  # log time = receive time
    assert [d.header.stamp.sec for d in decoded_diag] == list(range(0, 2000, 100))
    contents = read_log(path)
    assert contents.complete and [m.data for m in contents.messages if m.channel_id == 1] == payloads
    meta = contents.metadata
    assert meta["railmpc"] == {"controller": "test", "seed": "4"}
    bag = yaml.safe_load(meta["rosbag2"]["serialized_metadata"])
    assert bag["version"] == 9 and bag["storage_identifier"] == "mcap" and bag["message_count"] == 2020
    topics = {t["topic_metadata"]["name"]: t for t in bag["topics_with_message_count"]}
    assert topics["/test/joint"]["message_count"] == 2000
    assert topics["/test/joint"]["topic_metadata"]["type_description_hash"] == "RIHS01_" + "ab" * 32
    assert topics["/test/joint"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert bag["relative_file_paths"] == ["run.mcap"] and bag["ros_distro"] == "jazzy"
    channel = contents.topic_channels()["/test/joint"]
    assert channel.message_encoding == "cdr" and set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
    assert contents.schemas[channel.schema_id].name == "sensor_msgs/msg/JointState"
    assert contents.schemas[channel.schema_id].encoding == "ros2msg"


def test_mcap_reader_validates_the_file(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    write_sample(path, chunk_size=8192)
    records = list(StreamReader(open(path, "rb"), validate_crcs=True).records)  # summary CRC checked
    assert sum(isinstance(r, Message) for r in records) == 2020
    with open(path, "rb") as f:
        reader = make_reader(f)
        header, summary = reader.get_header(), reader.get_summary()
        assert header.profile == "ros2"
        assert summary is not None and summary.statistics.message_count == 2020
        assert len(summary.chunk_indexes) > 5  # small chunks
        assert sum(1 for _ in reader.iter_messages(topics=["/test/joint"])) == 2000


def test_never_overwrites_and_names_an_unwritable_place(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(RecordingError, match="already exists"):
        McapWriter(path)
    assert path.read_bytes() == b"precious"
    target = Path("/sys/fs/railmpc-test.mcap") if os.geteuid() == 0 else tmp_path / "ro" / "x.mcap"
    if os.geteuid() != 0:
        target.parent.mkdir()
        target.parent.chmod(0o500)
    with pytest.raises(RecordingError, match=f"cannot create log file '{target}': Permission denied"):
        McapWriter(target)


def test_an_old_chunk_is_closed_by_poll(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    w = McapWriter(path, max_chunk_age=0.1)
    ch = w.add_topic("/test/joint", "sensor_msgs/msg/JointState")
    w.write(ch, joint_state_cdr(0, [], position=[1.0]), 1, 1)
    w.poll()
    size = path.stat().st_size
    time.sleep(0.15)
    w.poll()
    assert path.stat().st_size > size  # the chunk is on disk without close(): what a SIGKILL would leave
    contents = read_log(path)
    assert len(contents.messages) == 1 and contents.truncated and not contents.complete
    w.close()
    assert read_log(path).complete


def test_write_failure_keeps_complete_chunks_readable(tmp_path: Path) -> None:
    # A real kernel write error: the file size limit (RLIMIT_FSIZE) makes write() fail with EFBIG, as a
    # full disk fails with ENOSPC; Python ignores SIGXFSZ, so the error reaches the writer.
    path = tmp_path / "run.mcap"
    code = f"""
import resource, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from synthetic import joint_state_cdr
from recorder.mcap_writer import McapWriter, RecordingError
resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))
w = McapWriter({str(path)!r}, chunk_size=10_000)
ch = w.add_topic("/test/joint", "sensor_msgs/msg/JointState")
try:
    for k in range(100_000):
        w.write(ch, joint_state_cdr(k, [], position=[float(k)]), k, k)
except RecordingError as exc:
    print(exc)
    w.abort()
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert f"writing log file '{path}' failed" in result.stdout and "File too large" in result.stdout
    assert path.stat().st_size <= 150_000
    contents = read_log(path)
    positions = [TYPESTORE.deserialize_cdr(m.data, "sensor_msgs/msg/JointState").position[0] for m in contents.messages]
    assert len(positions) > 1000 and positions == [float(k) for k in range(len(positions))]
    assert contents.truncated is not None and "not finished" in contents.truncated


def test_a_nearly_full_file_system_is_refused_at_start(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import shutil

    from recorder import record_node

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(record_node.shutil, "disk_usage", lambda _: usage._replace(free=3 * 2**20))
    with pytest.raises(RecordingError, match=r"only 3.0 MiB free for '.*run.mcap'"):
        record_node.check_free_space(tmp_path / "run.mcap")


def test_the_dds_profile_applies_only_to_fast_dds_on_localhost() -> None:
    from recorder.record_node import DDS_PROFILE, configure_dds

    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert configure_dds(env) == str(DDS_PROFILE) and env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(DDS_PROFILE)
    assert "<port_queue_capacity>16384</port_queue_capacity>" in DDS_PROFILE.read_text()
    mine = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "FASTRTPS_DEFAULT_PROFILES_FILE": "/my/profile.xml"}
    assert configure_dds(mine) is None and mine["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/my/profile.xml"
    assert configure_dds({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}) is None
    assert (
        configure_dds({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
        is None
    )


def test_message_indexes_point_at_their_messages(tmp_path: Path) -> None:
    # What time-ordered readers (rosbag2's LogTimeOrder, mcap's seeking reader) use: chunk index ->
    # message index records -> (log time, offset in the chunk's records) of every message.
    import io
    import struct

    from mcap.reader import make_reader
    from mcap.records import Chunk, MessageIndex

    def first_record(buf: bytes) -> object:
        return next(iter(StreamReader(io.BytesIO(buf), skip_magic=True, emit_chunks=True).records))

    path = tmp_path / "run.mcap"
    write_sample(path, chunk_size=8192)
    data = path.read_bytes()
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert summary is not None
    seen = 0
    for index in summary.chunk_indexes:
        start = index.chunk_start_offset
        chunk = first_record(data[start:])
        assert isinstance(chunk, Chunk)
        assert 9 + struct.unpack_from("<Q", data, start + 1)[0] == index.chunk_length
        for channel_id, offset in index.message_index_offsets.items():
            message_index = first_record(data[offset:])
            assert isinstance(message_index, MessageIndex) and message_index.channel_id == channel_id
            for log_time, record_offset in message_index.records:
                message = first_record(chunk.data[record_offset:])
                assert isinstance(message, Message)
                assert message.channel_id == channel_id and message.log_time == log_time
                seen += 1
    assert seen == 2020
