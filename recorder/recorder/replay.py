"""`railmpc replay RUN.mcap [--topics T ...] [--rate R | --lockstep]`: re-publish a log's topics.

The recorded CDR bytes are published as they are (no decode), each topic with the reliability and
durability its publishers offered when it was recorded (the channel's `offered_qos_profiles`).

- default / `--rate R`: original timing, the log times' spacing divided by R (R = 2 plays twice as fast);
- `--lockstep`: step by step for a lock-step graph: a message stamped t_k is published once the newest
  `/railmpc/step` (the sim's handshake, railmpc_msgs_py.contract) is at least t_k - LOOKAHEAD samples,
  the track node's own rule; default topic in this mode is the track topic only. The replay ends when
  the sim it feeds has finished (its step publisher is gone: exit 0, the rest unpublished) and fails in
  one line (exit 1) when no step message comes for `--step-timeout` s (no sim answering).

Only channels of `cdr` messages with `ros2msg` schemas (what ROS 2 publishes) are replayed.

For a node that wants the recorded input itself (e.g. a track source `replay:RUN.mcap`), use
`recorded_track(path)`: the stamps and wheel-rail velocities w[k] of the log's track topic, no ROS graph needed.

Options are checked before any ROS call; a topic not in the log is an error naming the topics it has.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from railmpc_core.errors import EXIT_FAILED, EXIT_USAGE
from railmpc_core.graph import NS_PER_S, to_ns

from recorder.analyse import LogContents, LogError, decode_messages, read_log, stamp_ns
from recorder.mcap_writer import MESSAGE_ENCODING
from recorder.msg_definitions import SCHEMA_ENCODING
from recorder.topics import TopicSpec

REPLAY_DEPTH = 1000  # publisher history: a slow subscriber of a reliable topic must not lose the replay
RATE_RANGE = (1e-3, 1e3)  # --rate: beyond these a log's time spacing over R overflows or means nothing
STEP_TIMEOUT = 10.0  # s: --lockstep gives up when no step message has come for this long


class NoSim(RuntimeError):
    """--lockstep: no sim answers on the step topic."""


def offered_reliability(metadata: dict[str, str]) -> tuple[str, str]:
    """(reliability, durability) to offer, from a channel's recorded offered QoS (rosbag2's adaptation rule)."""
    try:
        profiles = yaml.safe_load(metadata.get("offered_qos_profiles", "") or "[]") or []
    except yaml.YAMLError:
        profiles = []
    if not profiles:
        return "reliable", "volatile"
    reliabilities = {str(p.get("reliability", "reliable")) for p in profiles}
    durabilities = {str(p.get("durability", "volatile")) for p in profiles}
    reliability = reliabilities.pop() if len(reliabilities) == 1 else "reliable"
    durability = durabilities.pop() if len(durabilities) == 1 else "volatile"
    return (
        reliability if reliability in ("reliable", "best_effort") else "reliable",
        durability if durability in ("volatile", "transient_local") else "volatile",
    )


def replay_plan(contents: LogContents, topics: Sequence[str] | None) -> tuple[list[TopicSpec], list[Any]]:
    """The topics to publish and their messages sorted by log time; LogError for a topic the log lacks."""
    channels = contents.topic_channels()
    chosen = list(topics) if topics else sorted(channels)
    missing = [t for t in chosen if t not in channels]
    if missing:
        raise LogError(f"{contents.path}: topics {missing} are not in the log (it has {sorted(channels)})")
    plan = []
    for name in chosen:
        ch = channels[name]
        schema = contents.schemas.get(ch.schema_id)
        if schema is None:
            raise LogError(f"{contents.path}: topic {name} has no schema")
        if ch.message_encoding != MESSAGE_ENCODING or schema.encoding != SCHEMA_ENCODING:
            raise LogError(
                f"{contents.path}: topic {name} holds {ch.message_encoding!r} messages with a {schema.encoding!r} "
                f"schema; only {MESSAGE_ENCODING!r} with {SCHEMA_ENCODING!r} (what ROS 2 publishes) can be replayed"
            )
        try:
            plan.append(TopicSpec(name, schema.name, *offered_reliability(ch.metadata)))
        except ValueError as exc:  # a channel no ROS 2 publisher could have: not replayable
            raise LogError(f"{contents.path}: {exc}") from None
    ids = {channels[t].id for t in chosen}
    messages = sorted((m for m in contents.messages if m.channel_id in ids), key=lambda m: m.log_time)
    return plan, messages


def recorded_track(path: str | Path, topic: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(stamps ns (n,), w (n, 2) m/s) of a log's track topic (default: the contract's), one per stamp in stamp
    order; no ROS graph needed."""
    if topic is None:
        from railmpc_msgs_py import contract as c

        topic = c.TRACK_TOPIC
    contents = read_log(path, topics=[topic])
    samples: dict[int, np.ndarray] = {}
    for _, msg in decode_messages(contents, topic):
        stamp = stamp_ns(msg)
        samples.setdefault(stamp, np.asarray(msg.velocity, dtype=float))
    if not samples:
        raise LogError(f"{contents.path}: no messages on the track topic {topic}")
    stamps = np.array(sorted(samples), dtype=np.int64)
    return stamps, np.vstack([samples[int(s)] for s in stamps])


def _stamp_of(contents: LogContents, messages: list[Any]) -> dict[int, int]:
    """Header stamp (ns) of every message by its index in `messages`, decoded from the file's schemas."""
    by_channel: dict[int, list[int]] = {}
    for i, m in enumerate(messages):
        by_channel.setdefault(m.channel_id, []).append(i)
    out: dict[int, int] = {}
    for channel_id, indexes in by_channel.items():
        topic = contents.channels[channel_id].topic
        decoded = {id(rec): msg for rec, msg in decode_messages(contents, topic)}
        for i in indexes:
            header = getattr(decoded[id(messages[i])], "header", None)
            if header is None:
                raise LogError(f"{contents.path}: --lockstep needs stamped messages; {topic} has no header")
            out[i] = to_ns(header.stamp.sec, header.stamp.nanosec)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", metavar="RUN.mcap", help="recorded run")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="topics to publish (default: all)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--rate", type=float, default=1.0, metavar="R", help="speed factor, 0.001-1000 (default 1 = original)"
    )
    mode.add_argument("--lockstep", action="store_true", help="publish sample k when the sim asks for step k")
    parser.add_argument("--step-topic", default=None, help="lock-step handshake topic (default: the contract's)")
    parser.add_argument("--lookahead", type=int, default=None, help="lock-step: samples ahead of the newest step")
    parser.add_argument(
        "--step-timeout",
        type=float,
        default=STEP_TIMEOUT,
        metavar="S",
        help="lock-step: fail when no step message comes for S s (default: %(default)g)",
    )
    parser.add_argument(
        "--wait-subscribers", type=float, default=5.0, metavar="S", help="wait up to S s for subscribers first"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout: messages per topic")


def run_command(args: argparse.Namespace) -> int:
    low, high = RATE_RANGE
    if not low <= args.rate <= high:
        sys.stderr.write(f"railmpc replay: error: --rate {args.rate} is outside [{low:g}, {high:g}]\n")
        return EXIT_USAGE
    if not 0 < args.step_timeout < float("inf"):
        sys.stderr.write(f"railmpc replay: error: --step-timeout {args.step_timeout} must be a positive number\n")
        return EXIT_USAGE
    try:
        from rclpy.exceptions import InvalidTopicNameException
        from rclpy.validate_topic_name import validate_topic_name

        from railmpc_msgs_py import contract as c
    except ImportError as exc:  # the contract needs rclpy, and so does publishing
        sys.stderr.write(f"railmpc replay: error: needs ROS 2 and railmpc_msgs_py (the topic contract): {exc}\n")
        return EXIT_USAGE
    track_topic = c.TRACK_TOPIC
    step_topic = args.step_topic or c.STEP_TOPIC
    try:
        validate_topic_name(step_topic)
    except InvalidTopicNameException as exc:
        reason = str(exc).splitlines()[0]
        sys.stderr.write(f"railmpc replay: error: --step-topic {step_topic!r}: not a ROS topic name ({reason})\n")
        return EXIT_USAGE
    lookahead = c.LOOKAHEAD if args.lookahead is None else args.lookahead
    if lookahead < 0:
        sys.stderr.write(f"railmpc replay: error: --lookahead {lookahead} must be >= 0\n")
        return EXIT_USAGE
    topics = args.topics or ([track_topic] if args.lockstep else None)
    try:
        contents = read_log(args.run, topics=topics)
        if contents.truncated:
            sys.stderr.write(f"railmpc replay: warning: {contents.truncated}\n")
        plan, messages = replay_plan(contents, topics)
        stamps = _stamp_of(contents, messages) if args.lockstep else {}
    except LogError as exc:
        sys.stderr.write(f"railmpc replay: error: {exc}\n")
        return EXIT_USAGE
    return publish(plan, messages, contents, args, stamps, step_topic, lookahead)


def publish(
    plan: list[TopicSpec],
    messages: list[Any],
    contents: LogContents,
    args: argparse.Namespace,
    stamps: dict[int, int],
    step_topic: str,
    lookahead: int,
) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from recorder.record_node import message_class, qos_profile

    rclpy.init(signal_handler_options=SignalHandlerOptions.ALL)
    node = rclpy.create_node("railmpc_replay")
    publishers: dict[int, Any] = {}
    channels = contents.topic_channels()
    counts = {t.name: 0 for t in plan}
    status = 0
    try:
        for t in plan:
            qos = qos_profile(t, REPLAY_DEPTH)
            publishers[channels[t.name].id] = node.create_publisher(message_class(t.type_name), t.name, qos)
        deadline = time.monotonic() + args.wait_subscribers
        while time.monotonic() < deadline and any(p.get_subscription_count() == 0 for p in publishers.values()):
            time.sleep(0.05)
        time.sleep(0.2 if args.wait_subscribers > 0 else 0.0)  # DDS matching settles after discovery
        if args.lockstep:
            note = _publish_lockstep(
                node, publishers, messages, stamps, counts, contents, step_topic, lookahead, args.step_timeout
            )
            if note:
                sys.stderr.write(f"railmpc replay: {note}\n")
        else:
            _publish_timed(publishers, messages, counts, contents, args.rate)
        time.sleep(0.3)  # reliable topics: let the last samples be acknowledged
    except NoSim as exc:
        sys.stderr.write(f"railmpc replay: error: {exc}\n")
        status = EXIT_FAILED
    except KeyboardInterrupt:
        pass
    finally:
        if getattr(args, "json", False):
            sys.stdout.write(json.dumps({"published": counts}) + "\n")
        else:
            sys.stdout.write(
                f"published {sum(counts.values())} messages: " + ", ".join(f"{t} {n}" for t, n in counts.items()) + "\n"
            )
        sys.stdout.flush()
        node.destroy_node()
        rclpy.try_shutdown()  # type: ignore[attr-defined]
    return status


def _publish_timed(
    publishers: dict[int, Any], messages: list[Any], counts: dict[str, int], contents: LogContents, rate: float
) -> None:
    if not messages:
        return
    first = messages[0].log_time
    start = time.perf_counter()
    for m in messages:
        due = start + (m.log_time - first) / NS_PER_S / rate
        delay = due - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        publishers[m.channel_id].publish(m.data)
        counts[contents.channels[m.channel_id].topic] += 1


def _publish_lockstep(
    node: Any,
    publishers: dict[int, Any],
    messages: list[Any],
    stamps: dict[int, int],
    counts: dict[str, int],
    contents: LogContents,
    step_topic: str,
    lookahead: int,
    step_timeout: float,
) -> str | None:
    """Publish sample k once the sim asked for step k - lookahead; a note when the sim finished before the log
    did (the rest is not published), NoSim when no step message comes for `step_timeout` s."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header

    order = sorted(range(len(messages)), key=lambda i: (stamps[i], messages[i].log_time))
    if not order:
        return None
    all_stamps = sorted(set(stamps.values()))
    dt_ns = int(np.min(np.diff(all_stamps))) if len(all_stamps) > 1 else 1
    newest: list[int] = [-1]

    heard = [time.monotonic()]  # when the newest step message (or, before the first, the replay's start) came

    def on_step(msg: Header) -> None:
        newest[0] = max(newest[0], to_ns(msg.stamp.sec, msg.stamp.nanosec))
        heard[0] = time.monotonic()

    node.create_subscription(Header, step_topic, on_step, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    # Before the first step arrives, publish the first LOOKAHEAD+1 samples (the track node's rule).
    horizon = all_stamps[0] + lookahead * dt_ns
    sim_seen = False
    i = 0
    while i < len(order):
        while i < len(order) and stamps[order[i]] <= max(horizon, newest[0] + lookahead * dt_ns):
            m = messages[order[i]]
            publishers[m.channel_id].publish(m.data)
            counts[contents.channels[m.channel_id].topic] += 1
            i += 1
        if i < len(order):
            import rclpy

            rclpy.spin_once(node, timeout_sec=0.05)
            sims = node.count_publishers(step_topic)
            sim_seen = sim_seen or sims > 0
            if sim_seen and sims == 0:
                return f"the sim finished at t = {newest[0] / NS_PER_S:g} s; {len(order) - i} messages left unpublished"
            if time.monotonic() - heard[0] > step_timeout:
                what = "no sim is answering" if not sim_seen else "the sim stopped stepping"
                raise NoSim(f"--lockstep: no step message on {step_topic} for {step_timeout:g} s: {what}")
    return None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="replay", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run_command(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
