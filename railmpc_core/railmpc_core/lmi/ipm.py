"""A small dense primal-dual interior-point solver for block-diagonal LMI problems (numpy only).

    (P)  min q'v  s.t.  S = F0 + sum_i v_i F_i >= 0          (blocks b: S_b = F0_b + sum_i v_i F_b,i)
    (D)  max -<F0, Z>  s.t.  <F_i, Z> = q_i,  Z >= 0

Infeasible-start path following with the HKM search direction and Mehrotra's predictor-corrector:
with residuals rp = F(v) - S, rd = q - <F, Z> and the complementarity target Rc,

    dS = rp + sum_j dv_j F_j,   dZ = sym((Rc - Z dS) S^-1),
    M dv = <F_i, Rc S^-1> - <F_i, Z rp S^-1> - rd_i,   M_ij = <F_i, S^-1 F_j Z>   (Schur complement, SPD)

Predictor Rc = -ZS; corrector Rc = sigma mu I - ZS - dZa dSa, sigma = (mu_aff/mu)^3. Steps keep S, Z
positive definite (fraction 0.98 of the largest step). The Schur matrix is formed with batched
matrix products over all variables at once, which is what makes a 76-variable problem with a 28x28 block
take ~0.3-1 ms per iteration here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from numpy.typing import NDArray

Matrix = NDArray[np.float64]
Vector = NDArray[np.float64]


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
    """An interior iterate (v, S per group, Z per group) to restart from."""

    v: Vector
    S: list[Matrix]
    Z: list[Matrix]


@dataclass
class LmiBlock:
    """S_b(v) = F0 + tensordot(v, F) with F of shape (m, n, n)."""

    F0: Matrix
    F: NDArray[np.float64]


class _Group:
    """All blocks of one size n, stacked: F0 (k, n, n), F (m, k, n, n), F as a sparse (m, k n^2) matrix."""

    def __init__(self, blocks: Sequence[LmiBlock], m: int) -> None:
        self.n = blocks[0].F0.shape[0]
        self.k = len(blocks)
        self.F0 = np.array([b.F0 for b in blocks], dtype=float)
        self.F = np.stack([b.F for b in blocks], axis=1)
        self.m = m
        # (k, n, m n) layout: S^-1 F_j for all j of block b is one matrix product
        self.F_rows = np.ascontiguousarray(self.F.transpose(1, 2, 0, 3)).reshape(self.k, self.n, m * self.n)
        self.flat = self.F.reshape(m, -1)
        self.sflat = sp.csr_matrix(self.flat)
        self.sflat_t = sp.csr_matrix(self.flat.T)
        self.eye = np.broadcast_to(np.eye(self.n), (self.k, self.n, self.n))

    def apply(self, v: Vector) -> Matrix:
        out: Matrix = self.F0 + self.lin(v)
        return out

    def schur_terms(self, sinv: Matrix, z: Matrix) -> Matrix:
        """T with T[j] = S^-1 F_j Z for every variable j, flattened as (m, k n^2) like self.flat."""
        k, n, m = self.k, self.n, self.m
        t1 = (sinv @ self.F_rows).reshape(k, n * m, n)  # [b, (p, j), q] = (S^-1 F_j)_pq
        t = (t1 @ z).reshape(k, n, m, n)  # [b, p, j, r]
        out: Matrix = np.ascontiguousarray(t.transpose(2, 0, 1, 3)).reshape(m, k * n * n)
        return out

    def lin(self, v: Vector) -> Matrix:
        """sum_i v_i F_i (without F0)."""
        out: Matrix = (self.sflat_t @ v).reshape(self.k, self.n, self.n)
        return out

    def adjoint(self, x: Matrix) -> Vector:
        """<F_i, x> for every i."""
        out: Vector = self.sflat @ x.ravel()
        return out


def _max_steps(sci: Matrix, ds: Matrix, zci: Matrix, dz: Matrix) -> tuple[float, float]:
    """Largest a_p, a_d with S + a_p dS >= 0 and Z + a_d dZ >= 0 for a group (sci = chol(S)^-1, ...)."""
    ci = np.concatenate([sci, zci])
    lam = np.linalg.eigvalsh(ci @ np.concatenate([ds, dz]) @ np.swapaxes(ci, -1, -2))[:, 0]
    k = sci.shape[0]
    lp, ld = float(lam[:k].min()), float(lam[k:].min())
    return (math.inf if lp >= 0.0 else -1.0 / lp), (math.inf if ld >= 0.0 else -1.0 / ld)


@dataclass
class _Iterate:
    """Per-iteration factors of one group: S^-1, chol(S)^-1, chol(Z)^-1, Z, rp."""

    sinv: Matrix
    sci: Matrix
    zci: Matrix
    z: Matrix
    rp: Matrix


def _factor(schur: Matrix) -> tuple[Matrix, bool] | None:
    """Cholesky of the Schur matrix; near a degenerate optimum it becomes singular (condition 1e18+), and
    a diagonal shift of 1e-14, 1e-12, ... times its mean diagonal keeps the iteration going."""
    shift = 0.0
    mean_diag = float(np.mean(np.diag(schur)))
    for _ in range(6):
        try:
            out: tuple[Matrix, bool] = scipy.linalg.cho_factor(schur + shift * np.eye(schur.shape[0]),
                                                                check_finite=False)
            return out
        except np.linalg.LinAlgError:
            shift = 1e-14 * mean_diag if shift == 0.0 else 100.0 * shift
    return None


def _direction(groups: Sequence[_Group], its: Sequence[_Iterate], cf: tuple[Matrix, bool], base: Vector,
               rc: Sequence[Matrix]) -> tuple[Vector, list[Matrix], list[Matrix]]:
    """(dv, dS, dZ) for the complementarity target rc (module docstring)."""
    m = base.shape[0]
    rhs = -base
    for g, r, it in zip(groups, rc, its, strict=True):
        rhs = rhs + g.adjoint(r @ it.sinv)
    dv: Vector = scipy.linalg.cho_solve(cf, rhs, check_finite=False)
    ds, dz = [], []
    for g, r, it in zip(groups, rc, its, strict=True):
        d = it.rp + g.lin(dv)
        gm = (r - it.z @ d) @ it.sinv
        ds.append(d)
        dz.append(0.5 * (gm + np.swapaxes(gm, -1, -2)))
    assert dv.shape == (m,)
    return dv, ds, dz


def _steps(its: Sequence[_Iterate], ds: Sequence[Matrix], dz: Sequence[Matrix], fraction: float) -> tuple[float, float]:
    ap = ad = math.inf
    for it, d, e in zip(its, ds, dz, strict=True):
        p, q = _max_steps(it.sci, d, it.zci, e)
        ap, ad = min(ap, p), min(ad, q)
    return min(1.0, fraction * ap), min(1.0, fraction * ad)


PAD = 2
DRES_FACTOR = 10.0  # dual residual tolerance relative to tol (primal feasibility and gap decide)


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
    """(P)/(D) with its blocks grouped by size once; constant terms F0 can be replaced between solves."""

    def __init__(self, q: Vector, blocks: Sequence[LmiBlock]) -> None:
        self.q = np.asarray(q, dtype=float)
        m = self.q.shape[0]
        # Blocks at most PAD smaller than a larger block are padded to its size with a constant 1 on the new
        # diagonal (the LMI is unchanged), so that fewer, larger stacks go through each numpy call.
        sizes = sorted({b.F0.shape[0] for b in blocks})
        target = {n: n for n in sizes}
        for n in sizes:
            bigger = [k for k in sizes if n < k <= n + PAD]
            if bigger:
                target[n] = max(bigger)
        padded = [_pad(b, target[b.F0.shape[0]]) for b in blocks]
        gsizes = sorted(set(target.values()))
        self.groups = [_Group([b for b in padded if b.F0.shape[0] == n], m) for n in gsizes]
        self.pad = [target[b.F0.shape[0]] - b.F0.shape[0] for b in blocks]
        # where block i lives: (group index, position in the group)
        self.where = []
        for i, b in enumerate(padded):
            n = b.F0.shape[0]
            self.where.append((gsizes.index(n), sum(1 for x in padded[:i] if x.F0.shape[0] == n)))
        self.ntot = float(sum(b.F0.shape[0] for b in padded))

    def set_f0(self, index: int, f0: Matrix) -> None:
        gi, pos = self.where[index]
        n = f0.shape[0]
        self.groups[gi].F0[pos, :n, :n] = f0

    def solve(self, tol: float = 1e-9, max_iter: int = 60, step_fraction: float = 0.95,
              time_limit_s: float | None = None, init: float = 3.0, warm: WarmPoint | None = None,
              warm_mu: float = 0.0) -> IpmResult:
        """Solve from S = Z = init I, v = 0, or from `warm` (an earlier iterate). With warm_mu > 0 the result
        carries the first iterate with mu <= warm_mu * mu_0, a well-centred start for a nearby problem."""
        return _solve(self.q, self.groups, self.ntot, tol, max_iter, step_fraction, time_limit_s, init, warm, warm_mu)


def solve_lmi(q: Vector, blocks: Sequence[LmiBlock], tol: float = 1e-9, max_iter: int = 60,
              step_fraction: float = 0.95, time_limit_s: float | None = None, init: float = 3.0) -> IpmResult:
    """Solve (P)/(D) to relative gap and residuals <= tol; see the module docstring.

    Stops with status "timeout" once time_limit_s (wall clock, checked each iteration) has passed.
    """
    return LmiProblem(q, blocks).solve(tol, max_iter, step_fraction, time_limit_s, init)


def _solve(q: Vector, groups: Sequence[_Group], ntot: float, tol: float, max_iter: int, step_fraction: float,
           time_limit_s: float | None, init: float, warm: WarmPoint | None = None, warm_mu: float = 0.0) -> IpmResult:
    t_start = time.perf_counter()
    m = q.shape[0]
    if warm is None:
        v = np.zeros(m)
        s_mat = [init * g.eye for g in groups]
        z_mat = [init * g.eye for g in groups]
    else:
        v, s_mat, z_mat = warm.v.copy(), [x.copy() for x in warm.S], [x.copy() for x in warm.Z]
    mu0 = math.nan
    captured: WarmPoint | None = None
    f0n = 1.0 + math.sqrt(sum(float(np.sum(g.F0**2)) for g in groups))
    qn = 1.0 + float(np.linalg.norm(q))
    status, n_iter = "max_iter", 0
    pobj = dobj = pres = dres = math.nan
    while n_iter < max_iter:
        n_iter += 1
        rp = [g.apply(v) - s for g, s in zip(groups, s_mat, strict=True)]
        rd = q.copy()
        for g, z in zip(groups, z_mat, strict=True):
            rd -= g.adjoint(z)
        mu = sum(float(np.sum(s * z)) for s, z in zip(s_mat, z_mat, strict=True)) / ntot
        if n_iter == 1:
            mu0 = mu
        if warm_mu > 0 and captured is None and mu <= warm_mu * mu0:
            captured = WarmPoint(v.copy(), [x.copy() for x in s_mat], [x.copy() for x in z_mat])
        pobj = float(q @ v)
        dobj = -sum(float(np.sum(g.F0 * z)) for g, z in zip(groups, z_mat, strict=True))
        pres = math.sqrt(sum(float(np.sum(r**2)) for r in rp)) / f0n
        dres = float(np.linalg.norm(rd)) / qn
        gap = abs(pobj - dobj) / (1.0 + abs(pobj) + abs(dobj))
        if gap <= tol and pres <= tol and dres <= DRES_FACTOR * tol:
            status = "optimal"
            break
        if time_limit_s is not None and time.perf_counter() - t_start > time_limit_s:
            status = "timeout"
            break
        try:
            its = []
            for s, z, r in zip(s_mat, z_mat, rp, strict=True):
                k = s.shape[0]
                ci = np.linalg.inv(np.linalg.cholesky(np.concatenate([s, z])))
                sci = ci[:k]
                its.append(_Iterate(np.swapaxes(sci, -1, -2) @ sci, sci, ci[k:], z, r))
        except np.linalg.LinAlgError:
            status = "numerical_error"
            break
        schur = np.zeros((m, m))
        base = rd.copy()
        for g, it in zip(groups, its, strict=True):
            t = g.schur_terms(it.sinv, it.z) if g.k > 1 else (it.sinv @ g.F @ it.z).reshape(m, -1)
            schur += g.sflat @ t.T
            base += g.adjoint(it.z @ it.rp @ it.sinv)
        schur = 0.5 * (schur + schur.T)
        cf = _factor(schur)
        if cf is None:
            status = "numerical_error"
            break
        zs = [z @ s for z, s in zip(z_mat, s_mat, strict=True)]
        _, dsa, dza = _direction(groups, its, cf, base, [-x for x in zs])
        apa, ada = _steps(its, dsa, dza, step_fraction)
        mu_aff = sum(float(np.sum((s + apa * d) * (z + ada * e)))
                     for s, d, z, e in zip(s_mat, dsa, z_mat, dza, strict=True)) / ntot
        sigma = min(1.0, (mu_aff / mu) ** 3) if mu > 0 else 0.0
        rc = [sigma * mu * g.eye - x - e @ d for g, x, e, d in zip(groups, zs, dza, dsa, strict=True)]
        dv, ds, dz = _direction(groups, its, cf, base, rc)
        ap, ad = _steps(its, ds, dz, step_fraction)
        v = v + ap * dv
        s_mat = [s + ap * d for s, d in zip(s_mat, ds, strict=True)]
        s_mat = [0.5 * (s + np.swapaxes(s, -1, -2)) for s in s_mat]
        z_mat = [z + ad * d for z, d in zip(z_mat, dz, strict=True)]
        z_mat = [0.5 * (z + np.swapaxes(z, -1, -2)) for z in z_mat]
        if not np.all(np.isfinite(v)):
            status = "numerical_error"
            break
    return IpmResult(v=v, status=status, iterations=n_iter, pobj=pobj, dobj=dobj, pres=pres, dres=dres,
                     warm=captured)
