"""The compiled kernels of railmpc_core.lmi (numba, nopython, cache=True) shared by the compiled IPM iteration
(railmpc_core.lmi.ipm_step) and the in-loop certificate:

- `_cholesky`, `_lower_inverse`, `_forward`, `_solve_lower`: Cholesky factor, inverse, forward substitution and
  solve of small dense blocks (a handful of 12 x 12 and one 28 x 28 in the LMI-MPC, its 76 x 76 Schur matrix);
- `_tridiagonal`, `_smallest_eig_below`: the smallest eigenvalue of a symmetric block by Householder
  tridiagonalisation and Sturm bisection (only the smallest is needed: a quarter of LAPACK's eigvalsh here),
  or just the verdict that none is below a bound (one Sturm count);
- `sym_adjoint`, `sym_operator`: <F_i, G> and sum v_i F_i from F stored once per symmetric pair of entries
  (CSR);
- `physical_gain`: (Q, F) in SI of a scaled iterate, for the in-loop gain;
- `scaled_certificate`: the check of railmpc_core.lmi.certified.certify_iterate (and of every in-loop
  iterate, railmpc_core.lmi.ipm_step.track).

The loops are compiled with reassociation and contraction allowed (fastmath "reassoc", "contract": vectorised
reductions, fused multiply-add), not the flags that assume no NaN or infinity, so the positive-definiteness
tests still see a NaN.

numba compiles each kernel on its first call and caches the machine code in __pycache__ beside this file
(or under NUMBA_CACHE_DIR), so a second process loads it. The first call happens when the solver is built
(railmpc_core.lmi.backends.IpmBackend solves at x0 = 0 in its constructor), never inside a timed solve.
numba checks a cached function against its own file only: after editing a kernel here, the cached callers
in ipm_step.py are stale until their cache files (railmpc_core/lmi/__pycache__/ipm_step.*.nbi, .nbc) are
deleted (a fresh clone has none).
With NUMBA_DISABLE_JIT=1 the same code runs as plain Python (slow; for debugging).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from railmpc_core.arrays import Matrix, Vector

_jit = numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})


@_jit
def _cholesky(a: Matrix, out: Matrix) -> bool:  # pragma: no cover - compiled
    """Lower Cholesky factor of a into out (a = out out'); False when a is not positive definite."""
    n = a.shape[0]
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= out[j, k] * out[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        out[j, j] = d
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= out[i, k] * out[j, k]
            out[i, j] = t / d
        for i in range(j):
            out[i, j] = 0.0
    return True


@_jit
def _lower_inverse(lo: Matrix, out: Matrix) -> None:  # pragma: no cover - compiled
    """out = lo^-1 for lower triangular lo (forward substitution, column by column)."""
    n = lo.shape[0]
    for j in range(n):
        out[j, j] = 1.0 / lo[j, j]
        for i in range(j + 1, n):
            t = 0.0
            for k in range(j, i):
                t -= lo[i, k] * out[k, j]
            out[i, j] = t / lo[i, i]
        for i in range(j):
            out[i, j] = 0.0


@_jit
def _tridiagonal(a: Matrix, diag: Vector, off: Vector) -> None:  # pragma: no cover - compiled
    """Householder reduction of symmetric a to tridiagonal form: diag (n,), off (n-1,). Reads and updates the
    lower triangle of a only (overwritten; about half the flops of updating the whole matrix)."""
    n = a.shape[0]
    v = np.empty(n)
    p = np.empty(n)
    for k in range(n - 2):
        alpha = 0.0
        for i in range(k + 1, n):
            alpha += a[i, k] * a[i, k]
        alpha = math.sqrt(alpha)
        if alpha == 0.0:
            off[k] = 0.0
            continue
        if a[k + 1, k] > 0.0:
            alpha = -alpha
        off[k] = alpha
        r = math.sqrt(0.5 * alpha * alpha - 0.5 * a[k + 1, k] * alpha)
        v[k + 1] = (a[k + 1, k] - alpha) / (2.0 * r)
        for i in range(k + 2, n):
            v[i] = a[i, k] / (2.0 * r)
        # a <- H a H with H = I - 2 v v': p = a v (from the lower triangle), K = v'p, q = p - K v,
        # a -= 2 (v q' + q v') on the lower triangle
        for i in range(k + 1, n):
            p[i] = 0.0
        for i in range(k + 1, n):
            vi, t = v[i], a[i, i] * v[i]
            for j in range(k + 1, i):
                t += a[i, j] * v[j]
                p[j] += a[i, j] * vi
            p[i] += t
        kk = 0.0
        for i in range(k + 1, n):
            kk += v[i] * p[i]
        for i in range(k + 1, n):
            p[i] -= kk * v[i]
        for i in range(k + 1, n):
            vi2, pi2 = 2.0 * v[i], 2.0 * p[i]
            for j in range(k + 1, i + 1):
                a[i, j] -= vi2 * p[j] + pi2 * v[j]
    for i in range(n):
        diag[i] = a[i, i]
    if n >= 2:
        off[n - 2] = a[n - 1, n - 2]


@_jit
def _sturm_count(diag: Vector, off: Vector, x: float) -> int:  # pragma: no cover - compiled
    """The number of eigenvalues below x of a symmetric tridiagonal matrix."""
    count, q = 0, 1.0
    for i in range(diag.shape[0]):
        q = diag[i] - x - (off[i - 1] * off[i - 1] / q if i > 0 else 0.0)
        if q == 0.0:
            q = -1e-300
        if q < 0.0:
            count += 1
    return count


@_jit
def _smallest_eig_below(diag: Vector, off: Vector, below: float, rtol: float) -> float:  # pragma: no cover
    """min(below, lambda_min) of a symmetric tridiagonal matrix: `below` when no eigenvalue is smaller (one
    Sturm count), else bisection on the Sturm count from the Gershgorin interval until its width is rtol
    relative (rtol = 0: to the last bit)."""
    n = diag.shape[0]
    lo, hi = np.inf, -np.inf
    for i in range(n):
        r = (abs(off[i - 1]) if i > 0 else 0.0) + (abs(off[i]) if i < n - 1 else 0.0)
        lo, hi = min(lo, diag[i] - r), max(hi, diag[i] + r)
    if below < hi:
        if _sturm_count(diag, off, below) == 0:
            return below
        hi = below
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if not (lo < mid < hi) or hi - lo <= rtol * max(abs(lo), abs(hi)):
            break
        if _sturm_count(diag, off, mid) >= 1:
            hi = mid
        else:
            lo = mid
    return hi


# F restricted to the lower triangles of the blocks (a symmetric operator stored once per pair of entries): CSR
# (data, indices, indptr) with the flat positions low[k] of packed entry k and up[k] of its mirror (= low[k] on
# the diagonal). SymCsr.adjoint is m x Np, SymCsr.operator its transpose (railmpc_core.lmi.ipm.LmiProblem).
SymCsr = tuple[Vector, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@_jit
def sym_adjoint(f: SymCsr, g: Vector, out: Vector) -> None:  # pragma: no cover - compiled
    """out_i = <F_i, G> for the blocks G of the flat buffer g (any G; F_i symmetric): sum over the packed entries
    k of F_i[low_k] (G[low_k] + G[up_k]), G[low_k] once on the diagonal."""
    data, indices, indptr, low, up = f
    work = np.empty(low.shape[0])
    for k in range(low.shape[0]):
        a, b = low[k], up[k]
        work[k] = g[a] + g[b] if a != b else g[a]
    for i in range(out.shape[0]):
        s = 0.0
        for j in range(indptr[i], indptr[i + 1]):
            s += data[j] * work[indices[j]]
        out[i] = s


@_jit
def sym_operator(f: SymCsr, v: Vector, out: Vector) -> None:  # pragma: no cover - compiled
    """out = sum_i v_i F_i as the flat buffer (each packed entry written to its position and its mirror's)."""
    data, indices, indptr, low, up = f
    for k in range(low.shape[0]):
        s = 0.0
        for j in range(indptr[k], indptr[k + 1]):
            s += data[j] * v[indices[j]]
        out[low[k]] = s
        out[up[k]] = s


@_jit
def _forward(lo: Matrix, b: Vector) -> Vector:  # pragma: no cover - compiled
    """lo^-1 b for lower triangular lo."""
    n = b.shape[0]
    y = np.empty(n)
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= lo[i, k] * y[k]
        y[i] = t / lo[i, i]
    return y


@_jit
def _solve_lower(lo: Matrix, b: Vector) -> Vector:  # pragma: no cover - compiled
    """(lo lo')^-1 b for lower triangular lo."""
    n = b.shape[0]
    y = _forward(lo, b)
    for i in range(n - 1, -1, -1):
        t = y[i]
        for k in range(i + 1, n):
            t -= lo[k, i] * y[k]
        y[i] = t / lo[i, i]
    return y


@_jit
def physical_gain(v: Vector, qfull: np.ndarray, nu: int, sx: Vector, su: Vector,
                  k: float) -> tuple[Matrix, Matrix, bool]:  # pragma: no cover - compiled
    """(Q, F, ok) of the scaled variables v = (ah, Qh, Yh) (railmpc_core.lmi.formulation.LmiFormulation.physical):
    Q = k Sx Qh Sx (k = dt kappa), F = Su Yh Qh^-1 Sx^-1 by the Cholesky factor of Qh (qfull: the position in
    v of each entry of Qh, row-major); ok False when Qh is not positive definite or F is not finite."""
    n = sx.shape[0]
    qh = v[qfull].reshape((n, n))
    q, f = np.empty((n, n)), np.empty((nu, n))
    for i in range(n):
        for j in range(n):
            q[i, j] = k * sx[i] * qh[i, j] * sx[j]
    lo = np.empty((n, n))
    if not _cholesky(qh, lo):
        return q, f, False
    at = 1 + n * (n + 1) // 2
    for r in range(nu):
        row = _solve_lower(lo, np.ascontiguousarray(v[at + r * n:at + (r + 1) * n]))  # Qh^-1 Yh[r]' (Qh symmetric)
        for j in range(n):
            f[r, j] = su[r] * row[j] / sx[j]
    return q, f, bool(np.isfinite(f).all())


@_jit
def scaled_certificate(flat: Vector, layout: np.ndarray, n: int, om: float, xi: Vector,
                       tol: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """(t_min, t_max) of railmpc_core.lmi.certified.certify_iterate, or (-1, -1) when no scaling is feasible,
    from the blocks F(v) as the IPM's flat buffer: block b at layout[b] = (offset, padded size, size), in the
    order (17h), -(18h), then the constraints. With Qh = L L' (the trailing n x n of (17h)) and ah its [1, 1]:
    t_min = om^2 / ah + |L^-1 xi|^2; each constraint block with k = size - n leading rows B_j (its first k
    rows, columns k..k+n) holds for t <= 1 / lambda_max(B_j Qh^-1 B_j'), t_max the least of those (inf without
    constraints); -(18h) + tol (1 + max |entry|) I must be positive definite, and t_min <= t_max."""
    o, p = layout[0, 0], layout[0, 1]
    b17 = flat[o:o + p * p].reshape((p, p))
    ah = float(b17[1, 1])
    if not ah > 0.0:
        return -1.0, -1.0
    lo = np.empty((n, n))
    if not _cholesky(np.ascontiguousarray(b17[2:2 + n, 2:2 + n]), lo):
        return -1.0, -1.0
    o, p, s = layout[1, 0], layout[1, 1], layout[1, 2]
    b18 = flat[o:o + p * p].reshape((p, p))[:s, :s]
    big = 0.0
    for i in range(s):
        for j in range(s):
            big = max(big, abs(b18[i, j]))
    shifted = b18.copy()  # b18 is a view of the caller's buffer
    for i in range(s):
        shifted[i, i] += tol * (1.0 + big)
    if not _cholesky(shifted, np.empty((s, s))):
        return -1.0, -1.0
    y = _forward(lo, xi)
    t_min = om * om / ah + float(np.sum(y * y))
    t_max = np.inf
    for b in range(2, layout.shape[0]):
        o, p, s = layout[b, 0], layout[b, 1], layout[b, 2]
        k = s - n
        blk = flat[o:o + p * p].reshape((p, p))
        g = np.empty((k, n))
        for r in range(k):
            g[r] = _forward(lo, np.ascontiguousarray(blk[r, k:k + n]))
        gram = -(g @ g.T)  # lambda_max(G G') = -lambda_min(-G G')
        diag, off = np.empty(k), np.empty(max(k - 1, 1))
        _tridiagonal(gram, diag, off)
        lam = -_smallest_eig_below(diag, off, np.inf, 0.0)
        if lam > 0.0:
            t_max = min(t_max, 1.0 / lam)
    if not t_min <= t_max:
        return -1.0, -1.0
    return t_min, t_max


def compile_all() -> float:
    """Build the constrained LMI-MPC solver of the default vehicle once, which compiles every kernel with the
    argument types the solver uses (or loads them from the cache); returns the seconds it took. `make setup`
    runs it, so the first `railmpc` run does not pay the compile."""
    import time

    from railmpc_core.lmi.config import SUGGESTED_DEFL_MAX, SUGGESTED_U_MAX, LmiConfig
    from railmpc_core.lmi.solver import LmiMpcSolver
    from railmpc_core.params import load_params
    from railmpc_core.track import sample_variance
    from railmpc_core.vehicle import discrete_model

    t0 = time.perf_counter()
    p = load_params()
    LmiMpcSolver(discrete_model(p), LmiConfig(u_max=SUGGESTED_U_MAX, defl_max=SUGGESTED_DEFL_MAX),
                 w_variance=sample_variance(p))
    return time.perf_counter() - t0


