"""The LMI-MPC for a real-time loop: certificate in the loop, SDP in a separate process, a gain always ready.

An SDP solve takes tens of ms here (docs/lmi.md), far more than a 1 ms control period, and a solver
running in a thread of the loop's process holds the GIL in chunks (DESIGN.md §3). `BackgroundLmiSolver`:

- `gain(x)` (in the loop, microseconds): if the oracle certificate holds at x, F_inf (path
  "certificate"). Otherwise it hands x to the child process if that one is idle, and returns the newest
  SDP gain received so far (path "sdp-async", `age` = samples since the state it was solved for), or the
  rest gain before any arrived (path "rest").
- the child process builds its own LmiMpcSolver from the same model and config and solves the latest
  state handed to it; results come back through a pipe and are picked up without blocking.

The gain applied is therefore the LMI optimum for a state a few samples old: the standard compromise of
a solver slower than the loop. `close()` (or the context manager) stops the child.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.lmi.solver import LmiConfig, LmiMpcSolver
from railmpc_core.vehicle import DiscreteModel


@dataclass(frozen=True)
class BackgroundGain:
    """F to apply now; path "certificate" | "sdp-async" | "rest"; age in calls since its state; last status."""

    F: Matrix
    path: str
    age: int
    status: str


def _worker(conn: Connection, model: DiscreteModel, config: LmiConfig, w_variance: float) -> None:
    solver = LmiMpcSolver(model, config, w_variance=w_variance)
    conn.send(("ready", solver.rest_gain))
    while True:
        msg = conn.recv()
        if msg is None:
            break
        tag, x = msg
        r = solver.solve(np.asarray(x))
        conn.send(("result", (tag, r.F, r.path, r.status, r.solve_ms)))


class BackgroundLmiSolver:
    """See the module docstring. `start_timeout_s` bounds the wait for the child to build its solver."""

    def __init__(self, model: DiscreteModel, config: LmiConfig | None = None, w_variance: float = 0.27,
                 start_timeout_s: float = 60.0) -> None:
        self.local = LmiMpcSolver(model, config, w_variance=w_variance)  # certificate + validation here
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_worker, args=(child, model, self.local.config, w_variance), daemon=True)
        # the spawned child imports numpy before _worker runs: give it one BLAS thread through its environment
        saved = {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
        os.environ.update({k: "1" for k in saved})
        try:
            self._proc.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        if not self._conn.poll(start_timeout_s):
            self.close()
            raise RuntimeError("LMI background solver did not start")
        _, rest = self._conn.recv()
        self.rest_gain: Matrix = np.asarray(rest)
        self._calls = 0
        self._in_flight: int | None = None
        self._latest: tuple[int, Matrix, str] | None = None  # (call index of its state, F, status)
        self.solve_ms: list[float] = []

    def _drain(self) -> None:
        while self._conn.poll():
            kind, payload = self._conn.recv()
            if kind == "result":
                tag, f, path, status, ms = payload
                self._in_flight = None
                self.solve_ms.append(float(ms))
                if path in ("sdp", "x0-zero", "certificate"):
                    self._latest = (int(tag), np.asarray(f), str(status))

    def gain(self, x: Vector) -> BackgroundGain:
        """The gain to apply at state x now (never waits for the SDP)."""
        self._calls += 1
        x = np.asarray(x, dtype=float)
        loc = self.local
        if loc.config.use_certificate and float(x @ loc.oracle.X @ x) + loc.g2w2 <= loc.alpha2_bound:
            return BackgroundGain(loc.oracle.F, "certificate", 0, "optimal")
        self._drain()
        if self._in_flight is None:
            self._conn.send((self._calls, x))
            self._in_flight = self._calls
        if self._latest is None:
            return BackgroundGain(self.rest_gain, "rest", 0, "pending")
        tag, f, status = self._latest
        return BackgroundGain(f, "sdp-async", self._calls - tag, status)

    def wait_idle(self, timeout_s: float = 10.0) -> bool:
        """Block until no solve is in flight (for tests and shutdown), True if so."""
        end = time.monotonic() + timeout_s
        while self._in_flight is not None and time.monotonic() < end:
            if self._conn.poll(0.01):
                self._drain()
        return self._in_flight is None

    def close(self) -> None:
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=5.0)

    def __enter__(self) -> BackgroundLmiSolver:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
