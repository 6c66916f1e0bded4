"""An MCAP writer that produces files as rosbag2's MCAP storage plugin does (ROS 2 Jazzy), fed with raw CDR.

What a file holds, in order (docs/architecture.md, "MCAP as rosbag2 writes it"; docs/recorder.md, "File format"):

- Header: profile `ros2`.
- Metadata `railmpc` (our own, written first so it survives a crash): the run configuration.
- Schema records, one per type, name `pkg/msg/Type`, encoding `ros2msg`, data = the `.msg` text with its
  dependencies (see `msg_definitions`); Channel records, message encoding `cdr`, metadata
  `offered_qos_profiles` (YAML list, the nine keys with Jazzy's string enums) and `topic_type_hash`.
  Schemas and channels are written outside chunks, before the first message that uses them.
- Chunks (uncompressed, chunk CRC 0 as rosbag2's `noChunkCRC`) of Message records: log time = receive
  time, publish time = send time (ns since the Unix epoch), sequence = the publisher's sequence number;
  each chunk followed by its MessageIndex records. A chunk is closed when it exceeds `chunk_size` bytes
  or when its oldest message is older than `max_chunk_age` (see `poll`), and each closed chunk is handed
  to the operating system at once: a killed writer leaves a file whose every closed chunk is readable.
- On `close()`: metadata `rosbag2` / `serialized_metadata` (BagMetadata version 9, as rosbag2 writes it
  at the end of a recording), DataEnd, the summary (schemas, channels, statistics, chunk indexes,
  metadata indexes, summary offsets), Footer with the summary CRC, and the closing magic.

Errors: the file is created exclusively (an existing log is never overwritten); an OSError while
writing (disk full, file size limit) raises `RecordingError` naming the file, after cutting the file
back to the end of the last complete chunk so that what was written stays readable.
"""

from __future__ import annotations

import os
import re
import struct
import time
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from railmpc_core.graph import from_ns, to_ns

from recorder.msg_definitions import SCHEMA_ENCODING, MessageDefinitionCache

MAGIC = b"\x89MCAP0\r\n"
PROFILE = "ros2"
MESSAGE_ENCODING = "cdr"
BAG_METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
RAILMPC_METADATA = "railmpc"
DEFAULT_CHUNK_SIZE = 64 * 1024  # bytes; rosbag2's default is 768 KiB, small chunks lose less on a crash
DEFAULT_MAX_CHUNK_AGE = 0.25  # s: the most data a killed recorder loses is this plus one poll period
INFINITE_NS = 9223372036854775807  # RMW_DURATION_INFINITE in ns

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time
_MESSAGE_FIXED = 2 + 4 + 8 + 8


def _library_identifier() -> str:
    try:
        from importlib.metadata import version

        return f"railmpc recorder (mcap-python {version('mcap')})"
    except Exception:  # noqa: BLE001 - metadata lookup is best effort
        return "railmpc recorder"


class RecordingError(RuntimeError):
    """The log file cannot be created or written; the message names the file and the cause."""


@dataclass(frozen=True)
class OfferedQos:
    """One publisher's offered QoS as rosbag2 stores it (strings as rmw_qos_*_policy_to_str gives them)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False


def _duration_yaml(ns: int, indent: str) -> str:
    sec, nsec = from_ns(ns)
    return f"\n{indent}  sec: {sec}\n{indent}  nsec: {nsec}"


def qos_yaml(profiles: Sequence[OfferedQos], indent: str = "") -> str:
    """The YAML list of QoS profiles exactly as yaml-cpp's `YAML::Dump` writes it in rosbag2 (no final newline)."""
    if not profiles:
        return "[]"
    items = []
    for p in profiles:
        lines = [
            f"{indent}- history: {p.history}",
            f"{indent}  depth: {p.depth}",
            f"{indent}  reliability: {p.reliability}",
            f"{indent}  durability: {p.durability}",
            f"{indent}  deadline:" + _duration_yaml(p.deadline_ns, indent + "  "),
            f"{indent}  lifespan:" + _duration_yaml(p.lifespan_ns, indent + "  "),
            f"{indent}  liveliness: {p.liveliness}",
            f"{indent}  liveliness_lease_duration:" + _duration_yaml(p.liveliness_lease_duration_ns, indent + "  "),
            f"{indent}  avoid_ros_namespace_conventions: {'true' if p.avoid_ros_namespace_conventions else 'false'}",
        ]
        items.append("\n".join(lines))
    return "\n".join(items)


def parse_qos_yaml(text: str) -> list[OfferedQos]:
    """The inverse of `qos_yaml` (any rosbag2 v9 `offered_qos_profiles` text); ValueError if it is not one."""
    import yaml

    def ns(d: object) -> int:
        if not isinstance(d, dict):
            raise ValueError(f"QoS duration {d!r} is not {{sec, nsec}}")
        value: int = to_ns(d["sec"], d["nsec"])
        return value

    try:
        items = yaml.safe_load(text) or []
        return [
            OfferedQos(
                history=str(p["history"]),
                depth=int(p["depth"]),
                reliability=str(p["reliability"]),
                durability=str(p["durability"]),
                deadline_ns=ns(p["deadline"]),
                lifespan_ns=ns(p["lifespan"]),
                liveliness=str(p["liveliness"]),
                liveliness_lease_duration_ns=ns(p["liveliness_lease_duration"]),
                avoid_ros_namespace_conventions=bool(p["avoid_ros_namespace_conventions"]),
            )
            for p in items
        ]
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"offered_qos_profiles {text[:60]!r}... is not a rosbag2 QoS list: {exc}") from None


@dataclass
class _Topic:
    name: str
    type_name: str
    channel_id: int
    offered_qos: list[OfferedQos]
    type_hash: str
    count: int = 0


@dataclass
class _OpenChunk:
    buffer: bytearray = field(default_factory=bytearray)
    start_time: int = 0
    end_time: int = 0
    count: int = 0
    opened_at: float = 0.0  # monotonic s of the first message
    index: dict[int, list[int]] = field(default_factory=dict)  # channel -> [log_time, offset, ...]


_PLAIN = re.compile(r"^[A-Za-z/_][A-Za-z0-9/_.\-]*$")
_YAML_WORDS = frozenset({"true", "false", "null", "yes", "no", "on", "off", "y", "n"})


def _yaml_scalar(value: str) -> str:
    """A string scalar the way yaml-cpp emits it: plain when unambiguous, double-quoted otherwise."""
    if _PLAIN.match(value) and value.lower() not in _YAML_WORDS:
        return value
    escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{escaped}"'


class McapWriter:
    """Write one rosbag2-compatible `.mcap` file from raw CDR messages.

    Typical use (single thread; the recorder's executor thread)::

        writer = McapWriter(path, run_config={"controller": "passive"})
        ch = writer.add_topic("/railmpc/vehicle", "sensor_msgs/msg/JointState", [OfferedQos()], "RIHS01_...")
        writer.write(ch, cdr_bytes, log_time_ns, publish_time_ns)
        writer.poll()  # from a timer: closes a chunk older than max_chunk_age
        writer.close()
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        run_config: Mapping[str, str] | None = None,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        max_chunk_age: float = DEFAULT_MAX_CHUNK_AGE,
        definitions: MessageDefinitionCache | None = None,
        ros_distro: str = ROS_DISTRO,
        chunk_crc: bool = False,
    ) -> None:
        self.path = Path(path)
        if chunk_size <= 0:
            raise ValueError(f"chunk_size {chunk_size} must be positive")
        if not max_chunk_age > 0:
            raise ValueError(f"max_chunk_age {max_chunk_age} s must be positive")
        self.chunk_size = chunk_size
        self.max_chunk_age = max_chunk_age
        self.definitions = definitions or MessageDefinitionCache()
        self.ros_distro = ros_distro
        self.chunk_crc = chunk_crc
        try:
            self._file = open(self.path, "xb")  # noqa: SIM115 - closed in close()/abort()
        except FileExistsError:
            raise RecordingError(f"log file {str(self.path)!r} already exists; refusing to overwrite it") from None
        except OSError as exc:
            raise RecordingError(f"cannot create log file {str(self.path)!r}: {exc.strerror or exc}") from None
        self._offset = 0
        self._good_end = 0  # end of the last complete record group on disk
        self._closed = False
        self._failed: str | None = None
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._topics: dict[str, _Topic] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._chunk = _OpenChunk()
        self._message_count = 0
        self._start_time: int | None = None
        self._end_time = 0
        self._chunk_count = 0
        try:
            self._emit(MAGIC + self._record(Header(profile=PROFILE, library=_library_identifier())))
            if run_config is not None:
                self.add_metadata(RAILMPC_METADATA, run_config)
            self._sync()
        except BaseException:
            self.abort()
            raise

    # -- low level -------------------------------------------------------------------------------
    @staticmethod
    def _record(record: object) -> bytes:
        builder = RecordBuilder()
        record.write(builder)  # type: ignore[attr-defined]
        return bytes(builder.end())

    def _emit(self, data: bytes | bytearray) -> None:
        """Append `data` to the file and hand it to the OS; on failure cut back to the last good end."""
        if self._failed is not None:
            raise RecordingError(self._failed)
        try:
            self._file.write(data)
            self._file.flush()
        except OSError as exc:
            self._failed = (
                f"writing log file {str(self.path)!r} failed at byte {self._offset}: {exc.strerror or exc}; "
                f"the file keeps the {self._message_count - self._chunk.count} messages written before"
            )
            self._truncate_to_good_end()
            raise RecordingError(self._failed) from None
        self._offset += len(data)
        self._good_end = self._offset

    def _truncate_to_good_end(self) -> None:
        try:
            self._file.truncate(self._good_end)
        except (OSError, ValueError):
            pass
        try:
            os.ftruncate(self._file.fileno(), self._good_end)
        except (OSError, ValueError):
            pass

    def _sync(self) -> None:
        try:
            os.fsync(self._file.fileno())
        except OSError:
            pass

    # -- topics ----------------------------------------------------------------------------------
    def add_topic(
        self,
        topic: str,
        type_name: str,
        offered_qos: Sequence[OfferedQos] = (),
        type_hash: str = "",
        schema_data: bytes | None = None,
    ) -> int:
        """Register a topic (schema once per type, one channel per topic) and return its channel id.

        `schema_data`: the schema text to store (default: built from the installed `.msg` files).
        """
        if topic in self._topics:
            existing = self._topics[topic]
            if existing.type_name != type_name:
                raise ValueError(f"topic {topic!r} is already recorded as {existing.type_name}, not {type_name}")
            return existing.channel_id
        schema = self._schemas.get(type_name)
        records = b""
        if schema is None:
            data = schema_data if schema_data is not None else self.definitions.full_text(type_name).encode("utf-8")
            schema = Schema(id=len(self._schemas) + 1, name=type_name, encoding=SCHEMA_ENCODING, data=data)
            records += self._record(schema)
        channel_id = len(self._channels) + 1
        channel = Channel(
            id=channel_id,
            topic=topic,
            message_encoding=MESSAGE_ENCODING,
            schema_id=schema.id,
            metadata={"offered_qos_profiles": qos_yaml(offered_qos), "topic_type_hash": type_hash},
        )
        records += self._record(channel)
        self._emit(records)
        self._schemas[type_name] = schema
        self._channels[channel_id] = channel
        self._topics[topic] = _Topic(topic, type_name, channel_id, list(offered_qos), type_hash)
        return channel_id

    @property
    def counts(self) -> dict[str, int]:
        """Messages written (or buffered in the open chunk) per topic."""
        return {t.name: t.count for t in self._topics.values()}

    @property
    def message_count(self) -> int:
        return self._message_count

    # -- messages --------------------------------------------------------------------------------
    def write(self, channel_id: int, data: bytes, log_time: int, publish_time: int, sequence: int = 0) -> None:
        """Add one raw CDR message (times in ns since the epoch: log = receive, publish = send)."""
        if self._failed is not None:
            raise RecordingError(self._failed)
        chunk = self._chunk
        if chunk.count == 0:
            chunk.start_time = chunk.end_time = log_time
            chunk.opened_at = time.monotonic()
        elif log_time < chunk.start_time:
            chunk.start_time = log_time
        elif log_time > chunk.end_time:
            chunk.end_time = log_time
        entry = chunk.index.get(channel_id)
        if entry is None:
            if channel_id not in self._channels:
                raise ValueError(f"channel id {channel_id} was not returned by add_topic()")
            entry = chunk.index[channel_id] = []
        entry.append(log_time)
        entry.append(len(chunk.buffer))
        chunk.buffer += _MESSAGE_HEAD.pack(
            Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence & 0xFFFFFFFF, log_time, publish_time
        )
        chunk.buffer += data
        chunk.count += 1
        self._message_count += 1
        self._topic_by_channel(channel_id).count += 1
        if self._start_time is None or log_time < self._start_time:
            self._start_time = log_time
        if log_time > self._end_time:
            self._end_time = log_time
        if len(chunk.buffer) >= self.chunk_size:
            self.flush()

    def _topic_by_channel(self, channel_id: int) -> _Topic:
        return self._topics[self._channels[channel_id].topic]

    def poll(self) -> None:
        """Close the open chunk if its first message is older than `max_chunk_age` (call from a timer)."""
        if self._chunk.count and time.monotonic() - self._chunk.opened_at >= self.max_chunk_age:
            self.flush()

    def flush(self) -> None:
        """Write the open chunk and its message indexes to the file now (nothing if it is empty)."""
        chunk = self._chunk
        if chunk.count == 0:
            return
        records = bytes(chunk.buffer)
        compression = b""
        crc = zlib.crc32(records) if self.chunk_crc else 0
        head = struct.pack(
            "<BQQQQI",
            Opcode.CHUNK,
            8 + 8 + 8 + 4 + 4 + len(compression) + 8 + len(records),
            chunk.start_time,
            chunk.end_time,
            len(records),
            crc,
        )
        chunk_record = head + struct.pack("<I", len(compression)) + compression + struct.pack("<Q", len(records))
        chunk_start = self._offset
        chunk_length = len(chunk_record) + len(records)
        index_bytes = bytearray()
        index_offsets: dict[int, int] = {}
        for channel_id in sorted(chunk.index):
            pairs = chunk.index[channel_id]
            index_offsets[channel_id] = chunk_start + chunk_length + len(index_bytes)
            index_bytes += struct.pack(
                "<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + 8 * len(pairs), channel_id, 8 * len(pairs)
            )
            index_bytes += struct.pack(f"<{len(pairs)}Q", *pairs)
        self._emit(chunk_record + records + index_bytes)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.start_time,
                message_end_time=chunk.end_time,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=index_offsets,
                message_index_length=len(index_bytes),
                compression="",
                compressed_size=len(records),
                uncompressed_size=len(records),
            )
        )
        self._chunk_count += 1
        self._chunk = _OpenChunk()

    # -- metadata --------------------------------------------------------------------------------
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record now (outside chunks) and index it in the summary."""
        bad = {k: type(v).__name__ for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)}
        if bad:
            raise TypeError(f"metadata {name!r}: keys and values must be strings, got {bad}")
        record = self._record(Metadata(name=name, metadata=dict(data)))
        offset = self._offset
        self._emit(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))

    def bag_metadata_yaml(self) -> str:
        """BagMetadata (version 9) as rosbag2 serialises it into the `rosbag2` metadata record."""
        start = self._start_time or 0
        duration = self._end_time - start if self._message_count else 0
        file_name = self.path.name
        lines = [
            f"version: {BAG_METADATA_VERSION}",
            "storage_identifier: mcap",
            "duration:",
            f"  nanoseconds: {duration}",
            "starting_time:",
            f"  nanoseconds_since_epoch: {start}",
            f"message_count: {self._message_count}",
        ]
        if self._topics:
            lines.append("topics_with_message_count:")
            for t in self._topics.values():
                lines += [
                    "  - topic_metadata:",
                    f"      name: {_yaml_scalar(t.name)}",
                    f"      type: {_yaml_scalar(t.type_name)}",
                    f"      serialization_format: {MESSAGE_ENCODING}",
                ]
                qos = qos_yaml(t.offered_qos, indent="        ")
                lines.append("      offered_qos_profiles:" + (" []" if qos == "[]" else "\n" + qos))
                lines += [f"      type_description_hash: {_yaml_scalar(t.type_hash)}", f"    message_count: {t.count}"]
        else:
            lines.append("topics_with_message_count: []")
        lines += [
            'compression_format: ""',
            'compression_mode: ""',
            "relative_file_paths:",
            f"  - {_yaml_scalar(file_name)}",
            "files:",
            f"  - path: {_yaml_scalar(file_name)}",
            "    starting_time:",
            f"      nanoseconds_since_epoch: {start}",
            "    duration:",
            f"      nanoseconds: {duration}",
            f"    message_count: {self._message_count}",
            "custom_data: ~",
            f"ros_distro: {self.ros_distro}",
        ]
        return "\n".join(lines)

    # -- finish ----------------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the file: last chunk, `rosbag2` metadata, summary and footer. Idempotent."""
        if self._closed:
            return
        if self._failed is not None:
            self.abort()
            raise RecordingError(self._failed)
        try:
            self.flush()
            self.add_metadata("rosbag2", {"serialized_metadata": self.bag_metadata_yaml()})
            self._emit(self._record(DataEnd(data_section_crc=0)))
            self._emit(self._summary_and_footer())
            self._sync()
        finally:
            self._closed = True
            self._file.close()

    def abort(self) -> None:
        """Close the file without a summary (what a crash leaves, minus the open chunk)."""
        if not self._closed:
            self._closed = True
            try:
                self._file.close()
            except OSError:
                pass

    def _summary_and_footer(self) -> bytes:
        summary_start = self._offset
        out = bytearray()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[bytes]) -> None:
            if not records:
                return
            start = len(out)
            for r in records:
                out.extend(r)
            offsets.append(
                SummaryOffset(group_opcode=opcode, group_start=summary_start + start, group_length=len(out) - start)
            )

        group(Opcode.SCHEMA, [self._record(s) for s in self._schemas.values()])
        group(Opcode.CHANNEL, [self._record(c) for c in self._channels.values()])
        counts = {t.channel_id: t.count for t in self._topics.values() if t.count}
        stats = Statistics(
            message_count=self._message_count,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=len(self._metadata_indexes),
            chunk_count=self._chunk_count,
            message_start_time=self._start_time or 0,
            message_end_time=self._end_time,
            channel_message_counts=counts,
        )
        group(Opcode.STATISTICS, [self._record(stats)])
        group(Opcode.CHUNK_INDEX, [self._record(c) for c in self._chunk_indexes])
        group(Opcode.METADATA_INDEX, [self._record(m) for m in self._metadata_indexes])
        summary_offset_start = summary_start + len(out)
        for o in offsets:
            out.extend(self._record(o))
        crc = zlib.crc32(out)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start), crc)
        footer = self._record(
            Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc)
        )
        return bytes(out) + footer + MAGIC

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self.close()
        else:
            try:
                self.close()
            except RecordingError:
                pass
