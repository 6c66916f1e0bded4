"""One iteration of the interior-point method of railmpc_core.lmi.ipm in one compiled call (numba).

`StepData` holds a problem's constant data laid out for the compiled code (each block at its offset in the
flat buffers, the CSR forms of the operator and its adjoint, the Kronecker structure of the matrix variable);
`ipm_step` takes an iterate (v, S, Z, rp, rd) from the Schur complement to the step, in place:

1. per block, S_b = L L', Z_b = K K' (Cholesky), the inverse factors L^-1, K^-1 and W_b = S_b^-1;
2. the Schur matrix M_ij = <F_i, W F_j Z> (the Kronecker formula of ipm's module docstring for the matrix
   variable, the dense formula for the other variables) and its Cholesky factor (diagonal shift 1e-14, 1e-12,
   ... times the mean diagonal when it fails: M is nearly singular at a degenerate optimum);
3. Mehrotra's predictor and corrector (two solves of M dv = b, each with one step of iterative refinement);
4. the step lengths: the fraction of the largest step keeping S and Z positive definite, from the smallest
   eigenvalue of L^-1 dS L^-T (Householder tridiagonalisation, Sturm bisection), at most 1. A step is 1
   whenever lambda_min >= -fraction, so a block is tested first by one Cholesky factor of dS - lam S (lam: the
   smallest eigenvalue found so far, at first -fraction; positive definite iff lambda_min > lam), and only
   transformed, reduced and bisected when that fails; bisection stops at 1e-10 relative (the step fraction leaves 5 %);
5. the step: v += a_p dv, S += a_p dS, Z += a_d dZ, rp *= 1 - a_p, rd = q - <F, Z>.

Steps 1-2 depend on the iterate only, not on the state, so they are a function of their own (`prepare`) and
`direction_step` does 3-5 from its output: the in-loop solver (railmpc_core.lmi.inloop) prepares the next
sample's first iteration after the current sample's command, as the preparation phase of a real-time
iteration. The arithmetic is ipm's, so the iterates are its own to round-off; what is gone is the ~20 numpy calls per
iteration and their temporaries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.lmi.kernels import (
    SymCsr,
    _cholesky,
    _lower_inverse,
    _smallest_eig_below,
    _solve_lower,
    _tridiagonal,
    scaled_certificate,
    sym_adjoint,
    sym_operator,
)

_jit = numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
Index = NDArray[np.intp]

STEP_OK, STEP_FACTOR_FAILED, STEP_NOT_FINITE = 0, 1, 2
TRACK_ACCEPTED, TRACK_OPTIMAL, TRACK_BUDGET, TRACK_FAILED = 0, 1, 2, 3
DRES_FACTOR = 10.0  # dual residual tolerance relative to tol (primal feasibility and gap decide)


@dataclass
class StepData:
    """A problem's constant data for `ipm_step` (built by railmpc_core.lmi.ipm.LmiProblem).

    Blocks b at [boff[b], boff[b] + bn[b]^2) of the flat buffers (row-major). fd: F stored once per symmetric
    pair of entries (kernels.SymCsr, m x Np: the adjoint <F_i, .>), fdt: its transpose (the operator
    v -> sum v_i F_i). Matrix variable X (r x c): block b depends
    on it through C_b = cmat[coff[b]:...] (bn[b] x bterms[b] (r + c), columns [U_1 V_1 U_2 V_2 ...]), its term
    pairs are rows pbase[b] + s T + u of the pair buffers, and the Schur entries gather from the raw products
    by (gather, rows, cols). dense: the other variables, fdense their rows of F (nd x N)."""

    q: Vector
    ntot: float
    boff: Index
    bn: Index
    fd: SymCsr
    fdt: SymCsr
    r: int
    c: int
    cmat: Vector
    coff: Index
    bterms: Index
    pbase: Index
    n_pairs: int
    gather: Index
    rows: Index
    cols: Index
    dense: Index
    fdense: Matrix


@_jit
def _block(x: Vector, off: int, n: int) -> Matrix:  # pragma: no cover - compiled
    return x[off:off + n * n].reshape((n, n))


@_jit
def _triple(a: Vector, b: Vector, w: Vector, boff: Index, bn: Index, out: Vector) -> None:  # pragma: no cover
    """out_b = a_b b_b w_b for every block of the flat buffers."""
    for i in range(boff.shape[0]):
        o, n = boff[i], bn[i]
        _block(out, o, n)[:, :] = _block(a, o, n) @ _block(b, o, n) @ _block(w, o, n)


@_jit
def inverse_factors(s: Vector, z: Vector, boff: Index, bn: Index, cs: Vector, cz: Vector,
                    w: Vector) -> bool:  # pragma: no cover - compiled
    """cs_b = chol(S_b)^-1, cz_b = chol(Z_b)^-1, w_b = cs_b'cs_b = S_b^-1; False when a block is not PD."""
    for i in range(boff.shape[0]):
        o, n = boff[i], bn[i]
        lo = np.empty((n, n))
        if not _cholesky(_block(s, o, n), lo):
            return False
        ls = _block(cs, o, n)
        _lower_inverse(lo, ls)
        if not _cholesky(_block(z, o, n), lo):
            return False
        _lower_inverse(lo, _block(cz, o, n))
        _block(w, o, n)[:, :] = ls.T @ ls
    return True


@_jit
def _any_nonzero(x: Vector, o: int, n: int) -> bool:  # pragma: no cover - compiled
    """Whether x[o:o + n] has a nonzero entry."""
    for i in range(o, o + n):
        if x[i] != 0.0:
            return True
    return False


@_jit
def _schur(w: Vector, z: Vector, boff: Index, bn: Index, fd: SymCsr, r: int, c: int,
           cmat: Vector, coff: Index, bterms: Index, pbase: Index, n_pairs: int, gather: Index, rows: Index,
           cols: Index, dense: Index, fdense: Matrix, m: int) -> Matrix:  # pragma: no cover - compiled
    """M_ij = <F_i, W F_j Z>, symmetric (module docstring of railmpc_core.lmi.ipm for the Kronecker formula)."""
    out = np.zeros((m, m))
    width = r + c
    # P1 = A1'B1 with the rows (a, b) of A1' for a <= b only, P2 = A2'B2 by row blocks i against the column
    # blocks j >= i (B2' stored by column block): the other halves repeat these (LmiProblem._gather_map)
    n1, n2 = c * (c + 1) // 2, 2 * n_pairs
    a1t, b1 = np.empty((n1, n2)), np.empty((n2, r * r))
    a2t, b2t = np.empty((c * r, n2)), np.empty((c * r, n2))
    for i in range(boff.shape[0]):
        o, n, nt = boff[i], bn[i], bterms[i]
        cb = cmat[coff[i]:coff[i] + n * nt * width].reshape((n, nt * width))
        cbt = np.ascontiguousarray(cb.T)
        for t in range(2):
            x = _block(w, o, n) if t == 0 else _block(z, o, n)
            full = cbt @ (x @ cb)
            for s in range(nt):
                for u in range(nt):
                    p = pbase[i] + s * nt + u
                    sub = full[s * width:(s + 1) * width, u * width:(u + 1) * width]
                    # P1 = sum vec(VV of the other) vec(UU)', P2 = sum vec(VU of the other) vec(UV)'
                    for a in range(r):
                        for b in range(r):
                            b1[t * n_pairs + p, a * r + b] = sub[a, b]
                        for b in range(c):
                            b2t[b * r + a, t * n_pairs + p] = sub[a, r + b]
                    row = 0
                    for a in range(c):
                        for b in range(a, c):
                            a1t[row, (1 - t) * n_pairs + p] = sub[r + a, r + b]
                            row += 1
                        for b in range(r):
                            a2t[a * r + b, (1 - t) * n_pairs + p] = sub[r + a, b]
    size1 = n1 * r * r
    raw = np.zeros(2 * size1 + 1)
    raw[:size1] = (a1t @ b1).ravel()
    at = size1
    for i in range(c):
        blk = a2t[i * r:(i + 1) * r] @ b2t[i * r:].T
        raw[at:at + blk.size] = blk.ravel()
        at += blk.size
    for i in range(rows.shape[0]):
        acc = 0.0
        for j in range(gather.shape[0]):
            acc += raw[gather[j, i]]
        out[rows[i], cols[i]] = acc
    g = np.empty(w.shape[0])
    col = np.empty(m)
    for jj in range(dense.shape[0]):
        fj = fdense[jj]
        for i in range(boff.shape[0]):
            o, n = boff[i], bn[i]
            if _any_nonzero(fj, o, n * n):
                _block(g, o, n)[:, :] = _block(w, o, n) @ _block(fj, o, n) @ _block(z, o, n)
            else:  # a block the variable does not enter (ah: the constraint blocks)
                g[o:o + n * n] = 0.0
        sym_adjoint(fd, g, col)
        jd = dense[jj]
        out[:, jd] = col
        out[jd, :] = col
    for i in range(m):
        for j in range(i + 1, m):
            out[j, i] = out[i, j]
    return out


@_jit
def _solve_refined(lo: Matrix, mat: Matrix, b: Vector) -> Vector:  # pragma: no cover - compiled
    """M x = b with one step of iterative refinement (M nearly singular at the degenerate optimum)."""
    x = _solve_lower(lo, b)
    return x + _solve_lower(lo, b - mat @ x)


@_jit
def _factor_schur(mat: Matrix, lo: Matrix) -> bool:  # pragma: no cover - compiled
    """Cholesky factor of M into lo, shifting the diagonal by 1e-14, 1e-12, ... its mean when it fails."""
    if _cholesky(mat, lo):
        return True
    m = mat.shape[0]
    shift = 1e-14 * np.mean(np.diag(mat))
    for _ in range(5):
        shifted = mat.copy()
        for i in range(m):
            shifted[i, i] += shift
        if _cholesky(shifted, lo):
            return True
        shift *= 100.0
    return False


@_jit
def step_length(x: Vector, ci: Vector, d: Vector, boff: Index, bn: Index, fraction: float) -> float:  # pragma: no cover
    """min(1, fraction / -lambda_min) over the blocks, lambda_min of ci_b d_b ci_b' with ci_b = chol(x_b)^-1 (1 when
    >= -fraction). lambda_min > lam iff d_b - lam x_b is positive definite, so each block is tested by one
    Cholesky factor of that (lam: the smallest eigenvalue found so far, at first -fraction), and only a block
    that fails is transformed, reduced and bisected."""
    lam = -fraction
    for i in range(boff.shape[0]):
        o, n = boff[i], bn[i]
        xb, db = _block(x, o, n), _block(d, o, n)
        shifted = db - lam * xb
        if _cholesky(shifted, np.empty((n, n))):  # lambda_min > lam: this block does not shorten the step
            continue
        cb = _block(ci, o, n)
        mb = cb @ np.ascontiguousarray(db) @ cb.T
        mb = 0.5 * (mb + mb.T)
        diag, off = np.empty(n), np.empty(max(n - 1, 1))
        _tridiagonal(mb, diag, off)
        lam = _smallest_eig_below(diag, off, lam, 1e-10)
    return min(1.0, fraction / -lam)


@_jit
def _sym_part(e: Vector, boff: Index, bn: Index, out: Vector, scale: float) -> None:  # pragma: no cover
    """out_b += scale (e_b + e_b')."""
    for i in range(boff.shape[0]):
        o, n = boff[i], bn[i]
        eb, ob = _block(e, o, n), _block(out, o, n)
        for a in range(n):
            for b in range(n):
                ob[a, b] += scale * (eb[a, b] + eb[b, a])


@_jit
def prepare(s: Vector, z: Vector, boff: Index, bn: Index, fd: SymCsr, r: int, c: int,
            cmat: Vector, coff: Index, bterms: Index, pbase: Index, n_pairs: int, gather: Index, rows: Index,
            cols: Index, dense: Index, fdense: Matrix, cs: Vector, cz: Vector, w: Vector, mat: Matrix,
            lo: Matrix) -> int:  # pragma: no cover - compiled
    """Steps 1-2 of the module docstring, which depend on the iterate (S, Z) only, not on the state: cs, cz, w
    (inverse_factors), the Schur matrix mat and its Cholesky factor lo, in place. STEP_OK, or STEP_FACTOR_FAILED
    (S, Z or M not positive definite)."""
    if not inverse_factors(s, z, boff, bn, cs, cz, w):
        return STEP_FACTOR_FAILED
    mat[:, :] = _schur(w, z, boff, bn, fd, r, c, cmat, coff, bterms, pbase, n_pairs, gather, rows, cols, dense,
                       fdense, mat.shape[0])
    return STEP_OK if _factor_schur(mat, lo) else STEP_FACTOR_FAILED


@_jit
def direction_step(v: Vector, s: Vector, z: Vector, rp: Vector, rd: Vector, mu: float, fraction: float,
                   first: bool, prev: Vector, info: Vector, q: Vector, ntot: float, boff: Index, bn: Index,
                   fd: SymCsr, fdt: SymCsr, cs: Vector, cz: Vector,
                   w: Vector, mat: Matrix, lo: Matrix) -> int:  # pragma: no cover - compiled
    """Steps 3-5 of the module docstring in place, from the factors `prepare` left for this (S, Z). prev: the
    last step lengths (a_p, a_d), used for the predictor's mu_aff unless `first`; info <- (a_p, a_d, predictor
    a_p, predictor a_d, sigma). Returns STEP_OK or STEP_NOT_FINITE."""
    nbuf, m = s.shape[0], v.shape[0]
    tmp, zrw, adj = np.empty(nbuf), np.empty(m), np.empty(m)
    ds, dz = np.empty(nbuf), np.empty(nbuf)
    # predictor: Rc = -ZS, Rc W = -Z: M dv = -q - <F, Z rp W>
    _triple(z, rp, w, boff, bn, tmp)
    sym_adjoint(fd, tmp, zrw)
    dv = _solve_refined(lo, mat, -q - zrw)
    sym_operator(fdt, dv, ds)
    ds += rp
    _triple(z, ds, w, boff, bn, tmp)
    dz[:] = -z
    _sym_part(tmp, boff, bn, dz, -0.5)
    if first:
        apa, ada = step_length(s, cs, ds, boff, bn, fraction), step_length(z, cz, dz, boff, bn, fraction)
    else:  # the last step lengths: saves the eigenvalues of one direction (same median iteration count)
        apa, ada = prev[0], prev[1]
    mu_aff = max(0.0, float(np.dot(s + apa * ds, z + ada * dz))) / ntot  # < 0 when the last steps overshoot
    sigma = min(1.0, (mu_aff / mu) ** 3) if mu > 0 else 0.0
    # corrector: Rc W = sigma mu W - Z - dZa dSa W
    e = np.empty(nbuf)
    _triple(dz, ds, w, boff, bn, e)
    smw = sigma * mu * w - z
    sym_adjoint(fd, smw - e, adj)
    dv = _solve_refined(lo, mat, adj - rd - zrw)
    sym_operator(fdt, dv, ds)
    ds += rp
    _triple(z, ds, w, boff, bn, tmp)
    e += tmp
    dz[:] = smw
    _sym_part(e, boff, bn, dz, -0.5)
    ap, ad = step_length(s, cs, ds, boff, bn, fraction), step_length(z, cz, dz, boff, bn, fraction)
    info[0], info[1], info[2], info[3], info[4] = ap, ad, apa, ada, sigma
    v += ap * dv
    s += ap * ds
    z += ad * dz
    rp *= 1.0 - ap  # exact: dS = rp + A(dv) is formed explicitly
    sym_adjoint(fd, z, adj)
    rd[:] = q - adj  # A*(dZ) = rd holds only as well as M dv = b is solved
    return STEP_OK if math.isfinite(float(np.dot(v, v))) else STEP_NOT_FINITE


@_jit
def ipm_step(v: Vector, s: Vector, z: Vector, rp: Vector, rd: Vector, mu: float, fraction: float, first: bool,
             prev: Vector, info: Vector, q: Vector, ntot: float, boff: Index, bn: Index,
             fd: SymCsr, fdt: SymCsr, r: int, c: int, cmat: Vector,
             coff: Index, bterms: Index, pbase: Index, n_pairs: int, gather: Index, rows: Index, cols: Index,
             dense: Index, fdense: Matrix) -> int:  # pragma: no cover - compiled
    """One predictor-corrector iteration in place (module docstring): `prepare`, then `direction_step`."""
    nbuf, m = s.shape[0], v.shape[0]
    cs, cz, w = np.empty(nbuf), np.empty(nbuf), np.empty(nbuf)
    mat, lo = np.empty((m, m)), np.empty((m, m))
    code = prepare(s, z, boff, bn, fd, r, c, cmat, coff, bterms, pbase, n_pairs, gather, rows, cols, dense, fdense,
                   cs, cz, w, mat, lo)
    if code != STEP_OK:
        return code
    return direction_step(v, s, z, rp, rd, mu, fraction, first, prev, info, q, ntot, boff, bn, fd, fdt, cs, cz, w,
                          mat, lo)


@_jit
def _residuals(v: Vector, s: Vector, z: Vector, rp: Vector, rd: Vector, f0: Vector, q: Vector,
               fd: SymCsr, fdt: SymCsr, flat: Vector,
               adj: Vector) -> None:  # pragma: no cover - compiled
    """rp = F(v) - S, rd = q - <F, Z>; flat <- F(v) (adj: a work buffer): the two parts below."""
    prepare_residuals(v, z, q, fd, fdt, flat, rd, adj)
    residuals_at_state(flat, f0, s, flat, rp)


@_jit
def prepare_residuals(v: Vector, z: Vector, q: Vector, fd: SymCsr,
                      fdt: SymCsr, fv: Vector, rd: Vector,
                      adj: Vector) -> None:  # pragma: no cover - compiled
    """The state-independent part of the residuals at (v, Z): fv = sum v_i F_i (F(v) without f0, which holds the
    state) and rd = q - <F, Z> (exact; adj: a work buffer)."""
    sym_operator(fdt, v, fv)
    sym_adjoint(fd, z, adj)
    rd[:] = q - adj


@_jit
def residuals_at_state(fv: Vector, f0: Vector, s: Vector, flat: Vector, rp: Vector) -> None:  # pragma: no cover
    """The rest at the state whose f0 is given: flat = F(v) = fv + f0, rp = flat - S (flat may be fv itself)."""
    flat[:] = fv + f0
    rp[:] = flat - s


@_jit
def at_state(x: Vector, xi_scale: Vector, xpos: Index, f0: Vector, prepared: bool, fv: Vector, s: Vector,
             flat: Vector, rp: Vector, xi: Vector) -> float:  # pragma: no cover - compiled
    """Begin a sample at the state x (SI): xi = x * xi_scale (the scaled state of (17h)) into xi and into f0 at
    xpos (row 0 and column 0 of (17h), the only entries of F0 that depend on the state); when the iterate is
    prepared, the residuals from their state-independent part fv (residuals_at_state). Returns 1 + |f0|."""
    n = x.shape[0]
    for i in range(n):
        xi[i] = x[i] * xi_scale[i]
        f0[xpos[i]] = xi[i]
        f0[xpos[n + i]] = xi[i]
    if prepared:
        residuals_at_state(fv, f0, s, flat, rp)
    return 1.0 + math.sqrt(float(np.dot(f0, f0)))


@_jit
def track(v: Vector, s: Vector, z: Vector, rp: Vector, rd: Vector, flat: Vector, prev: Vector, info: Vector,
          state: Index,
          best: Vector, vbest: Vector, budget: int, tol: float, fraction: float, gap_tol: float, f0: Vector,
          f0n: float, qn: float, layout: Index, nx: int, om: float, xi: Vector, cert_tol: float, bound_f0: Vector,
          cs: Vector,
          cz: Vector, w: Vector, mat: Matrix, lo: Matrix, q: Vector,
          ntot: float, boff: Index, bn: Index, fd: SymCsr, fdt: SymCsr,
          r: int, c: int, cmat: Vector, coff: Index, bterms: Index, pbase: Index, n_pairs: int, gather: Index,
          rows: Index, cols: Index, dense: Index, fdense: Matrix) -> int:  # pragma: no cover - compiled
    """IPM iterations (ipm_step) until iteration `budget`, certifying every iterate at the state by scaling
    (kernels.scaled_certificate on F(v) = f0 + sum v_i F_i, xi the scaled state): stops when a certified
    iterate is within gap_tol of the dual bound (t ah / bound - 1 <= gap_tol, bound = -<f0 + bound_f0, Z>: the
    dual objective of the problem whose F0 is f0 + bound_f0, the one the certificate checks), when the
    iterate is optimal to tol (the residuals recomputed first), or when a step fails.

    state = (iterations so far, residuals exact (1: rp, rd and flat = F(v) + f0 at the current v), updated (0)
    or not yet computed (-1), the last iteration
    certified (-1: none), whether (cs, cz, w, mat, lo) hold `prepare`'s factors of the current (S, Z) (1) or
    not (0)); a call continues where the last stopped (so a caller can check a clock between calls). An
    iteration uses the prepared factors when state[3] = 1 (the real-time iteration's preparation, done before
    the state was known: railmpc_core.lmi.inloop), else prepares them itself; an iteration leaves state[3] = 0.
    best <- (t, ah, gap, found, t_max) of the newest certified iterate, vbest <- that iterate. Returns
    TRACK_ACCEPTED, TRACK_OPTIMAL, TRACK_BUDGET or TRACK_FAILED."""
    adj = np.empty(v.shape[0])
    a17 = layout[0, 0] + layout[0, 1] + 1  # (17h)[1, 1] = ah
    status = TRACK_BUDGET
    flat_at = state[0] if state[1] == 1 else -1  # the iteration whose F(v) flat holds
    if state[1] < 0:
        _residuals(v, s, z, rp, rd, f0, q, fd, fdt, flat, adj)
        state[1], flat_at = 1, state[0]
    while True:
        dobj = -float(np.dot(f0, z))
        bound = dobj - float(np.dot(bound_f0, z))
        if state[0] > state[2]:
            state[2] = state[0]
            if flat_at != state[0]:
                sym_operator(fdt, v, flat)
                flat += f0
                flat_at = state[0]
            t, t_max = scaled_certificate(flat, layout, nx, om, xi, cert_tol)
            if math.isfinite(t) and t > 0.0:
                ah = flat[a17]
                best[0], best[1], best[3], best[4] = t, ah, 1.0, t_max
                best[2] = t * ah / bound - 1.0 if bound > 0.0 else math.inf
                vbest[:] = v
                if best[2] <= gap_tol:
                    status = TRACK_ACCEPTED
                    break
        if state[0] >= budget:
            break
        mu, pobj = float(np.dot(s, z)) / ntot, float(np.dot(q, v))
        pres, dres = math.sqrt(float(np.dot(rp, rp))) / f0n, math.sqrt(float(np.dot(rd, rd))) / qn
        if abs(pobj - dobj) / (1.0 + abs(pobj) + abs(dobj)) <= tol and pres <= tol and dres <= DRES_FACTOR * tol:
            if state[1] == 1:
                status = TRACK_OPTIMAL
                break
            _residuals(v, s, z, rp, rd, f0, q, fd, fdt, flat, adj)  # rp, rd were updated: recompute, then decide
            state[1], flat_at = 1, state[0]
            continue
        state[1] = 0
        code = STEP_OK
        if state[3] != 1:
            code = prepare(s, z, boff, bn, fd, r, c, cmat, coff, bterms, pbase, n_pairs, gather, rows, cols, dense,
                           fdense, cs, cz, w, mat, lo)
        state[3] = 0
        if code == STEP_OK:
            code = direction_step(v, s, z, rp, rd, mu, fraction, state[0] == 0, prev, info, q, ntot, boff, bn, fd,
                                  fdt, cs, cz, w, mat, lo)
        if code != STEP_OK:
            status = TRACK_FAILED
            break
        prev[0], prev[1] = info[0], info[1]
        state[0] += 1
    return status


def run_step(data: StepData, v: Vector, s: Vector, z: Vector, rp: Vector, rd: Vector, mu: float, fraction: float,
             first: bool, prev: Vector, info: Vector) -> int:
    """ipm_step with the problem's StepData."""
    d = data
    return int(ipm_step(v, s, z, rp, rd, mu, fraction, first, prev, info, d.q, d.ntot, d.boff, d.bn, d.fd,
                        d.fdt, d.r, d.c, d.cmat, d.coff, d.bterms, d.pbase, d.n_pairs, d.gather, d.rows, d.cols,
                        d.dense, d.fdense))


@dataclass
class Factors:
    """Buffers for `prepare`'s output at one iterate: cs, cz (the inverse Cholesky factors of S and Z), w = S^-1
    (flat, N), the Schur matrix mat and its Cholesky factor lo (m x m)."""

    cs: Vector
    cz: Vector
    w: Vector
    mat: Matrix
    lo: Matrix

    @classmethod
    def empty(cls, n_flat: int, m: int) -> Factors:
        return cls(np.empty(n_flat), np.empty(n_flat), np.empty(n_flat), np.empty((m, m)), np.empty((m, m)))


def run_prepare(data: StepData, s: Vector, z: Vector, factors: Factors) -> int:
    """prepare with the problem's StepData: the factors of the iterate (S, Z) into `factors`."""
    d, f = data, factors
    return int(prepare(s, z, d.boff, d.bn, d.fd, d.r, d.c, d.cmat, d.coff, d.bterms, d.pbase, d.n_pairs, d.gather,
                       d.rows, d.cols, d.dense, d.fdense, f.cs, f.cz, f.w, f.mat, f.lo))


def schur(data: StepData, w: Vector, z: Vector) -> Matrix:
    """The Schur matrix M_ij = <F_i, W F_j Z> (symmetric) at W = S^-1 and Z given as flat buffers."""
    d = data
    out: Matrix = _schur(w, z, d.boff, d.bn, d.fd, d.r, d.c, d.cmat, d.coff, d.bterms, d.pbase, d.n_pairs,
                         d.gather, d.rows, d.cols, d.dense, d.fdense, d.q.shape[0])
    return out
