"""The LMI-MPC for a 1 kHz loop: every applied gain certified at x[k], the SDP in another process.

At every sample, u[k] = F x[k] with the first F of:

1. CERTIFICATE: F_inf when the certificate holds at x[k] (the exact LMI optimum, microseconds);
   with `inloop_budget` > 0 and `inloop_phase` "before", otherwise TRACKED: the in-loop solver's gain
   (railmpc_core.lmi.inloop: that many IPM iterations at x[k] in the loop itself, certified at x[k]), when it
   is certified and guarantees a smaller alpha^2 than the bank's best (off by default: one iteration takes
   ~0.3 ms here before the command can leave, docs/lmi.md; `prepare()`, called after each command, does the
   state-independent part of the next sample's iteration). With `inloop_phase` "after" the same iterations
   run in `prepare()`, after the command of sample k, on x[k]; their certified gain joins the bank tagged k
   and is applied from sample k + 1 where it passes the check there (path CERTIFIED, gain age 1), so the
   command waits for no iteration;
2. CERTIFIED: of the SDP gains received from the solver process (railmpc_core.lmi.background) and the rest
   gain, the one certified at x[k] -- feasible for (17)-(20) at x[k] with its own Q and alpha^2, scaled
   (railmpc_core.lmi.certified) -- with the smallest guaranteed cost alpha^2(x[k]) = x'Px + gamma^2 wbar^2;
   a gain is never applied at a state where that check fails;
3. the fallback when nothing is certified at x[k]: HINF (F_inf x[k] clipped to +-u_max) or ZERO
   (passive), `fallback` (docs/lmi.md, "Real-time use", measures both; HINF is the default);
4. ZERO: zero force, if the gain or its force is not finite.

With `prediction_horizon` h > 0 the solver process is handed, instead of x[k], the model's prediction of
x[k+h] (h steps of x <- A x + B2 clip(F_inf x) from x[k], no track input: it is not measured here), so a
gain that comes back h samples later was solved for the state it meets; it is applied only where it passes
the same check at the measured state. The prediction costs h 10 x 10 products in the loop.

Without constraints the certificate always holds and no solver process is started. `last_path`,
`gain_age` (samples since the state the applied gain was solved for, k - j for a gain solved for x[j] or its
prediction, negative when it is applied before sample j; 0 for the certificate and the rest gain, which
belong to no sample; the measurement it was computed from is gain_age + h samples old) and `gain_age_max`
describe the steps, `path_counts` counts them; `close()` stops the process.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import replace
from typing import Protocol

import numpy as np

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.controllers.base import LinearController
from railmpc_core.controllers.gain_path import GainPath
from railmpc_core.controllers.mpc import (
    DEFAULT_MAX_GAIN_AGE,
    INLOOP_PHASES,
    MAX_PREDICTION_HORIZON,
    MAX_SOLVER_PRIORITY,
    MpcConfig,
)
from railmpc_core.errors import ConfigError
from railmpc_core.lmi.backends import IpmBackend
from railmpc_core.lmi.background import BackgroundLmiSolver, DelayedLmiSolver
from railmpc_core.lmi.certified import CertifiedGain, GainBank, certified_gain
from railmpc_core.lmi.inloop import InLoopSolver
from railmpc_core.lmi.solver import LmiMpcSolver
from railmpc_core.measurement import STATE
from railmpc_core.params import VehicleParams
from railmpc_core.track import sample_variance
from railmpc_core.vehicle import N_INPUTS, discrete_model

BANK_SIZE = 64  # certified gains held (the newest)
FALLBACKS = (GainPath.HINF, GainPath.ZERO)
DEFAULT_FALLBACK = GainPath.HINF


class GainSource(Protocol):
    """Where SDP gains come from: BackgroundLmiSolver (a process) or DelayedLmiSolver (inline, delayed)."""

    solve_ms: deque[float]
    failed: bool  # no more answers will come (the process died)

    def busy(self, k: int) -> bool: ...
    def offer(self, k: int, x: Vector) -> None: ...
    def received(self) -> list[CertifiedGain]: ...
    def close(self) -> None: ...


class RealtimeMpcController:
    """See the module docstring. latency: None runs the SDPs in a child process; an int solves them inline,
    each visible `latency` samples later (DelayedLmiSolver: deterministic, for offline studies and tests).
    solver_budget: 0, the child solves each state it is handed; N > 0, it runs N IPM iterations on it from
    the last state's iterate (railmpc_core.lmi.background.OfferSolver), so a gain comes back as soon as
    those iterations are done (~0.6 ms of CPU for one; when the child gets a core) instead of after a full
    solve (docs/lmi.md, "The same iteration in the solver process"). prediction_horizon: h samples (module
    docstring; 0: the child solves for x[k]). solver_priority: > 0, the child process runs SCHED_FIFO at this
    priority (below the loop's own, so that the loop preempts it; `solver_priority` then says what the OS
    granted: -1 refused), 0 normal scheduling. inloop_phase: when the `inloop_budget` iterations run (module
    docstring): "before" the command (their gain applied at x[k]) or "after" it (applied from the next sample).
    solver_process: False starts no solver process (no `latency` stand-in either): the bank then holds the rest
    gain and what the in-loop iterations put there ("after"); with max_gain_age 1 the process's full solves
    (~9 ms) never qualify and only take CPU (docs/lmi.md, "Real-time use")."""

    name = "mpc"

    def __init__(self, p: VehicleParams, config: MpcConfig, max_gain_age: int = DEFAULT_MAX_GAIN_AGE,
                 source: str = "mpc", fallback: str = DEFAULT_FALLBACK, latency: int | None = None,
                 inloop_budget: int = 0, solver_budget: int = 0, prediction_horizon: int = 0,
                 solver_priority: int = 0, inloop_phase: str = "before", solver_process: bool = True) -> None:
        cfg = config.validated(source)
        if inloop_phase not in INLOOP_PHASES:
            raise ConfigError(f"{source}: inloop_phase = {inloop_phase!r} (expected one of: "
                              f"{', '.join(INLOOP_PHASES)})")
        if fallback not in FALLBACKS:
            raise ConfigError(f"{source}: fallback = {fallback!r} (expected one of: {', '.join(FALLBACKS)})")
        if not (isinstance(prediction_horizon, int) and 0 <= prediction_horizon <= MAX_PREDICTION_HORIZON):
            raise ConfigError(f"{source}: prediction_horizon = {prediction_horizon!r} samples (expected an integer "
                              f"0-{MAX_PREDICTION_HORIZON})")
        if not (isinstance(solver_priority, int) and 0 <= solver_priority <= MAX_SOLVER_PRIORITY):
            raise ConfigError(f"{source}: solver_priority = {solver_priority!r} (expected an integer "
                              f"0-{MAX_SOLVER_PRIORITY}: 0 normal scheduling, else SCHED_FIFO)")
        model, w_variance = discrete_model(p), sample_variance(p)
        self.prediction_horizon = prediction_horizon
        self._a, self._b2 = np.asarray(model.A, dtype=float), np.asarray(model.B2, dtype=float)
        # the loop's own solver only checks the certificate and holds the rest gain: no tracker to build
        self.solver = LmiMpcSolver(model, replace(cfg, use_tracking=False), w_variance=w_variance, source=source)
        self.oracle = np.asarray(self.solver.oracle.F, dtype=float)
        # the prediction while u_max does not clip: x[k+h] = Acl^h x, with the forces F Acl^j x (j < h) to check
        acl = self._a + self._b2 @ self.oracle
        self._acl_h = np.linalg.matrix_power(acl, prediction_horizon)
        self._forces_ahead = np.vstack([self.oracle @ np.linalg.matrix_power(acl, j)
                                        for j in range(max(prediction_horizon, 1))])  # (h = 0: not used)
        self.max_gain_age = int(max_gain_age)
        self.fallback = GainPath(fallback)
        self.u_max = cfg.u_max
        self.background: GainSource | None = None
        if self.solver.constrained and solver_process:
            self.background = (BackgroundLmiSolver(model, cfg, w_variance, budget=solver_budget,
                                                   priority=solver_priority) if latency is None
                               else DelayedLmiSolver(model, cfg, w_variance, latency, budget=solver_budget))
        self.solver_priority = getattr(self.background, "priority_granted", 0)  # the delayed stand-in: none
        self.inloop: InLoopSolver | None = None
        backend = self.solver.backend() if self.solver.constrained else None
        if inloop_budget > 0 and isinstance(backend, IpmBackend):
            self.inloop = InLoopSolver(backend, inloop_budget, source=f"{source} inloop_budget")
        self.inloop_after = inloop_phase == "after"
        self._after: Vector | None = None  # the binding state of this sample, for the iterations after its command
        self.bank = GainBank(self.solver.g2w2, BANK_SIZE)
        if self.solver.rest_certified is not None:
            self.bank.add(self.solver.rest_certified)
        self.k = -1
        self.last_path: GainPath | None = None
        self.gain_age = self.gain_age_max = 0
        self.path_counts: Counter[GainPath] = Counter()

    def reset(self) -> None:
        self.path_counts.clear()
        self.gain_age_max = 0

    def _choose(self, x: Vector) -> tuple[Matrix, GainPath, int]:
        """(F, path, gain age) for state x of sample self.k."""
        self._after = None
        if not self.solver.constrained or self.solver.certified_alpha2(x) is not None:
            return self.oracle, GainPath.CERTIFICATE, 0
        if self.background is not None:
            target = self.k + self.prediction_horizon  # the sample whose state the solver is handed
            if not self.background.busy(target):  # (no prediction computed for an offer that would be dropped)
                self.background.offer(target, self.predicted(x))
            for gain in self.background.received():
                self.bank.add(gain)
        self.bank.drop_older_than(self.k - self.max_gain_age)
        best = self.bank.best(x)
        if self.inloop is not None and self.inloop_after:
            self._after = x.copy()
        now = None if self.inloop is None or self.inloop_after else self.inloop.step(x)
        if now is not None and (best is None or now.alpha2 <= best[1]):
            return now.F, GainPath.TRACKED, 0
        if best is not None:
            gain = best[0]
            return gain.F, GainPath.CERTIFIED, 0 if gain.k < 0 else self.k - gain.k
        return (self.oracle if self.fallback == GainPath.HINF else np.zeros_like(self.oracle)), self.fallback, 0

    def predicted(self, x: Vector) -> Vector:
        """x^[k+h] (SI): h steps of x <- A x + B2 u from x, u = F_inf x clipped to +-u_max, no track input (x
        itself for h = 0)."""
        if self.prediction_horizon == 0:
            return x
        if self.u_max is None or float(np.abs(self._forces_ahead @ x).max()) <= self.u_max:
            out: Vector = self._acl_h @ x  # no force clipped on the way: the closed loop's h-th power
            return out
        for _ in range(self.prediction_horizon):
            x = self._a @ x + self._b2 @ np.clip(self.oracle @ x, -self.u_max, self.u_max)
        return x

    def step(self, m: Vector) -> Vector:
        self.k += 1
        x = np.asarray(m, dtype=float)[STATE]
        f, path, age = self._choose(x)
        u: Vector = np.asarray(f, dtype=float) @ x
        if path == GainPath.HINF and self.u_max is not None:
            u = np.clip(u, -self.u_max, self.u_max)
        if u.shape != (N_INPUTS,) or not np.isfinite(u).all():
            u, path = np.zeros(N_INPUTS), GainPath.ZERO
        self.last_path, self.gain_age = path, age
        self.gain_age_max = max(self.gain_age_max, age)
        self.path_counts[path] += 1
        return u

    @property
    def solver_failed(self) -> bool:
        """Whether the solver process died (or its pipe broke): the loop goes on with the certificate, the gains
        already in the bank, the in-loop iterations and the fallback."""
        return self.background is not None and self.background.failed

    def solver_normal_scheduling(self) -> None:
        """The solver process back on normal scheduling (the loop's own SCHED_FIFO was refused: a FIFO child would
        preempt it); `solver_priority` becomes 0."""
        if isinstance(self.background, BackgroundLmiSolver):
            self.background.normal_scheduling()
            self.solver_priority = self.background.priority_granted

    def prepare(self) -> None:
        """After the command of this sample: with `inloop_phase` "after" and a binding state, the in-loop
        iterations on it (their certified gain into the bank, tagged with this sample); then the in-loop
        solver's preparation for the next sample (its factors at the current iterate: InLoopSolver.prepare);
        nothing without `inloop_budget`."""
        if self.inloop is None:
            return
        if self._after is not None:
            g = self.inloop.step(self._after)
            self._after = None
            if g is not None:  # certified at its state by the compiled check: P and cap from its point
                self.bank.add(certified_gain(g.F, g.Q / g.alpha2, g.cap, self.k))
        self.inloop.prepare()

    def solve_times_ms(self) -> list[float]:
        """The solver process's newest SDP solve times (ms), bounded."""
        return [] if self.background is None else list(self.background.solve_ms)

    def linear_form(self) -> LinearController | None:
        return None

    def close(self) -> None:
        if self.background is not None:
            self.background.close()
            self.background = None
