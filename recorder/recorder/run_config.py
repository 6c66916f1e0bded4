"""The run configuration stored in the `railmpc` metadata record of every log: what was run, with what.

Keys (all values strings, as MCAP metadata requires; structured values are JSON):
`config` (the JSON object the orchestrator passes with --run-config: controller, parameters, seed, ...),
each top-level key of that object again as its own entry (so `controller` and `seed` read directly),
`meta.<key>` for every --meta KEY=VALUE, `topics` (JSON list), `packages` (JSON: versions of the
installed railmpc packages and of rclpy/mcap), `git_revision` (when the source tree is a git checkout),
`hostname`, `ros_domain_id`, `started_at` (ISO 8601, UTC), `command` (the recorder's command line).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

PACKAGES = (
    "railmpc-core",
    "railmpc_msgs_py",
    "recorder",
    "track_node",
    "sim_node",
    "controller_node",
    "railmpc_bringup",
    "mcap",
    "mcap-ros2-support",
    "rclpy",
    "numpy",
)


def package_versions(names: Iterable[str] = PACKAGES) -> dict[str, str]:
    out: dict[str, str] = {}
    for name in names:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            continue
    return out


def git_revision(start: Path | None = None) -> str | None:
    """`git describe --always --dirty` of the tree holding this file (or `start`), or None."""
    where = start or Path(__file__).resolve().parent
    try:
        result = subprocess.run(
            ["git", "-C", str(where), "describe", "--always", "--dirty", "--abbrev=40"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return result.stdout.strip() or None if result.returncode == 0 else None


def _as_text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True)


def collect_run_config(config_file: str | None, metas: Sequence[str], topics: Sequence[Any]) -> dict[str, str]:
    """The `railmpc` metadata record; ValueError naming the file or the --meta item when one is malformed."""
    record: dict[str, str] = {}
    if config_file is not None:
        try:
            config = json.loads(Path(config_file).read_text())
        except OSError as exc:
            raise ValueError(f"--run-config {config_file!r}: cannot read: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"--run-config {config_file!r}: not JSON: {exc}") from None
        if not isinstance(config, dict):
            raise ValueError(f"--run-config {config_file!r}: expected a JSON object, got {type(config).__name__}")
        record["config"] = json.dumps(config, sort_keys=True)
        for key, value in config.items():
            record[str(key)] = _as_text(value)
    for item in metas:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--meta {item!r}: expected KEY=VALUE")
        record[f"meta.{key}"] = value
    record["topics"] = json.dumps([getattr(t, "name", str(t)) for t in topics])
    record["packages"] = json.dumps(package_versions(), sort_keys=True)
    revision = git_revision()
    if revision:
        record["git_revision"] = revision
    record["hostname"] = socket.gethostname()
    record["ros_domain_id"] = os.environ.get("ROS_DOMAIN_ID", "")
    record["started_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    record["command"] = json.dumps(sys.argv)
    return record
