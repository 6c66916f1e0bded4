"""The recorder node (executable `record`): every railmpc topic, raw CDR, into one rosbag2-compatible MCAP file.

    record --output runs/ [--topic /name:pkg/msg/Type[:best_effort]] ... [--run-config cfg.json] [--meta k=v]

Subscriptions are raw (`raw=True`): the CDR bytes go to the file with no Python decode. No executor:
every DRAIN_PERIOD the main loop takes what the subscriptions' queues hold (see `Recorder.drain`),
~20 us of CPU per message instead of ~110 with rclpy's executor. Log time is the DDS receive time,
publish time the publisher's source timestamp, sequence the publication sequence number.
A topic's channel (with the publishers' offered QoS and type hash, as rosbag2 records them) is written
when its first message arrives; topics that never publish get a channel at the end.

Durability: chunks are closed every `--max-chunk-age` s (and at `--chunk-size` bytes) and handed to the
OS at once, so a SIGKILL loses at most that much; SIGINT and SIGTERM finish the file (summary, footer).
A file that cannot be created is a clear error at start (exit 2); a write that fails later (disk full)
stops the recording with the error, keeping every complete chunk readable (exit 1).

Standard output carries one JSON object per line for the process that started us (see `control`):
{"event": "ready", "path": ...}, {"event": "matched", "topic": ..., "publishers": n}, every HEARTBEAT_PERIOD
{"event": "alive", "messages": n} (a recorder that stops sending these is stalled), and at the end
{"event": "finished", "path": ..., "messages": n, "counts": {topic: n}, "error": null | "..."}.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from railmpc_core.errors import EXIT_FAILED, EXIT_USAGE

from recorder.mcap_writer import (
    DEFAULT_CHUNK_SIZE,
    DEFAULT_MAX_CHUNK_AGE,
    McapWriter,
    OfferedQos,
    RecordingError,
)
from recorder.msg_definitions import MessageDefinitionCache, split_type_name
from recorder.run_config import collect_run_config
from recorder.topics import DIAGNOSTICS, TopicSpec, contract_roles, contract_topics

DEFAULT_DEPTH = 1000  # subscription history: a slow moment in the recorder must not drop 1 kHz messages
POLL_PERIOD = 0.1  # s: chunk age check and publisher matching
DRAIN_PERIOD = 0.002  # s between two takes of the queued messages
DRAIN_QUIET = 0.2  # s without messages that ends the drain after a stop request
DRAIN_MAX = 2.0  # s: longest drain
HEARTBEAT_PERIOD = 0.5  # s between two {"event": "alive"} lines: the starter tells a stalled recorder by their absence
MIN_FREE_BYTES = 16 * 2**20  # a recording does not start on a (nearly) full file system


def emit_event(event: str, **data: Any) -> None:
    sys.stdout.write(json.dumps({"event": event, **data}) + "\n")
    sys.stdout.flush()


def default_file_name(now: float | None = None) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    return f"run_{stamp}.mcap"


def resolve_output(output: str) -> Path:
    """`output` is a `.mcap` file path (must not exist) or a directory (created; file named by the time)."""
    path = Path(output)
    if path.suffix == ".mcap":
        directory = path.parent
    else:
        directory, path = path, path / default_file_name()
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(
            f"--output {output!r}: cannot create directory {str(directory)!r}: {exc.strerror}"
        ) from None
    if not os.access(directory, os.W_OK | os.X_OK):
        raise RecordingError(f"--output {output!r}: directory {str(directory)!r} is not writable")
    return path


def check_free_space(path: Path) -> None:
    """RecordingError when the file system of `path` is (nearly) full: better no recording than a cut one."""
    free = shutil.disk_usage(path.parent).free
    if free < MIN_FREE_BYTES:
        raise RecordingError(
            f"only {free / 2**20:.1f} MiB free for {str(path)!r} "
            f"(a 1 kHz run of the graph writes ~1.4 MiB/s; at least {MIN_FREE_BYTES / 2**20:.0f} MiB needed)"
        )


def _qos_from_endpoint(profile: Any) -> OfferedQos:
    return OfferedQos(
        history=profile.history.short_key,
        depth=int(profile.depth),
        reliability=profile.reliability.short_key,
        durability=profile.durability.short_key,
        deadline_ns=int(profile.deadline.nanoseconds),
        lifespan_ns=int(profile.lifespan.nanoseconds),
        liveliness=profile.liveliness.short_key,
        liveliness_lease_duration_ns=int(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def message_class(type_name: str) -> Any:
    """The generated Python class of 'pkg/msg/Type' (ImportError/AttributeError naming it if absent)."""
    import importlib

    package, namespace, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{package}.{namespace}"), name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"message type {type_name!r} is not installed for Python: {exc}") from None


def qos_profile(spec: TopicSpec, depth: int) -> Any:
    """The rclpy QoS of `spec` (reliability, durability) with a keep-last history of `depth`."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = spec.reliability == "reliable"
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if spec.durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


def type_hash_from_share(type_name: str, writer: McapWriter) -> str:
    """RIHS01 hash of a type from its installed `<Type>.json` (next to the `.msg`), or '' if absent."""
    try:
        json_file = writer.definitions.msg_file(type_name).with_suffix(".json")
        data = json.loads(json_file.read_text())
        for entry in data.get("type_hashes", []):
            if entry.get("type_name") == type_name:
                return str(entry.get("hash_string", ""))
    except (OSError, ValueError, LookupError):
        pass
    return ""


class Recorder:
    """Raw subscriptions on `topics` feeding `writer`; the ROS side of the recorder."""

    def __init__(self, node: Any, writer: McapWriter, topics: Sequence[TopicSpec], depth: int = DEFAULT_DEPTH) -> None:

        self.node = node
        self.writer = writer
        self.topics = list(topics)
        self.error: str | None = None
        self._channels: dict[str, int] = {}
        self._matched: dict[str, int] = {}
        self._next_heartbeat = 0.0
        self._subscriptions: list[Any] = []
        self._stores: list[Any] = []
        for spec in self.topics:
            qos = qos_profile(spec, depth)
            msg_type = message_class(spec.type_name)
            store = self._store_for(spec)
            self._stores.append(store)

            # The node is never spun: `drain` takes the messages, so this callback is never called.
            self._subscriptions.append(node.create_subscription(msg_type, spec.name, store, qos, raw=True))

    def _channel(self, spec: TopicSpec) -> int:
        channel = self._channels.get(spec.name)
        if channel is None:
            infos = self.node.get_publishers_info_by_topic(spec.name)
            offered = [_qos_from_endpoint(i.qos_profile) for i in infos]
            hashes = [str(i.topic_type_hash) for i in infos if str(i.topic_type_hash) != "INVALID"]
            type_hash = hashes[0] if hashes else type_hash_from_share(spec.type_name, self.writer)
            channel = self.writer.add_topic(spec.name, spec.type_name, offered, type_hash)
            self._channels[spec.name] = channel
        return channel

    def drain(self) -> int:
        """Take every message queued on every subscription and write it; return how many.

        The recorder does not use an executor: rclpy's costs ~100 us per callback (wait set, task), which
        at 1 kHz on seven topics is half a core. The main loop calls this every DRAIN_PERIOD instead, and
        it takes the messages the DDS reader queues hold (depth --depth, so nothing is overwritten
        between two calls) with the subscription handle's `take_message`, what the executor itself calls.
        """
        taken_total = 0
        for sub, store in zip(self._subscriptions, self._stores, strict=True):
            handle = sub.handle
            while self.error is None:
                with handle:
                    taken = handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                store(*taken)
                taken_total += 1
        return taken_total

    def _store_for(self, spec: TopicSpec) -> Any:
        writer = self.writer

        def callback(data: bytes, info: dict[str, Any]) -> None:
            if self.error is not None:
                return
            try:
                channel = self._channels.get(spec.name) or self._channel(spec)
                log_time = info.get("received_timestamp") or time.time_ns()
                writer.write(
                    channel,
                    data,
                    log_time,
                    info.get("source_timestamp") or log_time,
                    info.get("publication_sequence_number") or 0,
                )
            except (RecordingError, LookupError, ValueError) as exc:
                self.error = f"topic {spec.name}: {exc}"

        return callback

    def poll(self) -> None:
        if self.error is not None:
            return
        try:
            self.writer.poll()
        except RecordingError as exc:
            self.error = str(exc)
            return
        for spec, sub in zip(self.topics, self._subscriptions, strict=True):
            count = sub.get_publisher_count()
            if count != self._matched.get(spec.name, 0):
                self._matched[spec.name] = count
                emit_event("matched", topic=spec.name, publishers=count)
        if time.monotonic() >= self._next_heartbeat:
            self._next_heartbeat = time.monotonic() + HEARTBEAT_PERIOD
            emit_event("alive", messages=self.writer.message_count)

    def finish(self) -> None:
        """Channels for topics that never published, then the file's end (summary, footer)."""
        if self.error is None:
            try:
                for spec in self.topics:
                    self._channel(spec)
                self.writer.close()
            except RecordingError as exc:
                self.error = str(exc)
        if self.error is not None:
            self.writer.abort()


DDS_PROFILE = Path(__file__).with_name("fastdds_localhost.xml")
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def configure_dds(environ: dict[str, str] | Any = os.environ) -> str | None:
    """Use the recorder's Fast DDS profile (fastdds_localhost.xml) in this process; return its path, or None.

    Only with Fast DDS (RMW_IMPLEMENTATION unset or rmw_fastrtps_cpp), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    and no profile file chosen by the user. Must run before rclpy.init. The profile only enlarges the
    shared-memory port queue (16384 messages instead of 512). Measured with the recorder at nice 5 beside
    four CPU-bound processes, 48 000 messages in 8 s: without it 143-1148 lost in 4 of 9 runs, with it
    none lost in 10 runs.
    """
    if environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return None
    if environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "") != "LOCALHOST":
        return None
    if any(environ.get(v) for v in PROFILE_VARIABLES) or not DDS_PROFILE.is_file():
        return None
    environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILE)
    return str(DDS_PROFILE)


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="record", description=__doc__.split("\n\n")[0])
    parser.add_argument("--output", "-o", default="runs", help="a .mcap file (must not exist) or a directory")
    parser.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="NAME:pkg/msg/Type[:best_effort]",
        help="record this topic (repeatable); default: the railmpc topic contract and /diagnostics",
    )
    parser.add_argument("--no-diagnostics", action="store_true", help="do not add /diagnostics to the topics")
    parser.add_argument("--run-config", metavar="FILE", help="JSON object stored in the 'railmpc' metadata record")
    parser.add_argument("--meta", action="append", default=[], metavar="KEY=VALUE", help="extra run metadata")
    parser.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE, help="chunk size in bytes")
    parser.add_argument(
        "--max-chunk-age", type=float, default=DEFAULT_MAX_CHUNK_AGE, help="close a chunk after this many s"
    )
    parser.add_argument("--depth", type=int, default=DEFAULT_DEPTH, help="subscription history depth")
    parser.add_argument(
        "--no-dds-profile", action="store_true", help="do not apply the recorder's Fast DDS profile (larger SHM queue)"
    )
    return parser.parse_args(argv)


def topics_from_args(args: argparse.Namespace) -> list[TopicSpec]:
    specs = [TopicSpec.parse(t) for t in args.topic]
    if not specs:
        contract = contract_topics()
        if contract is None:
            raise ValueError("no --topic given and railmpc_msgs_py (the topic contract) is not installed")
        specs = contract
    if not args.no_diagnostics and DIAGNOSTICS[0] not in {s.name for s in specs}:
        specs.append(TopicSpec(*DIAGNOSTICS))
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"--topic: a topic is given twice in {names}")
    return specs


class StopFlag:
    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.signal = signum


def open_recording(args: argparse.Namespace, dds_profile: str | None) -> tuple[list[TopicSpec], Path, McapWriter]:
    """Check the options, resolve every topic's schema and message class, then create the file (refused on a
    nearly full file system): the topics, the file and its writer. ValueError / RecordingError name the cause."""
    if args.depth < 1:
        raise ValueError(f"--depth {args.depth}: a subscription history holds at least 1 message")
    if args.chunk_size < 1:
        raise ValueError(f"--chunk-size {args.chunk_size}: must be a positive number of bytes")
    if not 0 < args.max_chunk_age < float("inf"):
        raise ValueError(f"--max-chunk-age {args.max_chunk_age}: must be a positive number of seconds")
    topics = topics_from_args(args)
    run_config = collect_run_config(args.run_config, args.meta, topics)
    run_config["dds_profile"] = dds_profile or ""
    roles = contract_roles()
    if roles is not None:
        run_config["contract_topics"] = json.dumps(roles, sort_keys=True)
    definitions = MessageDefinitionCache()
    for spec in topics:  # every schema and message class resolves before a file is made
        try:
            definitions.full_text(spec.type_name)
        except LookupError as exc:
            raise ValueError(f"topic {spec.name}: {exc}") from None
        message_class(spec.type_name)
    path = resolve_output(args.output)
    writer = McapWriter(
        path,
        run_config=run_config,
        chunk_size=args.chunk_size,
        max_chunk_age=args.max_chunk_age,
        definitions=definitions,
    )
    try:
        check_free_space(path)
    except RecordingError:
        writer.abort()
        path.unlink()  # the file this process just created, holding only its header
        raise
    return topics, path, writer


def record_until_stopped(recorder: Recorder, stop: StopFlag) -> None:
    """Drain every DRAIN_PERIOD (and poll every POLL_PERIOD) until a stop signal or an error; then drain what
    is still arriving: stop when quiet for DRAIN_QUIET s (or after DRAIN_MAX s)."""
    next_poll = time.monotonic()
    while stop.signal is None and recorder.error is None:
        time.sleep(DRAIN_PERIOD)
        recorder.drain()
        if time.monotonic() >= next_poll:
            recorder.poll()
            next_poll = time.monotonic() + POLL_PERIOD
    started = quiet_since = time.monotonic()
    while recorder.error is None and time.monotonic() - quiet_since < DRAIN_QUIET:
        if time.monotonic() - started > DRAIN_MAX:
            break
        time.sleep(DRAIN_PERIOD)
        if recorder.drain():
            quiet_since = time.monotonic()


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    full_argv = list(sys.argv if argv is None else ["record", *argv])
    args = parse_args(remove_ros_args(full_argv)[1:])
    stop = StopFlag()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    dds_profile = None if args.no_dds_profile else configure_dds()
    try:
        topics, path, writer = open_recording(args, dds_profile)
    except (ValueError, RecordingError) as exc:
        sys.stderr.write(f"record: error: {exc}\n")
        return EXIT_USAGE

    rclpy.init(args=full_argv, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("railmpc_recorder")
    try:
        recorder = Recorder(node, writer, topics, args.depth)
    except BaseException:
        writer.abort()
        raise
    emit_event("ready", path=str(path), topics=[t.name for t in topics], dds_profile=dds_profile)
    try:
        record_until_stopped(recorder, stop)
    finally:
        recorder.finish()
        emit_event(
            "finished", path=str(path), messages=writer.message_count, counts=writer.counts, error=recorder.error
        )
        node.destroy_node()
        rclpy.try_shutdown()  # type: ignore[attr-defined]
    if recorder.error is not None:
        sys.stderr.write(f"record: error: {recorder.error}\n")
        return EXIT_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())
