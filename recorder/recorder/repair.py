"""Finish a log that a killed recorder (or a full disk) left without its end: `python -m recorder.repair IN OUT`.

The readable part of IN (every complete chunk: schemas, channels, messages, metadata) is written to a new
file OUT with the same schemas, channel metadata and message times, plus the summary, footer and the
`rosbag2` metadata record, so that readers which need a finished file (`rosbags`) open it. IN is not
touched; OUT must not exist. No ROS needed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from railmpc_core.errors import EXIT_USAGE

from recorder.analyse import LogError, read_log
from recorder.mcap_writer import McapWriter, RecordingError, parse_qos_yaml


def repair(source: str | Path, target: str | Path) -> dict[str, int]:
    """Copy the readable part of `source` into a finished `target`; return the messages per topic."""
    contents = read_log(source)
    with McapWriter(target, run_config=contents.metadata.get("railmpc")) as writer:
        ids: dict[int, int] = {}
        for channel in contents.channels.values():
            schema = contents.schemas.get(channel.schema_id)
            if schema is None:
                raise LogError(f"{source}: channel {channel.topic} refers to a missing schema {channel.schema_id}")
            try:
                qos = parse_qos_yaml(channel.metadata.get("offered_qos_profiles", "[]"))
            except ValueError as exc:
                raise LogError(f"{source}: channel {channel.topic}: {exc}") from None
            ids[channel.id] = writer.add_topic(
                channel.topic, schema.name, qos, channel.metadata.get("topic_type_hash", ""), schema_data=schema.data
            )
        for m in contents.messages:
            writer.write(ids[m.channel_id], m.data, m.log_time, m.publish_time, m.sequence)
        for name, data in contents.metadata.items():
            if name not in ("railmpc", "rosbag2"):
                writer.add_metadata(name, data)
        return writer.counts


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m recorder.repair", description=__doc__.split("\n\n")[0])
    parser.add_argument("source", metavar="IN.mcap")
    parser.add_argument("target", metavar="OUT.mcap")
    args = parser.parse_args(argv)
    try:
        counts = repair(args.source, args.target)
    except (LogError, RecordingError) as exc:
        sys.stderr.write(f"repair: error: {exc}\n")
        return EXIT_USAGE
    print(f"{args.target}: {sum(counts.values())} messages " + ", ".join(f"{t} {n}" for t, n in counts.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
