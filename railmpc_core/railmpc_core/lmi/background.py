"""SDPs of Theorem 3.1 solved in a child process, so that a 1 kHz loop never waits for one.

An SDP solve takes milliseconds (docs/lmi.md), more than a 1 ms control period, and a solver running
in a thread of the loop's process holds the GIL in chunks of milliseconds (docs/architecture.md). So:

- `offer(k, x)` (in the loop, microseconds): hands the state x of sample k to the child process when it
  is idle (otherwise the state is dropped: the child is busy with an older one);
- `received()` (in the loop, microseconds): the gains certified since the last call
  (railmpc_core.lmi.certified.CertifiedGain, each tagged with the sample whose state it was solved for);
- the child builds its own LmiMpcSolver from the same model and configuration, solves the states it is
  handed (`budget` 0) or runs that many IPM iterations on each from the last one's iterate (`budget` N,
  OfferSolver; once an answer is sent, it prepares the next offer's first iteration: InLoopSolver.prepare),
  and certifies each result ((18) checked, the cap of (19)-(20) computed: the x-independent
  part of the check stays out of the loop); results come back through a pipe and are picked up without
  blocking. After the start-up handshake both directions carry raw float64 records, not pickles (`_state_record`,
  `_gain_record`): an offer is [k, x], an answer [k, solve ms, 1 or 0 (a gain or none), cap, F, P], and an
  empty message stops the child.

Which gain to apply is the real-time controller's choice (railmpc_core.controllers.mpc_realtime).
`close()` (or the context manager) stops the child.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import select
import time
from collections import deque
from dataclasses import replace
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from railmpc_core.arrays import Vector
from railmpc_core.controllers.gain_path import GainPath
from railmpc_core.errors import ConfigError
from railmpc_core.lmi.backends import IpmBackend
from railmpc_core.lmi.certified import CertifiedGain, certified_gain, certify
from railmpc_core.lmi.config import SOLVE_TIMES_KEPT, LmiConfig
from railmpc_core.lmi.inloop import InLoopSolver
from railmpc_core.lmi.solver import LmiMpcSolver, LmiResult
from railmpc_core.vehicle import DiscreteModel


def _certified(solver: LmiMpcSolver, r: LmiResult, k: int) -> CertifiedGain | None:
    """The certified gain of an SDP or tracked result for the state of sample k (None for the other paths or when
    railmpc_core.lmi.certified.certify refuses it)."""
    if r.path not in (GainPath.SDP, GainPath.TRACKED) or r.alpha2 is None or r.Q is None:
        return None
    return certify(solver.formulation, solver.inputs, solver.states, r.alpha2, r.Q, r.F, k)


class OfferSolver:
    """What the solver process does with an offered state x of sample k: budget 0, the solve of
    LmiMpcSolver (tracked to within the gap of the dual bound, else the full SDP); budget N > 0, N IPM
    iterations from the last offer's iterate (railmpc_core.lmi.inloop.InLoopSolver: a real-time iteration
    whose result is certified at x, so it comes back a sample or two later instead of ~10). Either way the
    result is certified ((18) checked, the cap of (19)-(20) computed) before it leaves."""

    def __init__(self, model: DiscreteModel, config: LmiConfig, w_variance: float, budget: int = 0) -> None:
        if not (isinstance(budget, int) and budget >= 0):
            raise ConfigError(f"solver budget = {budget!r} must be 0 (full solves) or a number of IPM iterations")
        self.solver = LmiMpcSolver(model, replace(config, use_tracking=config.use_tracking and budget == 0),
                                   w_variance=w_variance)
        backend = self.solver.backend()
        self.tracker: InLoopSolver | None = None
        if budget > 0:
            if not isinstance(backend, IpmBackend):
                raise ConfigError(f"solver budget = {budget}: IPM iterations need the ipm backend, not "
                                  f"{config.backend!r}")
            self.tracker = InLoopSolver(backend, budget, source="solver budget")

    def solve(self, k: int, x: Vector) -> tuple[CertifiedGain | None, str, float]:
        """(the certified gain or None, the status, the solve time in ms)."""
        if self.tracker is None:
            r = self.solver.solve(x)
            return _certified(self.solver, r, k), r.status, r.solve_ms
        t0 = time.perf_counter()
        g = self.tracker.step(x)
        gain = None
        if g is not None:  # certified by the tracker (the compiled check): P and cap from its point
            gain = certified_gain(g.F, g.Q / g.alpha2, g.cap, k)
        return gain, "tracked" if gain is not None else "not certified", (time.perf_counter() - t0) * 1e3

    def prepare(self) -> None:
        """After a result has left: the IPM iterations' preparation for the next offer (InLoopSolver.prepare,
        the state-independent half of its first iteration), so that an offer's answer waits only for the
        rest; nothing for full solves."""
        if self.tracker is not None:
            self.tracker.prepare()


def _fifo(priority: int) -> int:
    """SCHED_FIFO at `priority` for this process (0: leave it as it is); the priority granted, -1 if refused."""
    if priority <= 0:
        return 0
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):  # not permitted (no CAP_SYS_NICE / rtprio limit), or not Linux
        return -1
    return priority


def _gain_record(k: int, gain: CertifiedGain | None, ms: float) -> bytes:
    """An answer as raw float64: [k, ms, 1, cap, F (row-major), P (row-major)], or [k, ms, 0] without a gain."""
    if gain is None:
        return np.array([k, ms, 0.0]).tobytes()
    return np.concatenate([[k, ms, 1.0, gain.cap], np.ravel(gain.F), np.ravel(gain.P)]).tobytes()


def _read_gain(record: bytes, nu: int, n: int) -> tuple[int, CertifiedGain | None, float]:
    """(k, the gain or None, ms) of an answer record (_gain_record) for gains F (nu x n), P (n x n)."""
    a = np.frombuffer(record, dtype=np.float64)
    k, ms = int(a[0]), float(a[1])
    if a[2] == 0.0:
        return k, None, ms
    f = a[4:4 + nu * n].reshape(nu, n).copy()
    p = a[4 + nu * n:4 + nu * n + n * n].reshape(n, n).copy()
    return k, CertifiedGain(f, p, float(a[3]), k), ms


def _state_record(k: int, x: Vector) -> bytes:
    """An offer as raw float64: [k, x]."""
    return np.concatenate([[float(k)], np.asarray(x, dtype=np.float64)]).tobytes()


def _worker(conn: Connection, model: DiscreteModel, config: LmiConfig, w_variance: float, budget: int,
            priority: int) -> None:
    solver = OfferSolver(model, config, w_variance, budget)
    conn.send(("ready", _fifo(priority)))
    while True:
        record = conn.recv_bytes()
        if not record:
            break
        a = np.frombuffer(record, dtype=np.float64)
        k = int(a[0])
        gain, _status, ms = solver.solve(k, a[1:].copy())
        conn.send_bytes(_gain_record(k, gain, ms))
        solver.prepare()


def _spawn_single_threaded(proc: mp.process.BaseProcess) -> None:
    """Start `proc`; the spawned child imports numpy before its target runs, so its BLAS gets one thread
    through the environment it inherits."""
    saved = {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    os.environ.update({k: "1" for k in saved})
    try:
        proc.start()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class BackgroundLmiSolver:
    """See the module docstring. `start_timeout_s` bounds the wait for the child to build its solver; `budget`:
    what the child does with a state (OfferSolver); `priority` > 0: the child runs SCHED_FIFO at it once its
    solver is built (`priority_granted`: that priority, 0 for normal scheduling, -1 where the OS refused it)."""

    def __init__(self, model: DiscreteModel, config: LmiConfig, w_variance: float,
                 start_timeout_s: float = 60.0, budget: int = 0, priority: int = 0) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_worker, args=(child, model, config, w_variance, budget, priority),
                                 daemon=True)
        self.budget = budget
        _spawn_single_threaded(self._proc)
        if not self._conn.poll(start_timeout_s):
            self.close()
            raise RuntimeError("LMI background solver did not start")
        self.priority_granted = int(self._conn.recv()[1])
        self._nu, self._n = model.B2.shape[1], model.A.shape[0]
        # Connection.poll builds a selector per call (~20-30 us); one poll object on the pipe's fd is ~1 us
        self._poller = select.poll()
        self._poller.register(self._conn.fileno(), select.POLLIN)
        self._in_flight: int | None = None
        self.failed = False  # the child died or its pipe broke: no more offers or answers (the loop goes on)
        self._received: list[CertifiedGain] = []
        self.solve_ms: deque[float] = deque(maxlen=SOLVE_TIMES_KEPT)

    def _drain(self) -> None:
        if self.failed:
            return
        try:
            while self._poller.poll(0):  # (a dead child's pipe polls as hung up and reads as EOF)
                _k, gain, ms = _read_gain(self._conn.recv_bytes(), self._nu, self._n)
                self._in_flight = None
                self.solve_ms.append(ms)
                if gain is not None:
                    self._received.append(gain)
        except (EOFError, OSError):
            self._fail()

    def _fail(self) -> None:
        self.failed, self._in_flight = True, None
        self._poller = select.poll()  # (nothing registered: the dead pipe is not polled again)

    def normal_scheduling(self) -> None:
        """Put the child back on normal scheduling (when the loop it serves did not get SCHED_FIFO itself)."""
        if self.priority_granted > 0 and self._proc.pid is not None:
            os.sched_setscheduler(self._proc.pid, os.SCHED_OTHER, os.sched_param(0))
            self.priority_granted = 0

    def busy(self, k: int) -> bool:
        """Whether an offer for sample k would be dropped now: a state is still in flight, or the child has
        failed (never waits)."""
        self._drain()
        return self.failed or self._in_flight is not None

    def offer(self, k: int, x: Vector) -> None:
        """Hand the state x (10,) of sample k to the child if it is idle (never waits)."""
        self._drain()
        if self._in_flight is None and not self.failed:
            try:
                self._conn.send_bytes(_state_record(k, x))
            except (OSError, ValueError):
                self._fail()
                return
            self._in_flight = k

    def received(self) -> list[CertifiedGain]:
        """The certified gains received from the child since the last call, oldest first (never waits)."""
        self._drain()
        out, self._received = self._received, []
        return out

    def wait_idle(self, timeout_s: float = 10.0) -> bool:
        """Block until no solve is in flight (for tests and shutdown), True if so."""
        end = time.monotonic() + timeout_s
        while self._in_flight is not None and time.monotonic() < end:
            if self._conn.poll(0.01):
                self._drain()
        return self._in_flight is None

    def close(self) -> None:
        try:
            self._conn.send_bytes(b"")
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


class DelayedLmiSolver:
    """The same interface solved inline, each result held back `latency` offers: a deterministic stand-in
    for the child process (offline studies of the real-time controller, tests). `offer` blocks for the
    solve; the result becomes visible to `received()` at the offer `latency` samples later."""

    def __init__(self, model: DiscreteModel, config: LmiConfig, w_variance: float, latency: int,
                 budget: int = 0) -> None:
        self.offers = OfferSolver(model, config, w_variance, budget)
        self.failed = False  # inline: nothing to die
        self.latency = max(1, int(latency))
        self._pending: tuple[int, CertifiedGain | None] | None = None  # (sample it arrives at, gain)
        self._received: list[CertifiedGain] = []
        self.solve_ms: deque[float] = deque(maxlen=SOLVE_TIMES_KEPT)

    def busy(self, k: int) -> bool:
        """Whether an offer for sample k would be dropped: the pending result is not due before k."""
        return self._pending is not None and k < self._pending[0]

    def offer(self, k: int, x: Vector) -> None:
        if self._pending is not None and k >= self._pending[0]:
            if self._pending[1] is not None:
                self._received.append(self._pending[1])
            self._pending = None
        if self._pending is None:
            gain, _status, ms = self.offers.solve(k, np.asarray(x, dtype=float))
            self.offers.prepare()
            self.solve_ms.append(ms)
            self._pending = (k + self.latency, gain)

    def received(self) -> list[CertifiedGain]:
        out, self._received = self._received, []
        return out

    def close(self) -> None:
        self._pending = None
