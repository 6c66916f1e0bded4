"""What `railmpc up` needs to own its processes: exclusive runs, child processes that die with it, signals.

- `RunLocks`: one lock per ROS domain (per network namespace) and one per run folder, so that a second run
  on the same domain or into the same folder is refused before it starts. The locks are `flock`s: the
  kernel drops them when their holder exits, however it exits (SIGKILL too), so a lock file left behind
  is never a stale lock; it only names the last holder.
- `child_options()`: Popen options for a node or the recorder: its own process group (a Ctrl-C in the
  terminal reaches `up` only, which stops the nodes first and the recorder last) and SIGTERM when `up`
  dies (Linux PR_SET_PDEATHSIG), so no process of a run outlives it, not even after a SIGKILL of `up`.
- `StopSignals`: SIGINT and SIGTERM become a request to stop the run (`requested`), and the exit status
  128 + signal number (130, 143) once the graph is down.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import signal
import tempfile
from pathlib import Path
from types import FrameType
from typing import Any

from railmpc_core.errors import ConfigError

LOCK_DIR_ENV = "RAILMPC_LOCK_DIR"  # where the domain locks live (default: <tmp>/railmpc-locks)
RUN_DIR_LOCK = ".railmpc-up.lock"
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def lock_dir() -> Path:
    return Path(os.environ.get(LOCK_DIR_ENV) or Path(tempfile.gettempdir()) / "railmpc-locks")


def network_namespace() -> str:
    """An id of this process's network namespace: runs in two namespaces cannot hear each other on LOCALHOST."""
    try:
        return str(os.stat("/proc/self/ns/net").st_ino)
    except OSError:
        return "host"


class RunLocks:
    """The domain lock and the run folder lock of one run, held until `release()` (or the process ends)."""

    def __init__(self) -> None:
        self._fds: list[int] = []

    def acquire(self, path: Path, what: str) -> None:
        """Lock `path` (created if needed) or raise ConfigError naming `what` and the live holder."""
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError as exc:
            raise ConfigError(f"{what}: cannot create the lock file {path}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise ConfigError(f"{what} is in use by another live railmpc run ({holder}; lock {path})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}".encode(), 0)
        self._fds.append(fd)

    def domain(self, domain_id: int) -> None:
        directory = lock_dir()
        try:
            directory.mkdir(mode=0o1777, parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"lock directory {directory} (${LOCK_DIR_ENV}): {exc.strerror}") from None
        self.acquire(directory / f"domain-{domain_id}-net{network_namespace()}.lock", f"ROS domain {domain_id}")

    def run_dir(self, run_dir: Path) -> None:
        self.acquire(run_dir / RUN_DIR_LOCK, f"--run-dir {run_dir}")

    def release(self) -> None:
        for fd in self._fds:
            os.close(fd)
        self._fds.clear()


def _die_with_parent(parent: int) -> Any:
    libc = ctypes.CDLL(None, use_errno=True)
    prctl = libc.prctl

    def preexec() -> None:  # in the child, between fork and exec
        prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent:  # the parent died before the request took effect
            os._exit(1)

    return preexec


def child_options() -> dict[str, Any]:
    """Popen keyword arguments of every process of a run (see the module docstring)."""
    return {"process_group": 0, "preexec_fn": _die_with_parent(os.getpid())}


class StopSignals:
    """While installed (a context manager, main thread only): SIGINT/SIGTERM set `requested` to the signal."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested: int | None = None
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = self.requested or signum

    @property
    def exit_status(self) -> int:
        """128 + the signal number (the shell's convention), 0 when no signal came."""
        return 128 + self.requested if self.requested else 0

    @property
    def name(self) -> str:
        return signal.Signals(self.requested).name if self.requested else ""

    def __enter__(self) -> StopSignals:
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
