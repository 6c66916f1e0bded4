"""Start and stop a recorder process from Python: what `railmpc up --record DIR` calls. No ROS import.

    rec = start_recorder("runs/", env=env, run_config={"controller": "passive", "seed": 1})
    rec.wait_matched(["/railmpc/track", "/railmpc/vehicle"], timeout=10)   # optional, after starting nodes
    ...  # run the graph
    rec.trouble()                # None while it records; else why not (exited, stalled)
    result = rec.stop()          # SIGINT, drain, finish the file
    result.path, result.counts   # Path of the .mcap, {topic: messages written}

The recorder runs as `python -m recorder.record_node` in the given environment (which must carry
ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE and AMENT_PREFIX_PATH like every other node of the run).
"""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

STALL_AFTER = 3.0  # s without a line from the recorder (it sends "alive" every 0.5 s): stalled


class RecorderFailed(RuntimeError):
    """The recorder process could not start or did not finish its file; the message says why."""


@dataclass(frozen=True)
class RecordingResult:
    """What a finished recording produced: the file, messages per topic, and the recorder's exit status."""

    path: Path
    messages: int
    counts: dict[str, int]
    returncode: int
    error: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {"path": str(self.path), "messages": self.messages, "counts": self.counts, "error": self.error}


@dataclass
class RecorderProcess:
    """A running recorder; create it with `start_recorder`."""

    process: subprocess.Popen[str]
    path: Path
    topics: list[str]
    _events: queue.Queue[dict[str, Any]] = field(default_factory=queue.Queue)
    _matched: dict[str, int] = field(default_factory=dict)
    _stderr: list[str] = field(default_factory=list)
    _finished: dict[str, Any] | None = None
    _reader: threading.Thread | None = None
    last_heard: float = field(default_factory=time.monotonic)  # monotonic s of the newest event

    def _next_event(self, timeout: float) -> dict[str, Any] | None:
        try:
            event = self._events.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return None
        self.last_heard = time.monotonic()
        if event.get("event") == "matched":
            self._matched[event["topic"]] = int(event["publishers"])
        elif event.get("event") == "finished":
            self._finished = event
        return event

    def wait_matched(self, topics: Iterable[str] | None = None, timeout: float = 10.0) -> bool:
        """Wait until every topic in `topics` (default: all recorded topics) has at least one publisher."""
        wanted = set(self.topics if topics is None else topics)
        deadline = time.monotonic() + timeout
        while not all(self._matched.get(t, 0) > 0 for t in wanted):
            remaining = deadline - time.monotonic()
            if remaining <= 0 or self.process.poll() is not None and self._events.empty():
                return False
            self._next_event(min(remaining, 0.1))
        return True

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def trouble(self, stall_after: float = STALL_AFTER) -> str | None:
        """Why the recorder is not recording (one line), or None while it is: it exited (its own error when it
        gave one: a full disk, a failed write), or it has sent nothing for `stall_after` s (stopped or hung)."""
        while self._next_event(0.0) is not None:
            pass
        code = self.process.poll()
        if code is not None:
            while self._next_event(0.2) is not None:  # its last lines, the finished event with the error
                pass
            error = (self._finished or {}).get("error")
            how = f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
            return f"recorder exited mid-run ({how}): {error or ' '.join(self._stderr[-3:]) or 'no message'}"
        silent = time.monotonic() - self.last_heard
        if silent > stall_after:
            return f"recorder (pid {self.process.pid}) stalled: nothing from it for {silent:.1f} s"
        return None

    def stop(self, timeout: float = 15.0) -> RecordingResult:
        """Ask the recorder to finish (SIGCONT in case it was stopped, then SIGINT), wait for it, and return
        what it wrote."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGCONT)
            self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            raise RecorderFailed(
                f"recorder (pid {self.process.pid}) did not finish {self.path} within {timeout} s"
            ) from None
        deadline = time.monotonic() + 2.0
        while self._finished is None and time.monotonic() < deadline:
            if (
                self._next_event(0.1) is None
                and self._events.empty()
                and (self._reader is None or not self._reader.is_alive())
            ):
                break
        if self._finished is None:
            code = self.process.returncode
            how = f"was killed by {signal.Signals(-code).name}" if code < 0 else f"exited with status {code}"
            detail = " ".join(self._stderr[-5:]) or "no message"
            raise RecorderFailed(f"recorder {how} without finishing {self.path}: {detail}")
        return RecordingResult(
            path=Path(self._finished["path"]),
            messages=int(self._finished["messages"]),
            counts={k: int(v) for k, v in self._finished["counts"].items()},
            returncode=int(self.process.returncode),
            error=self._finished.get("error"),
        )


def _pump(stream: Any, sink: queue.Queue[dict[str, Any]] | list[str]) -> None:
    for line in stream:
        if isinstance(sink, list):
            sink.append(line.rstrip())
            continue
        try:
            event = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(event, dict):
            sink.put(event)


def start_recorder(
    output: str | Path,
    *,
    env: Mapping[str, str] | None = None,
    topics: Sequence[str] | None = None,
    run_config: Mapping[str, Any] | None = None,
    extra_args: Sequence[str] = (),
    python: str = sys.executable,
    executable: str | Path | None = None,
    ready_timeout: float = 15.0,
    popen_options: Mapping[str, Any] | None = None,
) -> RecorderProcess:
    """Start a recorder writing to `output` (a directory, or a `.mcap` path) and wait until it is ready.

    `topics`: `--topic` specs 'NAME:pkg/msg/Type[:best_effort]'; default: the railmpc topic contract.
    `run_config`: stored as JSON in the file's `railmpc` metadata record (controller, parameters, seed...).
    `executable`: the built `record` (e.g. ros2_ws/install/recorder/lib/recorder/record, what `ros2 run`
    resolves); default: `python -m recorder.record_node` with `python`.
    `popen_options`: more keyword arguments for subprocess.Popen (e.g. a process group of its own).
    Raises RecorderFailed with the recorder's own error (e.g. an unwritable directory) if it cannot start.
    """
    launcher = [str(executable)] if executable is not None else [python, "-m", "recorder.record_node"]
    cmd = [*launcher, "--output", str(output)]
    cmd += [f"--topic={t}" for t in topics or ()]
    config_file: Path | None = None
    if run_config is not None:
        handle = tempfile.NamedTemporaryFile("w", suffix=".json", prefix="railmpc-run-config-", delete=False)
        with handle:
            json.dump(dict(run_config), handle, default=str)
        config_file = Path(handle.name)
        cmd += ["--run-config", handle.name]
    cmd += list(extra_args)
    process = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(env) if env is not None else None,
        **dict(popen_options or {}),
    )
    events: queue.Queue[dict[str, Any]] = queue.Queue()
    stderr: list[str] = []
    reader = threading.Thread(target=_pump, args=(process.stdout, events), daemon=True)
    reader.start()
    threading.Thread(target=_pump, args=(process.stderr, stderr), daemon=True).start()
    try:
        return _wait_ready(process, events, stderr, reader, ready_timeout)
    finally:
        if config_file is not None:  # read by the recorder before it reports ready (or it failed)
            config_file.unlink(missing_ok=True)


def _wait_ready(
    process: subprocess.Popen[str],
    events: queue.Queue[dict[str, Any]],
    stderr: list[str],
    reader: threading.Thread,
    ready_timeout: float,
) -> RecorderProcess:
    deadline = time.monotonic() + ready_timeout
    while True:
        try:
            event = events.get(timeout=0.1)
        except queue.Empty:
            event = None
        if event is not None and event.get("event") == "ready":
            return RecorderProcess(
                process, Path(event["path"]), list(event.get("topics", [])), events, {}, stderr, None, reader
            )
        if process.poll() is not None and events.empty():
            reader.join(timeout=1.0)
            time.sleep(0.1)
            detail = " ".join(stderr).strip() or f"exit status {process.returncode}"
            raise RecorderFailed(f"recorder did not start: {detail}")
        if time.monotonic() > deadline:
            process.kill()
            process.wait()
            raise RecorderFailed(f"recorder did not report ready within {ready_timeout} s: {' '.join(stderr)}")
