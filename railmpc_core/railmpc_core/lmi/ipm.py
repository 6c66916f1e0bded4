"""A small dense primal-dual interior-point solver for block-diagonal LMI problems.

    (P)  min q'v  s.t.  S = F0 + sum_i v_i F_i >= 0          (blocks b: S_b = F0_b + sum_i v_i F_b,i)
    (D)  max -<F0, Z>  s.t.  <F_i, Z> = q_i,  Z >= 0

Infeasible-start path following with the HKM search direction and Mehrotra's predictor-corrector:
with residuals rp = F(v) - S, rd = q - <F, Z>, W = S^-1 and the complementarity target Rc,

    dS = rp + sum_j dv_j F_j,   dZ = sym((Rc - Z dS) W),
    M dv = <F_i, Rc W> - <F_i, Z rp W> - rd_i,   M_ij = <F_i, W F_j Z>   (Schur complement, SPD)

Predictor Rc = -ZS; corrector Rc = sigma mu I - ZS - dZa dSa, sigma = (mu_aff/mu)^3, mu_aff at the
predictor direction with the previous iteration's step lengths (the exact predictor step lengths cost one
more eigenvalue computation per iteration and gave the same median iteration count). Steps keep S, Z
positive definite (fraction step_fraction of the largest step, from the eigenvalues of L^-1 dS L^-T).

rp is updated as (1 - step) rp (exact: dS is formed from rp) and recomputed before convergence is declared;
rd is recomputed each iteration, and M dv = b is solved with one step of iterative refinement (M is nearly
singular at the degenerate optimum of the LMI-MPC problem).

Cost. All blocks live in one flat buffer (blocks of equal size stacked, blocks at most PAD smaller padded),
and one iteration, from the factors of S and Z to the step, is one compiled call (railmpc_core.lmi.ipm_step);
this module keeps the loop, the stopping tests and the data. The Schur matrix is the expensive part; two ways
of forming it:

- dense variables j: M[:, j] = <F_i, W F_j Z> for all i (W F_j Z per block, then one sparse product
  with the adjoint);
- a matrix variable X (MatrixStructure): when a group of variables forms a matrix X (here X = [Qh; Yh])
  and every block is A(X) = sum_t (U_t X V_t' + V_t X' U_t'), the Schur operator X -> A*(W A(X) Z), with
  A*(G) = sum_s U_s'(G + G')V_s, is, in vec(X) coordinates (K the commutation matrix),

      sum_{b,s,t} kron(V_s'ZV_t, U_s'WU_t) + kron(V_s'WV_t, U_s'ZU_t)
                  + [kron(V_s'ZU_t, U_s'WV_t) + kron(V_s'WU_t, U_s'ZV_t)] K

  (from tr(U_s E_i V_s' W U_t E_j V_t' Z) etc.), i.e. products of the small matrices C_b'WC_b and C_b'ZC_b
  with C_b = [U_1 V_1 .. U_T V_T], summed over blocks and term pairs by matrix products, then gathered
  to the variables by the duplication pattern of X (the upper triangle; the lower one by symmetry). Both
  sums are symmetric under the exchange of the two factors' index pairs (the term pairs (s, t) and (t, s)
  are transposes of each other), so only half of each is formed: ~0.3 Mflop for this LMI instead of ~10
  (tests check it against the dense formula).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from numpy.typing import NDArray

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.lmi.ipm_step import DRES_FACTOR, STEP_OK, StepData, run_step
from railmpc_core.lmi.ipm_step import schur as step_schur
from railmpc_core.lmi.kernels import SymCsr


@dataclass
class IpmResult:
    v: Vector
    status: str  # "optimal" | "max_iter" | "numerical_error" | "timeout"
    iterations: int
    pobj: float
    dobj: float
    pres: float  # relative primal residual
    dres: float  # relative dual residual
    warm: WarmPoint | None = None


@dataclass
class WarmPoint:
    """An interior iterate (v, S and Z as the solver's flat buffers) to restart from."""

    v: Vector
    S: Vector
    Z: Vector


@dataclass
class LmiBlock:
    """S_b(v) = F0 + tensordot(v, F) with F of shape (m, n, n)."""

    F0: Matrix
    F: NDArray[np.float64]


@dataclass
class MatrixStructure:
    """The variables v[index] as one matrix X (shape r x c) and how each block depends on X.

    X = sum_j v[index[j]] E_j, E_j with ones at the column-major vec positions pos[j, 0] and pos[j, 1]
    (pos[j, 1] = -1 when there is one). Block b depends on these variables as sum over terms[b] of
    U X V' + V X' U' (U: n_b x r, V: n_b x c); LmiProblem checks this against the blocks' F.
    """

    shape: tuple[int, int]
    index: NDArray[np.intp]
    pos: NDArray[np.intp]
    terms: list[list[tuple[Matrix, Matrix]]]


PAD = 2
STEP_FRACTION = 0.95  # of the largest step keeping S, Z positive definite (0.98, 0.99 need more iterations)
STALL_STEPS, STALL_STEP, STALL_PRES = 3, 0.2, 1e-4  # stall_exit: primal steps below STALL_STEP in a row (on the
# bench states: infeasible ones reach 3 after 8-9 iterations, feasible ones never 2)


class _Csr:
    """A sparse matrix (CSR, index arrays as intp) for the compiled code (`parts`) and `a @ x`."""

    def __init__(self, dense: Matrix) -> None:
        m = scipy.sparse.csr_matrix(dense)
        self.matrix = m
        self.parts = (np.asarray(m.data, dtype=np.float64), np.asarray(m.indices, dtype=np.intp),
                      np.asarray(m.indptr, dtype=np.intp))

    def __matmul__(self, x: Vector) -> Vector:
        out: Vector = self.matrix @ x
        return out


class _Group:
    """All blocks of one size n (k of them) at [off, off + k n^2) of the flat buffers."""

    def __init__(self, n: int, members: list[int], off: int) -> None:
        self.n, self.k, self.members = n, len(members), members
        self.sl = slice(off, off + self.k * n * n)
        self.shape1 = (self.k, n, n)


def _pad(b: LmiBlock, n: int) -> LmiBlock:
    k = n - b.F0.shape[0]
    if k == 0:
        return b
    f0 = np.eye(n)
    f0[:-k, :-k] = b.F0
    f = np.zeros((b.F.shape[0], n, n))
    f[:, :-k, :-k] = b.F
    return LmiBlock(f0, f)


class LmiProblem:
    """(P)/(D) with its blocks grouped by size once; constant terms F0 can be replaced between solves.

    structure (optional): a matrix variable whose Schur block is formed from the Kronecker formula of the
    module docstring; all other variables are treated as dense."""

    def __init__(self, q: Vector, blocks: Sequence[LmiBlock], structure: MatrixStructure | None = None) -> None:
        self.q = np.asarray(q, dtype=float)
        m = self.m = self.q.shape[0]
        # Blocks at most PAD smaller than a larger block are padded to its size with a constant 1 on the new
        # diagonal (the LMI is unchanged): blocks of one size lie together in the flat buffers.
        sizes = sorted({b.F0.shape[0] for b in blocks})
        target = {n: n for n in sizes}
        for n in sizes:
            bigger = [k for k in sizes if n < k <= n + PAD]
            if bigger:
                target[n] = max(bigger)
        self.sizes = [b.F0.shape[0] for b in blocks]
        padded = [_pad(b, target[b.F0.shape[0]]) for b in blocks]
        self.groups: list[_Group] = []
        self.where: list[tuple[int, int]] = [(0, 0)] * len(blocks)
        off = 0
        for n in sorted(set(target.values())):
            members = [i for i, b in enumerate(padded) if b.F0.shape[0] == n]
            g = _Group(n, members, off)
            for pos, i in enumerate(members):
                self.where[i] = (len(self.groups), pos)
            self.groups.append(g)
            off = g.sl.stop
        self.N = off
        # per block as given: (offset in the flat buffers, padded size, size)
        self.layout = np.array([(self.groups[gi].sl.start + pos * self.groups[gi].n ** 2, self.groups[gi].n, size)
                                for (gi, pos), size in zip(self.where, self.sizes, strict=True)], dtype=np.intp)
        self.ntot = float(sum(g.k * g.n for g in self.groups))
        # flat data: F0 (N,), F (m, N); identity
        self.f0 = np.empty(off)
        self.fd = np.empty((m, off))
        self.eye = np.empty(off)
        for g in self.groups:
            self.f0[g.sl] = np.array([padded[i].F0 for i in g.members]).ravel()
            self.fd[:, g.sl] = np.stack([padded[i].F for i in g.members], axis=1).reshape(m, -1)
            self.eye[g.sl] = np.broadcast_to(np.eye(g.n), g.shape1).ravel()
        self.fd_csr = _Csr(self.fd)  # ~6 % dense
        self.fdt_csr = _Csr(self.fd.T)
        self.start_scale = self.eye.copy()  # S0 = init D, Z0 = init D^-1 (diagonal D, see set_start_scale)
        self.start_scale_inv = self.eye.copy()
        self.structure = structure
        dense = np.ones(m, dtype=bool)
        if structure is not None:
            self._check_structure(structure, blocks)
            dense[structure.index] = False
        self.step_data = self._step_data(structure, np.flatnonzero(dense))
        self.f0_norm, self.q_norm = 1.0 + float(np.linalg.norm(self.f0)), 1.0 + float(np.linalg.norm(self.q))

    def _check_structure(self, st: MatrixStructure, blocks: Sequence[LmiBlock]) -> None:
        """ValueError unless the terms reproduce F_j of every structured variable."""
        r, c = st.shape
        nx = len(st.index)
        e = np.zeros((nx, r * c + 1))
        e[np.arange(nx), st.pos[:, 0]] = 1.0
        e[np.arange(nx), st.pos[:, 1]] += 1.0
        ex = e[:, :-1].reshape(nx, c, r).transpose(0, 2, 1)  # E_j as r x c matrices (column-major vec)
        for i, b in enumerate(blocks):
            f = np.zeros((nx,) + b.F0.shape)
            for u, v in st.terms[i]:
                f += u @ ex @ v.T
            f = f + f.transpose(0, 2, 1)
            scale = 1.0 + float(np.abs(b.F[st.index]).max())
            if float(np.abs(f - b.F[st.index]).max()) > 1e-12 * scale:
                raise ValueError(f"MatrixStructure does not reproduce block {i}")

    def _step_data(self, st: MatrixStructure | None, dense: NDArray[np.intp]) -> StepData:
        """The constant data of the compiled iteration (railmpc_core.lmi.ipm_step.StepData), its blocks in the
        order of the flat buffers."""
        order = np.argsort(self.layout[:, 0])
        boff, bn = self.layout[order, 0].copy(), self.layout[order, 1].copy()
        r, c = st.shape if st is not None else (0, 0)
        w = r + c
        cmats, coff, bterms, pbase, n_pairs, at = [], [], [], [], 0, 0
        for i in order:
            _, n, nb = self.layout[i]
            terms = st.terms[i] if st is not None else []
            cb = np.zeros((n, len(terms) * w))  # columns [U_1 V_1 U_2 V_2 ...], padding rows zero
            for s, (u, v) in enumerate(terms):
                cb[:nb, s * w:s * w + r] = u
                cb[:nb, s * w + r:(s + 1) * w] = v
            cmats.append(cb.ravel())
            coff.append(at)
            at += cb.size
            bterms.append(len(terms))
            pbase.append(n_pairs)
            n_pairs += len(terms) ** 2
        gather, rows, cols = self._gather_map(st) if st is not None else (
            np.zeros((0, 0), dtype=np.intp), np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp))
        adjoint, operator = self._sym_csr(boff, bn)
        return StepData(q=self.q, ntot=self.ntot, boff=boff, bn=bn, fd=adjoint, fdt=operator,
                        r=r, c=c, cmat=np.concatenate(cmats) if cmats else np.zeros(0),
                        coff=np.array(coff, dtype=np.intp), bterms=np.array(bterms, dtype=np.intp),
                        pbase=np.array(pbase, dtype=np.intp), n_pairs=n_pairs, gather=gather, rows=rows, cols=cols,
                        dense=dense.astype(np.intp), fdense=np.ascontiguousarray(self.fd[dense]))

    def _sym_csr(self, boff: NDArray[np.intp], bn: NDArray[np.intp]) -> tuple[SymCsr, SymCsr]:
        """F restricted to the lower triangles of the blocks (kernels.SymCsr): the adjoint (m x Np) and the
        operator (Np x m) with the flat positions of each packed entry (low) and of its mirror (up)."""
        low, up = [], []
        for o, n in zip(boff, bn, strict=True):
            a, b = np.tril_indices(int(n))
            low.append(o + a * n + b)
            up.append(o + b * n + a)
        lo, hi = np.concatenate(low).astype(np.intp), np.concatenate(up).astype(np.intp)
        packed = self.fd[:, lo]
        return (_Csr(packed).parts + (lo, hi), _Csr(np.ascontiguousarray(packed.T)).parts + (lo, hi))

    @staticmethod
    def _gather_map(st: MatrixStructure) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        """Schur entry (u, w) of the matrix variables (upper triangle) = sum of the raw products P1 (c c x r r)
        and P2 (c r x r c) at the vec positions of u and w (module docstring): the positions in the raw buffer
        (a zero at its end where a variable has one position only), rows, cols. The raw buffer holds the
        halves the symmetry of the Kronecker sums leaves (railmpc_core.lmi.ipm_step._schur):
        P1[(i, j), (a, b)] = P1[(j, i), (b, a)] and P2[(i, b), (a, j)] = P2[(j, a), (b, i)], kept for i <= j."""
        r, c = st.shape
        nx = len(st.index)
        iu, iw = np.triu_indices(nx)
        keep = st.index[iu] <= st.index[iw]
        iu, iw = iu[keep], iw[keep]
        n1 = c * (c + 1) // 2 * r * r
        zero = n1 + c * (c + 1) // 2 * r * r  # index of a zero at the end of the raw buffer

        def tri(i: NDArray[np.intp], j: NDArray[np.intp]) -> NDArray[np.intp]:  # row (i, j), i <= j, of P1
            out: NDArray[np.intp] = i * c - i * (i - 1) // 2 + j - i
            return out

        def p2(i: NDArray[np.intp], b: NDArray[np.intp], a: NDArray[np.intp], j: NDArray[np.intp]) -> NDArray[np.intp]:
            out: NDArray[np.intp] = n1 + r * r * (i * c - i * (i - 1) // 2) + b * (c - i) * r + (j - i) * r + a
            return out  # i <= j

        idx = []
        for pu in (st.pos[iu, 0], st.pos[iu, 1]):
            for pw in (st.pos[iw, 0], st.pos[iw, 1]):
                i, a = pu // r, pu % r  # row (i, a): X[a, i]
                j, b = pw // r, pw % r  # column of P1: (j, b); of P2: X[b, j] -> (b, j) with b < r, j < c
                missing = (pu < 0) | (pw < 0)
                low = i <= j
                i1 = tri(np.minimum(i, j), np.maximum(i, j)) * r * r + np.where(low, a * r + b, b * r + a)
                i2 = np.where(low, p2(i, b, a, j), p2(j, a, b, i))
                idx += [np.where(missing, zero, i1), np.where(missing, zero, i2)]
        return (np.array(idx, dtype=np.intp), st.index[iu].astype(np.intp), st.index[iw].astype(np.intp))

    def set_start_scale(self, typical: Sequence[Matrix], floor: float = 1e-2) -> None:
        """Start from S0 = init D, Z0 = init D^-1 with D = diag(max(|diag F_b(v_typ)|, floor))^(1/2) per block,
        typical = the blocks at a typical solution: a row scaling of the start (HKM is invariant under
        congruence scaling, so this is the method applied to the Jacobi-scaled problem)."""
        for i, b in enumerate(typical):
            gi, pos = self.where[i]
            g = self.groups[gi]
            d = np.ones(g.n)
            d[:b.shape[0]] = np.sqrt(np.maximum(np.abs(np.diag(b)), floor))
            self.start_scale[g.sl].reshape(g.shape1)[pos] = np.diag(d)
            self.start_scale_inv[g.sl].reshape(g.shape1)[pos] = np.diag(1.0 / d)

    def flat_at(self, v: Vector) -> Vector:
        """F(v) = F0 + sum_i v_i F_i as the flat buffer (block b at self.layout[b] = offset, padded size, size)."""
        out: Vector = self.f0 + self.fdt_csr @ v
        return out

    def set_f0(self, index: int, f0: Matrix) -> None:
        gi, pos = self.where[index]
        g = self.groups[gi]
        n = f0.shape[0]
        view = self.f0[g.sl].reshape(g.shape1)
        view[pos, :n, :n] = f0
        self.f0_norm = 1.0 + float(np.linalg.norm(self.f0))

    # --- the Schur complement ---------------------------------------------------------------------------
    def schur(self, wz: Matrix) -> Matrix:
        """M_ij = <F_i, W F_j Z> (symmetric) from wz = (2, N): W = S^-1 and Z as flat buffers (the compiled
        Schur complement of every iteration: the Kronecker formula for the matrix variable)."""
        return step_schur(self.step_data, np.ascontiguousarray(wz[0]), np.ascontiguousarray(wz[1]))

    def schur_dense(self, wz: Matrix) -> Matrix:
        """The same matrix by the dense formula (for checks)."""
        g_buf = np.empty((self.m, self.N))
        for g in self.groups:
            blk = wz[:, g.sl].reshape((2,) + g.shape1)
            f = self.fd[:, g.sl].reshape((self.m,) + g.shape1)
            g_buf[:, g.sl] = (blk[0] @ f @ blk[1]).reshape(self.m, -1)
        out: Matrix = self.fd @ g_buf.T
        return out

    # --- the solve --------------------------------------------------------------------------------------
    def solve(self, tol: float = 1e-9, max_iter: int = 60, step_fraction: float = STEP_FRACTION,
              time_limit_s: float | None = None, init: float = 3.0, warm: WarmPoint | None = None,
              warm_mu: float = 0.0, log: list[tuple[float, ...]] | None = None, stall_exit: bool = False,
              sign_exit: float = 0.0) -> IpmResult:
        """Solve from S = Z = init I, v = 0, or from `warm` (an earlier iterate). With warm_mu > 0 the result
        carries the first iterate with mu <= warm_mu * mu_0, a well-centred start for a nearby problem.
        log: if given, (mu, pres, dres, gap, step_p, step_d, ...) of every iteration is appended.
        stall_exit: stop with status "stalled" (and the iterate in `warm`, to resume from) when the primal
        residual stops decreasing (STALL_STEPS primal steps in a row below STALL_STEP while the relative
        primal residual is above STALL_PRES, or mu above 10 mu_0): the sign of an infeasible problem.
        sign_exit > 0: stop as soon as the sign of the optimal value is settled: status "positive" when
        dobj > sign_exit with dres < sign_exit (a dual bound), "negative" when pobj < -sign_exit with pres
        below tol (a primal point); for the phase-1 problem of a feasibility test.

        Stops with status "timeout" once time_limit_s (wall clock, checked each iteration) has passed."""
        t_start = time.perf_counter()
        if warm is None:
            it = _Iterate(self, np.zeros(self.m), np.stack([init * self.start_scale, init * self.start_scale_inv]))
        else:
            it = _Iterate(self, warm.v.copy(), np.stack([warm.S, warm.Z]))
        mu0 = math.nan
        captured: WarmPoint | None = None
        status, n_iter = "max_iter", 0
        pr = _Progress(math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)
        while n_iter < max_iter:
            pr = it.progress()
            if n_iter == 0:
                mu0 = pr.mu
            n_iter += 1
            if warm_mu > 0 and captured is None and pr.mu <= warm_mu * mu0:
                captured = it.warm_point()
            sign = pr.sign(tol, sign_exit)
            if sign is not None and it.exact:
                status = sign
                break
            if stall_exit and (it.n_small >= STALL_STEPS and pr.pres > STALL_PRES or pr.mu > 10.0 * mu0):
                status, captured = "stalled", it.warm_point()
                break
            if pr.converged(tol) or sign is not None:  # on the updated rp: recompute it before deciding
                if it.exact:
                    status = "optimal"
                    break
                it.recompute_residuals()
                n_iter -= 1
                continue
            it.exact = False
            if time_limit_s is not None and time.perf_counter() - t_start > time_limit_s:
                status = "timeout"
                break
            if not it.step(pr.mu, step_fraction, first=n_iter == 1):
                status = "numerical_error"
                break
            if log is not None:
                log.append((pr.mu, pr.pres, pr.dres, pr.gap, *(float(x) for x in it.info)))
        return IpmResult(v=it.v, status=status, iterations=n_iter, pobj=pr.pobj, dobj=pr.dobj, pres=pr.pres,
                         dres=pr.dres, warm=captured)


@dataclass(frozen=True)
class _Progress:
    """Where an iterate stands: mu = <S, Z> / sum n_b, objectives q'v and -<F0, Z>, the relative residuals
    |rp| / (1 + |F0|) and |rd| / (1 + |q|), and the relative gap |pobj - dobj| / (1 + |pobj| + |dobj|)."""

    mu: float
    pobj: float
    dobj: float
    pres: float
    dres: float
    gap: float

    def converged(self, tol: float) -> bool:
        return self.gap <= tol and self.pres <= tol and self.dres <= DRES_FACTOR * tol

    def sign(self, tol: float, sign_exit: float) -> str | None:
        """The sign of the optimal value once it is settled (sign_exit > 0): "positive" or "negative"; else None."""
        if sign_exit > 0:
            if self.dobj > sign_exit and self.dres < sign_exit:
                return "positive"
            if self.pobj < -sign_exit and self.pres <= tol:
                return "negative"
        return None


class _Iterate:
    """The iterate (v, S, Z) of one LmiProblem.solve and its residuals; `step` advances it in place by one
    compiled predictor-corrector iteration (railmpc_core.lmi.ipm_step)."""

    def __init__(self, problem: LmiProblem, v: Vector, sz: Matrix) -> None:
        self.p = problem
        self.v, self.sz = v, sz
        self.s, self.z = sz[0], sz[1]
        self.f0n, self.qn = problem.f0_norm, problem.q_norm
        self.recompute_residuals()
        self.n_small = 0  # primal steps below STALL_STEP in a row
        self.steps = np.ones(2)  # the last step lengths (a_p, a_d)
        self.info = np.empty(5)  # of the last step: a_p, a_d, predictor a_p, a_d, sigma

    def recompute_residuals(self) -> None:
        """rp = F(v) - S (between recomputations updated as rp (1 - a_p)) and rd = q - <F, Z>."""
        p = self.p
        self.rp = p.f0 + p.fdt_csr @ self.v - self.s
        self.rd = p.q - p.fd_csr @ self.z
        self.exact = True

    def progress(self) -> _Progress:
        p = self.p
        mu = float(self.s @ self.z) / p.ntot
        pobj = float(p.q @ self.v)
        dobj = -float(p.f0 @ self.z)
        pres = math.sqrt(float(self.rp @ self.rp)) / self.f0n
        dres = math.sqrt(float(self.rd @ self.rd)) / self.qn
        return _Progress(mu, pobj, dobj, pres, dres, abs(pobj - dobj) / (1.0 + abs(pobj) + abs(dobj)))

    def warm_point(self) -> WarmPoint:
        return WarmPoint(self.v.copy(), self.s.copy(), self.z.copy())

    def step(self, mu: float, step_fraction: float, first: bool) -> bool:
        """One predictor-corrector iteration (v, S, Z and the residuals updated, `info` filled); False when a
        factorisation failed (the iterate unchanged) or v is no longer finite."""
        code = run_step(self.p.step_data, self.v, self.s, self.z, self.rp, self.rd, mu, step_fraction, first,
                        self.steps, self.info)
        if code != STEP_OK:
            return False
        self.steps[:] = self.info[:2]
        self.n_small = self.n_small + 1 if self.info[0] < STALL_STEP else 0
        return True


def solve_lmi(q: Vector, blocks: Sequence[LmiBlock], tol: float = 1e-9, max_iter: int = 60,
              step_fraction: float = STEP_FRACTION, time_limit_s: float | None = None, init: float = 3.0) -> IpmResult:
    """Solve (P)/(D) to relative gap and residuals <= tol; see the module docstring.

    Stops with status "timeout" once time_limit_s (wall clock, checked each iteration) has passed.
    """
    return LmiProblem(q, blocks).solve(tol, max_iter, step_fraction, time_limit_s, init)
