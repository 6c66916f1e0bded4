"""Solver backends for the LMI problem of Theorem 3.1 (all solve the same LmiFormulation data).

Direct backends build their data once per formulation and change only what depends on x0:

- ``ipm``      railmpc_core.lmi.ipm (numpy, HKM predictor-corrector), F0 of block (17h) updated.
- ``clarabel`` Clarabel called directly on (P=0, q, A, b, PSD triangle cones); b updated. Chordal
               decomposition (needed for it to converge here) forbids in-place updates, so the solver
               object is rebuilt from the cached A each solve (a few ms).
- ``cvxopt``   CVXOPT conelp on (c, G, h) with 's' cones (full column-major blocks); h updated.
- ``scs``      SCS with b updated in place and warm-started from the previous solution.

Reference paths (pay cvxpy's canonicalisation every solve):

- ``cvxpy``    cvxpy + Clarabel on the scaled delta form (17h)-(20h).
- ``cvxpy-paper`` cvxpy + Clarabel on (17)-(20) exactly as printed (the baseline of ``railmpc bench lmi``).
"""

from __future__ import annotations

import importlib
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.lmi.config import ALL_BACKENDS, InputConstraint, StateConstraint
from railmpc_core.lmi.formulation import LmiFormulation
from railmpc_core.lmi.ipm import LmiBlock, LmiProblem, WarmPoint
from railmpc_core.lmi.weights import PerformanceOutput
from railmpc_core.vehicle import DiscreteModel

START_MU = 0.01  # ipm: every solve starts from the x0 = 0 iterate at mu = START_MU mu_0 (IpmBackend._starts)
# ipm: (19h)-(20h) are solved with their identity block shrunk by this (relative): a point optimal to the solver's
# tolerance then meets the true (19)-(20) strictly, which the certificates check (IpmBackend)
CONSTRAINT_BACKOFF = 1e-5


@dataclass
class BackendResult:
    """Raw solver answer: v (scaled variables) or None, a solver-independent status, iterations."""

    v: Vector | None
    status: str  # "optimal" | "inaccurate" | "infeasible" | "failed"
    iterations: int
    detail: str = ""


class Backend(Protocol):
    name: str

    def solve(self, x0: Vector) -> BackendResult: ...


class IpmBackend:
    """The interior-point solver of railmpc_core.lmi.ipm (default).

    It solves (19h)-(20h) backed off: the identity block of each replaced by (1 - CONSTRAINT_BACKOFF) I. At the
    optimum the constraints are active, so an iterate optimal to the tolerance violates them by about its primal
    residual (~1e-7), and the in-loop certificate, which checks the true (19h)-(20h), refused such converged
    iterates on 8 of 300 bench samples; backed off, every one is strictly inside the true constraints. The cost
    in alpha^2 is of the order of the back-off (measured in docs/lmi.md). `backoff` is F0 of the true problem
    minus F0 of the solved one as a flat buffer (nonzero on those identity blocks only), so -<F0 + backoff, Z>
    is the dual bound of the true problem (the dual constraints <F_i, Z> = q_i do not involve F0)."""

    name = "ipm"

    def __init__(self, form: LmiFormulation, tol: float = 1e-6, max_iter: int = 50,
                 time_limit_s: float | None = None) -> None:
        self.form, self.tol, self.max_iter, self.time_limit_s = form, tol, max_iter, time_limit_s

        self.structure = form.matrix_structure()  # Qh, Yh as one matrix: Kronecker-structured Schur complement
        self.problem = LmiProblem(form.q, [LmiBlock(f0, fb) for f0, fb in zip(form.F0_blocks, form.F_blocks,
                                                                                 strict=True)], self.structure)
        true_f0 = self.problem.f0.copy()
        for b in range(2, len(form.F0_blocks)):  # the constraint blocks: [[I, B_j], [B_j', Qh]]
            f0 = form.F0_blocks[b].copy()
            k = f0.shape[0] - form.n
            f0[:k, :k] *= 1.0 - CONSTRAINT_BACKOFF
            self.problem.set_f0(b, f0)
        self.backoff = true_f0 - self.problem.f0
        # phase 1 (feasibility test), built now rather than inside the first timed solve that needs it
        blocks = [LmiBlock(f0, np.concatenate([fb, np.eye(fb.shape[1])[None]], axis=0))
                  for f0, fb in zip(form.F0_blocks, form.F_blocks, strict=True)]
        q = np.zeros(form.n_var + 1)
        q[-1] = 1.0
        self._phase1 = LmiProblem(q, blocks, self.structure)
        self._start: WarmPoint | None = None
        self._start1: WarmPoint | None = None

    def set_typical(self, v: Vector) -> None:
        """Scale the starting point by the blocks at a typical solution v (LmiProblem.set_start_scale)."""
        typical = self.form.blocks(*self.form.unpack(v), np.zeros(self.form.n))
        self.problem.set_start_scale(typical)
        self._phase1.set_start_scale(typical)
        self._start = self._start1 = None
        self._starts()

    def _starts(self) -> tuple[WarmPoint | None, WarmPoint | None]:
        """Starting points for every state: the iterates at mu = START_MU mu_0 of the solves at x0 = 0.

        The dual constraints do not depend on x0 and the primal ones only through xi in (17h), so this
        well-centred point is nearly feasible for any state (measured: 15 instead of 18 iterations)."""
        if self._start is None:
            f0 = self.form.f0_blocks_for(np.zeros(self.form.n))[0]
            self.problem.set_f0(0, f0)
            self._start = self.problem.solve(tol=self.tol, max_iter=self.max_iter, warm_mu=START_MU).warm
            self._phase1.set_f0(0, f0)
            self._start1 = self._phase1.solve(tol=1e-7, max_iter=self.max_iter, warm_mu=START_MU).warm
        return self._start, self._start1

    def start(self) -> WarmPoint:
        """The fixed starting point of every solve (see _starts)."""
        start = self._starts()[0]
        assert start is not None, "the x0 = 0 solve reached no iterate at mu = START_MU mu_0"
        return start

    def solve(self, x0: Vector) -> BackendResult:
        f = self.form
        t_start = time.perf_counter()
        start = self._starts()[0]
        self.problem.set_f0(0, f.f0_blocks_for(x0)[0])  # only (17h) depends on x0
        r = self.problem.solve(tol=self.tol, max_iter=self.max_iter, time_limit_s=self.time_limit_s, warm=start,
                               stall_exit=True)
        iterations = r.iterations
        stall = ""
        if r.status == "stalled":
            # The primal residual stopped decreasing (what an infeasible state looks like): settle it with
            # phase 1; if that finds the problem strictly feasible, resume from the stalled iterate.
            verdict, t_opt = self.phase1(x0)
            stall = f"stalled at iteration {iterations} (pres {r.pres:.1e}); phase 1: min t = {t_opt:.3g}"
            if verdict == "infeasible":
                return BackendResult(None, "infeasible", iterations, f"ipm {stall}")
            left = None if self.time_limit_s is None else self.time_limit_s - (time.perf_counter() - t_start)
            r = self.problem.solve(tol=self.tol, max_iter=max(1, self.max_iter - iterations), warm=r.warm,
                                   time_limit_s=left)
            iterations += r.iterations
            stall = f"; {stall}, resumed"
        if r.status == "optimal":
            return BackendResult(r.v, "optimal", iterations, stall.lstrip("; "))
        # Close to a singular optimum Cholesky of S or Z can fail one step before the stopping test:
        # accept the last iterate if it is (nearly) primal feasible with a small dual residual and gap.
        gap = abs(r.pobj - r.dobj) / (1.0 + abs(r.pobj) + abs(r.dobj))
        if r.pres < 1e-7 and r.dres < 1e-4 and gap < 1e-5:
            return BackendResult(r.v, "inaccurate", iterations,
                                 f"ipm {r.status}: gap {gap:.1e} dres {r.dres:.1e}{stall}")
        detail = f"ipm {r.status}: pres {r.pres:.1e} dres {r.dres:.1e}{stall}"
        if r.status == "timeout":
            return BackendResult(None, "timeout", iterations, detail)
        verdict, t_opt = self.phase1(x0)
        return BackendResult(None, verdict, iterations, f"{detail}; phase 1: min t = {t_opt:.3g}")

    def phase1(self, x0: Vector) -> tuple[str, float]:
        """Decide feasibility: min t s.t. F(v) + t I >= 0 (t >= -1 because of the constant identity blocks).

        "infeasible" when the dual bound of t is > 0 (a certificate: dual residual < 1e-6 and dual objective
        > 1e-6), "failed" when t < 0 was reached (the problem is strictly feasible, so the main solve failed),
        else "failed" as well. Stops as soon as one of the two is reached (sign_exit)."""
        start = self._starts()[1]
        self._phase1.set_f0(0, self.form.f0_blocks_for(x0)[0])
        r = self._phase1.solve(tol=1e-7, max_iter=self.max_iter, warm=start, sign_exit=1e-6)
        if r.dres < 1e-6 and r.dobj > 1e-6:
            return "infeasible", r.dobj
        return "failed", r.pobj


class ClarabelBackend:
    name = "clarabel"

    def __init__(self, form: LmiFormulation, tol: float = 1e-9) -> None:
        import clarabel

        self._clarabel = clarabel
        self.form = form
        self.cones = [clarabel.PSDTriangleConeT(n) for n in form.block_sizes]
        self.P = sp.csc_matrix((form.n_var, form.n_var))
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.presolve_enable = False
        st.static_regularization_enable = False
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = tol
        self.settings = st

    def solve(self, x0: Vector) -> BackendResult:
        solver = self._clarabel.DefaultSolver(self.P, self.form.q, self.form.A, self.form.b_for(x0), self.cones,
                                              self.settings)
        sol = solver.solve()
        status = str(sol.status)
        v = np.array(sol.x, dtype=float)
        if status == "Solved":
            return BackendResult(v, "optimal", int(sol.iterations))
        if status == "AlmostSolved":
            return BackendResult(v, "inaccurate", int(sol.iterations), status)
        if "Infeasible" in status:
            return BackendResult(None, "infeasible", int(sol.iterations), status)
        return BackendResult(None, "failed", int(sol.iterations), status)


class CvxoptBackend:
    name = "cvxopt"

    def __init__(self, form: LmiFormulation, tol: float = 1e-9, max_iter: int = 40) -> None:
        import cvxopt

        self._cvxopt = cvxopt
        self.form = form
        cols = [np.concatenate([fb[i].ravel(order="F") for fb in form.F_blocks]) for i in range(form.n_var)]
        self.G = cvxopt.sparse(cvxopt.matrix(-np.array(cols).T))
        self.c = cvxopt.matrix(form.q)
        self.dims = {"l": 0, "q": [], "s": list(form.block_sizes)}
        self.options = {"show_progress": False, "abstol": tol, "reltol": tol, "feastol": tol, "maxiters": max_iter}

    def solve(self, x0: Vector) -> BackendResult:
        h = np.concatenate([b.ravel(order="F") for b in self.form.f0_blocks_for(x0)])
        r = self._cvxopt.solvers.conelp(self.c, self.G, self._cvxopt.matrix(h), self.dims, options=self.options)
        v = np.array(r["x"], dtype=float).ravel() if r["x"] is not None else None
        if r["status"] == "optimal":
            return BackendResult(v, "optimal", int(r["iterations"]))
        if v is not None and r["primal infeasibility"] is not None and r["primal infeasibility"] < 1e-7 and \
                r["relative gap"] is not None and r["relative gap"] < 1e-5:
            return BackendResult(v, "inaccurate", int(r["iterations"]), str(r["status"]))
        status = "infeasible" if "infeasible" in str(r["status"]) else "failed"
        return BackendResult(None, status, int(r["iterations"]), str(r["status"]))


def _scs_order(n: int) -> NDArray[np.intp]:
    """Permutation from Clarabel's svec (upper, column-major) to SCS's (lower, column-major)."""
    clar = {}
    k = 0
    for j in range(n):
        for i in range(j + 1):
            clar[(i, j)] = k
            k += 1
    out = [clar[(j, i)] for j in range(n) for i in range(j, n)]  # lower (i>=j) col-major: element (i,j)=(j,i) upper
    return np.array(out)


class ScsBackend:
    name = "scs"

    def __init__(self, form: LmiFormulation, eps: float = 1e-7, max_iters: int = 20000) -> None:
        import scs

        self.form = form
        perm = []
        off = 0
        for n in form.block_sizes:
            perm.append(off + _scs_order(n))
            off += n * (n + 1) // 2
        self.perm = np.concatenate(perm)
        self.A = sp.csc_matrix(form.A[self.perm, :])
        data = {"A": self.A, "b": form.b0[self.perm], "c": form.q}
        self.solver = scs.SCS(data, {"s": list(form.block_sizes)}, verbose=False, eps_abs=eps, eps_rel=eps,
                              max_iters=max_iters)
        self._warm: tuple[Vector, Vector, Vector] | None = None

    def solve(self, x0: Vector) -> BackendResult:
        self.solver.update(b=self.form.b_for(x0)[self.perm])
        if self._warm is not None:
            x, y, s = self._warm
            r = self.solver.solve(warm_start=True, x=x, y=y, s=s)
        else:
            r = self.solver.solve()
        info = r["info"]
        status = str(info["status"])
        if status in ("solved", "solved_inaccurate"):
            self._warm = (r["x"], r["y"], r["s"])
            return BackendResult(np.asarray(r["x"], float), "optimal" if status == "solved" else "inaccurate",
                                 int(info["iter"]), status)
        if "infeasible" in status:
            return BackendResult(None, "infeasible", int(info["iter"]), status)
        return BackendResult(None, "failed", int(info["iter"]), status)


class CvxpyBackend:
    """cvxpy + Clarabel on the scaled delta form, x0 as a cvxpy Parameter (reference path)."""

    name = "cvxpy"

    def __init__(self, form: LmiFormulation) -> None:
        cp: Any = importlib.import_module("cvxpy")
        self._cp = cp
        f = form
        n, nu, nz = f.n, f.nu, f.nz
        nw = f.b1h.shape[1]
        self.form = f
        self.qh = cp.Variable((n, n), symmetric=True)
        self.yh = cp.Variable((nu, n))
        self.ah = cp.Variable()
        self.xi = cp.Parameter(n)
        qh, yh, ah = self.qh, self.yh, self.ah
        dt, rho = f.model.dt, f.rho
        sdt = math.sqrt(dt)
        mh = f.adh @ qh + f.b2h @ yh
        gh = f.lx @ qh + f.lu @ yh
        one = np.ones((1, 1))
        xi_col = cp.reshape(self.xi, (n, 1), order="F")
        lmi17 = cp.bmat([[one, f.om * one, xi_col.T], [f.om * one, cp.reshape(ah, (1, 1), order="F"),
                                                          np.zeros((1, n))], [xi_col, np.zeros((n, 1)), qh]])
        z = np.zeros
        lmi18 = cp.bmat([
            [-qh, z((n, nw)), sdt * mh.T, math.sqrt(dt / rho) * gh.T],
            [z((nw, n)), -ah * f.gamma2 * np.eye(nw), math.sqrt(rho) * ah * f.b1h.T, z((nw, nz))],
            [sdt * mh, math.sqrt(rho) * ah * f.b1h, mh + mh.T, gh.T / math.sqrt(rho)],
            [math.sqrt(dt / rho) * gh, z((nz, nw)), gh / math.sqrt(rho), -ah * np.eye(nz)],
        ])
        cons = [0.5 * (lmi17 + lmi17.T) >> 0, -0.5 * (lmi18 + lmi18.T) >> 0]
        for h in f.hrows:
            nh = h.shape[0]
            blk = cp.bmat([[np.eye(nh), h @ yh], [(h @ yh).T, qh]])
            cons.append(0.5 * (blk + blk.T) >> 0)
        for e in f.erows:
            ne = e.shape[0]
            off = e @ (f.ah @ qh + f.b2zh @ yh)
            blk = cp.bmat([[np.eye(ne), off], [off.T, qh]])
            cons.append(0.5 * (blk + blk.T) >> 0)
        self.problem = cp.Problem(cp.Minimize(ah), cons)

    def solve(self, x0: Vector) -> BackendResult:
        cp = self._cp
        self.xi.value = self.form.xi(x0)
        try:
            with warnings.catch_warnings():  # "solution may be inaccurate": reported through the status instead
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=cp.CLARABEL, static_regularization_enable=False, tol_gap_abs=1e-9,
                                   tol_gap_rel=1e-9, tol_feas=1e-9)
        except cp.error.SolverError as exc:
            return BackendResult(None, "failed", 0, str(exc))
        status = str(self.problem.status)
        iters = int(self.problem.solver_stats.num_iters or 0)
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.qh.value is not None:
            v = self.form.v_from(float(np.asarray(self.ah.value)), np.asarray(self.qh.value), np.asarray(self.yh.value))
            return BackendResult(v, "optimal" if status == cp.OPTIMAL else "inaccurate", iters, status)
        if "infeasible" in status:
            return BackendResult(None, "infeasible", iters, status)
        return BackendResult(None, "failed", iters, status)


@dataclass
class PaperResult:
    """Answer of the as-printed formulation: alpha^2, Q, Y, F = Y Q^-1 in SI units (None if it failed)."""

    alpha2: float | None
    Q: Matrix | None
    Y: Matrix | None
    F: Matrix | None
    status: str
    solve_ms: float


class CvxpyPaperBaseline:
    """(17)-(20) exactly as printed in the paper, in SI units, cvxpy + Clarabel default settings."""

    name = "cvxpy-paper"

    def __init__(self, model: DiscreteModel, perf: PerformanceOutput, gamma2: float, wbar: float,
                 inputs: Sequence[InputConstraint] = (), states: Sequence[StateConstraint] = ()) -> None:
        cp: Any = importlib.import_module("cvxpy")
        self._cp = cp
        n, nu = model.B2.shape
        nw = model.B1.shape[1]
        nzu, nzx = nu, perf.Cz.shape[0] - nu  # z = [sqrt(R) u; sqrt(Q) y]: C1/C2 split of the paper
        self.q = cp.Variable((n, n), symmetric=True)
        self.y = cp.Variable((nu, n))
        self.a2 = cp.Variable()
        self.x0 = cp.Parameter(n)
        q, y, a2 = self.q, self.y, self.a2
        g2w2 = gamma2 * wbar**2
        x0c = cp.reshape(self.x0, (n, 1), order="F")
        one = np.ones((1, 1))
        a2m = cp.reshape(a2, (1, 1), order="F")
        lmi17 = cp.bmat([[one, g2w2 * one, x0c.T], [g2w2 * one, g2w2 * a2m, np.zeros((1, n))],
                         [x0c, np.zeros((n, 1)), q]])
        acl = model.A @ q + model.B2 @ y
        zy = perf.Cz[nu:] @ q + perf.Dzu[nu:] @ y  # sqrt(Q)(C Q + D1u Y)
        zu = perf.Dzu[:nu] @ y  # sqrt(R) Y
        z = np.zeros
        lmi18 = cp.bmat([
            [-q, z((n, nw)), acl.T, zy.T, zu.T],
            [z((nw, n)), -a2 * gamma2 * np.eye(nw), a2 * model.B1.T, z((nw, nzx)), z((nw, nzu))],
            [acl, a2 * model.B1, -q, z((n, nzx)), z((n, nzu))],
            [zy, z((nzx, nw)), z((nzx, n)), -a2 * np.eye(nzx), z((nzx, nzu))],
            [zu, z((nzu, nw)), z((nzu, n)), z((nzu, nzx)), -a2 * np.eye(nzu)],
        ])
        cons = [0.5 * (lmi17 + lmi17.T) >> 0, 0.5 * (lmi18 + lmi18.T) << 0]
        for con in inputs:
            nh = con.H.shape[0]
            blk = cp.bmat([[con.ubar**2 * np.eye(nh), con.H @ y], [(con.H @ y).T, q]])
            cons.append(0.5 * (blk + blk.T) >> 0)
        for scon in states:
            ne = scon.E.shape[0]
            s0 = scon.xbar**2 * np.eye(ne) - (1 + wbar**2) * scon.E @ model.B1 @ model.B1.T @ scon.E.T
            off = scon.E @ acl
            blk = cp.bmat([[s0, off], [off.T, q / (1 + wbar**2)]])
            cons.append(0.5 * (blk + blk.T) >> 0)
        self.problem = cp.Problem(cp.Minimize(a2), cons)

    def solve(self, x0: Vector) -> PaperResult:
        cp = self._cp
        self.x0.value = np.asarray(x0, float)
        t = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=cp.CLARABEL)
            status = str(self.problem.status)
        except cp.error.SolverError as exc:
            status = f"solver_error: {exc}"
        ms = (time.perf_counter() - t) * 1e3
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.q.value is not None:
            q, y = np.asarray(self.q.value), np.asarray(self.y.value)
            return PaperResult(float(np.asarray(self.a2.value)), q, y, np.linalg.solve(q, y.T).T, status, ms)
        return PaperResult(None, None, None, None, status, ms)


def make_backend(name: str, form: LmiFormulation) -> Backend:
    """The backend called ``name`` (one of BACKENDS) for this formulation."""
    table: dict[str, type] = {"ipm": IpmBackend, "clarabel": ClarabelBackend, "cvxopt": CvxoptBackend,
                              "scs": ScsBackend, "cvxpy": CvxpyBackend}
    if name not in table:
        raise ValueError(f"unknown LMI backend {name!r}; choose one of {', '.join(ALL_BACKENDS)}")
    backend: Backend = table[name](form)
    return backend
