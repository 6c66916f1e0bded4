"""Theorem 3.1 at x[k] within the sample: a real-time iteration of the IPM, certified at x[k].

Instead of a full solve per sample, `InLoopSolver.step(x)` runs at most `budget` predictor-corrector
iterations of the IPM (railmpc_core.lmi.ipm, one compiled iteration each) from the previous sample's last
primal-dual iterate (only (17h) depends
on the state, through xi, so the iterate of x[k-1] is a near-optimal start for x[k]) and certifies every
iterate, the start included, at x[k] by scaling (the check of railmpc_core.lmi.certified.certify_iterate,
with (18h) checked without tolerance, ITERATE_TOL): t v with the smallest t that makes (17h) hold at x[k],
kept only if (18h)-(20h) hold there too. So whatever it returns is
a feasible point of (17)-(20) at x[k] with its own Q and alpha^2, and alpha^2 is the cost it guarantees;
how close that is to the optimum of a full solve is measured (`railmpc bench lmi`, key in_loop), not
assumed. When it is not certified the caller takes the next certified choice
(railmpc_core.controllers.mpc_realtime).

The iterations, the certificates and the stopping tests of one sample are one compiled call
(railmpc_core.lmi.ipm_step.track); with a time limit, one call per iteration with the clock read between
(so at least one iteration runs whatever the limit).

As in a real-time iteration (Diehl et al., the preparation and feedback phases), what does not depend on
x[k+1] is done before it arrives: `prepare()`, called once the command of sample k is out, computes at the
current iterate the factors of S and Z, the Schur matrix and its Cholesky factor, and the state-independent
part of the residuals; `step(x[k+1])` then only forms the right-hand sides at x[k+1], solves, takes the
step and certifies. The arithmetic is the same as without the split (the same iterates, bit for bit).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.errors import ConfigError
from railmpc_core.lmi.backends import IpmBackend
from railmpc_core.lmi.config import DEFAULT_INLOOP_BUDGET
from railmpc_core.lmi.ipm import STEP_FRACTION
from railmpc_core.lmi.ipm_step import (
    STEP_OK,
    TRACK_BUDGET,
    TRACK_FAILED,
    Factors,
    at_state,
    prepare_residuals,
    run_prepare,
    track,
)
from railmpc_core.lmi.kernels import physical_gain

GAP = 1e-3  # stop early once the certified alpha^2 is within this of the dual bound
# -(18h) of a certified iterate: positive definite by its Cholesky factor, no tolerance. An interior iterate
# satisfies (18h) strictly (its smallest eigenvalue is > 0 on the bench states), and a tolerance of the SDP's
# own size (certified.BOUNDED_REAL_TOL, relative to the largest entry, ~1e3 here) would accept points whose
# alpha^2 lies below the optimum.
ITERATE_TOL = 0.0


@dataclass(frozen=True)
class InLoopGain:
    """u = F x (2 x 10, SI) at a point of Theorem 3.1 feasible at x: alpha^2 (SI), Q (10 x 10, SI) scaled so
    that (17) holds at x; gap: alpha^2 / (c dobj) - 1, the distance to the dual bound (an upper bound on the
    relative suboptimality, to the dual residual); iterations: IPM iterations spent this sample; cap: the largest
    alpha^2 at which (19)-(20) hold for Q = alpha^2 P^-1, P = alpha^2 Q^-1 (railmpc_core.lmi.certified)."""

    F: Matrix
    alpha2: float
    Q: Matrix
    gap: float
    iterations: int
    cap: float


class InLoopSolver:
    """At most `budget` IPM iterations per sample along the closed-loop trajectory (module docstring),
    stopping as soon as an iterate is certified at x within `gap` of the dual bound."""

    def __init__(self, backend: IpmBackend, budget: int = DEFAULT_INLOOP_BUDGET, gap: float = GAP,
                 source: str = "in-loop solver") -> None:
        if not (isinstance(budget, int) and budget >= 1):
            raise ConfigError(f"{source}: budget = {budget!r} must be at least 1 IPM iteration")
        self.backend, self.budget, self.gap = backend, budget, float(gap)
        self.form = backend.form
        p = backend.problem
        # the iterate (v, S, Z) and its residuals, carried from sample to sample in place
        self.v, self.s, self.z = np.empty(p.m), np.empty(p.N), np.empty(p.N)
        self.rp, self.rd, self.flat = np.empty(p.N), np.empty(p.m), np.empty(p.N)
        self.prev, self.info = np.ones(2), np.empty(5)
        self.state = np.zeros(4, dtype=np.intp)  # ipm_step.track's; state[3]: the next iteration is prepared
        # the preparation: the factors, and F(v) without f0 (which holds the state)
        self.factors = Factors.empty(p.N, p.m)
        self.fv, self.adj = np.empty(p.N), np.empty(p.m)
        o, size = int(p.layout[0, 0]), int(p.layout[0, 1])  # (17h): xi in row 0 and column 0 from entry 2 on
        n = self.form.n
        self.xpos = np.concatenate([o + 2 + np.arange(n), o + (2 + np.arange(n)) * size]).astype(np.intp)
        self.best, self.vbest = np.zeros(5), np.empty(p.m)
        self.xi = np.empty(n)
        sc = self.form.scaling
        self._c, self._kq = sc.c, self.form.model.dt * sc.kappa
        d, f = p.step_data, self.factors  # track's arguments that stay the same from call to call
        self._constant = (f.cs, f.cz, f.w, f.mat, f.lo, d.q, d.ntot, d.boff, d.bn, d.fd, d.fdt, d.r, d.c, d.cmat,
                          d.coff, d.bterms, d.pbase, d.n_pairs, d.gather, d.rows, d.cols, d.dense, d.fdense)
        self.warm = False
        self.step(np.full(self.form.n, 1e-3))  # compiles (or loads) the loop now, not inside a sample
        self.prepare()
        self._gain(backend.start().v)  # and the conversion, whether or not that step was certified
        self.reset()

    def reset(self) -> None:
        """Start the next step from the solver's fixed start (the x0 = 0 iterate)."""
        self.warm = False
        self.state[3] = 0

    def prepare(self) -> bool:
        """The state-independent half of the next sample's first iteration, done ahead (the preparation phase
        of a real-time iteration): the factors of S and Z, the Schur matrix and its Cholesky factor at the
        current iterate (ipm_step.prepare; ~45 % of an iteration). `step` uses them if nothing has moved the
        iterate since, and computes them itself otherwise, with the same arithmetic either way. Call it after
        the command of this sample is out; True when the factors are ready (also when they already were).
        With them, the residuals' state-independent part (ipm_step.prepare_residuals)."""
        if not self.warm:
            return False
        if self.state[3] != 1:
            problem = self.backend.problem
            data = problem.step_data
            ok = run_prepare(data, self.s, self.z, self.factors) == STEP_OK
            if ok:
                prepare_residuals(self.v, self.z, data.q, data.fd, data.fdt, self.fv, self.rd, self.adj)
            self.state[3] = int(ok)
        return bool(self.state[3] == 1)

    def step(self, x: Vector) -> InLoopGain | None:
        """The in-loop gain at x, or None when no iterate is certified at x (or a step failed)."""
        form, problem, backend, state = self.form, self.backend.problem, self.backend, self.state
        if not self.warm:
            start = backend.start()
            self.v[:], self.s[:], self.z[:] = start.v, start.S, start.Z
            state[3] = 0
        prepared = bool(state[3] == 1)
        # only (17h) depends on x (f0_blocks_for(x), entry by entry); prepared: rp and F(v) + f0 at x at once
        problem.f0_norm = at_state(np.asarray(x, dtype=np.float64), form.xi_scale, self.xpos, problem.f0, prepared,
                                   self.fv, self.s, self.flat, self.rp, self.xi)
        state[0], state[1], state[2] = 0, 1 if prepared else -1, -1  # (the first iteration does not read prev)
        self.best[3] = 0.0
        limit = backend.time_limit_s
        t_end = math.inf if limit is None else time.perf_counter() + limit
        while True:
            budget = self.budget if limit is None else min(self.budget, int(state[0]) + 1)
            status = track(self.v, self.s, self.z, self.rp, self.rd, self.flat, self.prev, self.info, state,
                           self.best, self.vbest, budget, backend.tol, STEP_FRACTION, self.gap, problem.f0,
                           problem.f0_norm, problem.q_norm, problem.layout, form.n, form.om, self.xi, ITERATE_TOL,
                           backend.backoff, *self._constant)
            if budget == self.budget or status != TRACK_BUDGET or time.perf_counter() > t_end:
                break
        self.warm = status != TRACK_FAILED
        if not self.warm:
            state[3] = 0
        if self.best[3] == 0.0:  # an iterate certified before a failed step is still certified at x
            return None
        t, ah, gap, _, t_max = self.best.tolist()
        q, f, ok = self._gain(self.vbest, t)
        if not ok:
            return None
        ca = self._c * ah
        return InLoopGain(f, ca * t, q, gap, int(state[0]), ca * t_max)

    def _gain(self, v: Vector, t: float = 1.0) -> tuple[Matrix, Matrix, bool]:
        """(t Q, F, ok) in SI of the scaled iterate v (kernels.physical_gain: LmiFormulation.physical compiled;
        F does not change with the scaling t)."""
        form = self.form
        sc = form.scaling
        q, f, ok = physical_gain(v, form.qfull, form.nu, sc.sx, sc.su, self._kq * t)
        return q, f, bool(ok)
