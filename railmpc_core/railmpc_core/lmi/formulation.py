r"""LMIs (17)-(20) of Theorem 3.1 in an exactly equivalent, well-conditioned ("delta-operator", scaled) form.

The full derivation, line by line, is in docs/lmi.md; the summary a reader needs to check this code:

Paper (Dzw = D1w = 0, z = Cz x + Dzu u, G := Cz Q + Dzu Y, P = alpha^2 Q^-1, F = Y Q^-1)::

    (17)  [[1, gw, x0'], [gw, alpha^2, 0], [x0, 0, Q]] >= 0,  gw = gamma wbar
          (<=> x0'Q^-1 x0 + gamma^2 wbar^2 / alpha^2 <= 1 <=> x0'P x0 + gamma^2 wbar^2 <= alpha^2;
           the paper writes gamma^2 wbar^2 and alpha^2 gamma^2 wbar^2 in row 2, same Schur complement)
    (18)  [[-Q, 0, (AQ+B2Y)', G'], [0, -alpha^2 gamma^2 I, alpha^2 B1', 0],
           [AQ+B2Y, alpha^2 B1, -Q, 0], [G, 0, 0, -alpha^2 I]] <= 0      (blocks e1, w, e3, z)
    (19)  [[ubar_j^2 I, H_j Y], [Y'H_j', Q]] >= 0
    (20)  [[xbar_j^2 I - (1+wbar^2) E_j B1 B1' E_j', E_j (AQ+B2Y)], [., Q/(1+wbar^2)]] >= 0

Step 1 (delta operator). A = I + dt Ad, B2 = dt B2d, B1 = dt B1d, so AQ + B2Y = Q + dt M, M = Ad Q + B2d Y.
Step 2 (congruence, cancels -Q + Q analytically). In the quadratic form of (18) with block vector
(a, b, c, d) put a = e + c: -a'Qa - c'Qc + 2c'(Q + dt M)a = -e'Qe + dt c'(M+M')c + 2 dt c'M e.
Step 3 (block scaling). Congruence diag(I, sqrt(dt) I, I/sqrt(dt), sqrt(dt) I), divide by dt, and put
Q = dt Qt, Y = dt Yt (so M = dt Mt, G = dt Gt)::

    [[-Qt, 0, sqrt(dt) Mt', sqrt(dt) Gt'], [0, -alpha^2 gamma^2 I, alpha^2 B1d', 0],
     [sqrt(dt) Mt, alpha^2 B1d, Mt + Mt', Gt'], [sqrt(dt) Gt, 0, Gt, -alpha^2 I]] <= 0

  (dt -> 0 leaves the continuous bounded-real LMI in the (w, e3, z) blocks: nothing O(1) cancels any more).
Step 4 (units). x = Sx xh, u = Su uh, Qt = kappa Sx Qh Sx, Yt = kappa Su Yh Sx, alpha^2 = c ah,
rho = c / kappa; congruence diag(Sx^-1, rho^-1/2, Sx^-1, rho^-1/2), divide by kappa::

    (18h) [[-Qh, 0, sqrt(dt) Mh', sqrt(dt/rho) Gh'], [0, -ah gamma^2 I, sqrt(rho) ah B1h', 0],
           [sqrt(dt) Mh, sqrt(rho) ah B1h, Mh + Mh', Gh'/sqrt(rho)], [sqrt(dt/rho) Gh, 0, Gh/sqrt(rho), -ah I]] <= 0
          Mh = Adh Qh + B2h Yh, Adh = Sx^-1 Ad Sx, B2h = Sx^-1 B2d Su, B1h = Sx^-1 B1d,
          Gh = Lx Qh + Lu Yh with [Lx Lu]'[Lx Lu] = [Cz Sx, Dzu Su]'[Cz Sx, Dzu Su] (rank-reduced: only G'G
          enters (18), through its Schur complement; 6 rows here since Z3l'', Z3r'' are combinations of
          Z3c'' and theta'').
    (17h) [[1, om, xi'], [om, ah, 0], [xi, 0, Qh]] >= 0,  xi = Sx^-1 x0 / sqrt(dt kappa), om = gamma wbar / sqrt(c)
    (19h) [[I, sqrt(dt kappa)/ubar_j H_j Su Yh], [., Qh]] >= 0
    (20h) [[I, sqrt(dt kappa (1+wbar^2)) S0^-1/2 E_j Sx (Ah Qh + B2zh Yh)], [., Qh]] >= 0,
          S0 = xbar_j^2 I - (1+wbar^2) E_j B1 B1' E_j' (must be > 0), Ah = Sx^-1 A Sx, B2zh = Sx^-1 B2 Su.

Back: Q = dt kappa Sx Qh Sx, Y = dt kappa Su Yh Sx, F = Y Q^-1 = Su Yh Qh^-1 Sx^-1, alpha^2 = c ah.
Only (17h) depends on x0, and only through its constant term xi: the conic data are built once and a new
state changes a few entries of the right-hand side b.

Conic form (Clarabel convention): minimise q'v subject to b - A v in K, K a product of PSD cones, each a
symmetric matrix S stored as svec(S) (upper triangle, column-major, off-diagonal times sqrt(2)).
v = [ah, Qh (lower triangle, column-major), Yh (row-major)].
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from numpy.typing import NDArray

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.errors import ConfigError
from railmpc_core.lmi.config import InputConstraint, StateConstraint
from railmpc_core.lmi.ipm import MatrixStructure
from railmpc_core.lmi.oracle import HinfSolution
from railmpc_core.lmi.weights import PerformanceOutput
from railmpc_core.vehicle import DiscreteModel


@dataclass(frozen=True)
class Scaling:
    """State/force units Sx (10), Su (2) and the magnitudes kappa (of Q/dt) and c (of alpha^2)."""

    sx: Vector
    su: Vector
    kappa: float
    c: float


def default_scaling(model: DiscreteModel, oracle: HinfSolution, wbar: float, w_variance: float) -> Scaling:
    """Units from the oracle closed loop driven by white track velocity of per-sample variance w_variance.

    Sx, Su: stationary RMS of each state and force; c: typical alpha^2 = tr(X Sigma) + gamma^2 wbar^2;
    kappa: so that Qh at P = X, alpha^2 = c has unit mean diagonal.
    """
    acl = model.A + model.B2 @ oracle.F
    sig = scipy.linalg.solve_discrete_lyapunov(acl, w_variance * model.B1 @ model.B1.T)
    sx = np.sqrt(np.diag(sig))
    su = np.sqrt(np.diag(oracle.F @ sig @ oracle.F.T))
    c = float(np.trace(oracle.X @ sig)) + oracle.gamma2 * wbar**2
    xinv_h = np.linalg.inv(sx[:, None] * oracle.X * sx[None, :])
    kappa = c * float(np.mean(np.diag(xinv_h))) / model.dt
    return Scaling(sx=sx, su=su, kappa=kappa, c=c)


def _svec_index(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp], Vector]:
    """Rows, cols and weights of svec (upper triangle, column-major, off-diagonals sqrt(2))."""
    rows, cols = [], []
    for j in range(n):
        for i in range(j + 1):
            rows.append(i)
            cols.append(j)
    r, c = np.array(rows), np.array(cols)
    return r, c, np.where(r == c, 1.0, math.sqrt(2.0))


def svec(s: Matrix) -> Vector:
    """Clarabel's svec of a symmetric matrix."""
    r, c, w = _svec_index(s.shape[0])
    out: Vector = s[r, c] * w
    return out


class LmiFormulation:
    """The scaled delta-form LMIs (17h)-(20h) for one model, weights, gamma^2, wbar and constraint set."""

    def __init__(self, model: DiscreteModel, perf: PerformanceOutput, gamma2: float, wbar: float,
                 inputs: Sequence[InputConstraint], states: Sequence[StateConstraint], scaling: Scaling) -> None:
        self.model, self.perf, self.gamma2, self.wbar = model, perf, float(gamma2), float(wbar)
        self.inputs, self.states, self.scaling = tuple(inputs), tuple(states), scaling
        n, nu = model.B2.shape
        self.n, self.nu = n, nu
        dt = model.dt
        sx, su = scaling.sx, scaling.su
        self.rho = scaling.c / scaling.kappa
        ad = (model.A - np.eye(n)) / dt
        self.adh = ad * (1.0 / sx)[:, None] * sx[None, :]
        self.b2h = (model.B2 / dt) * (1.0 / sx)[:, None] * su[None, :]
        self.b1h = (model.B1 / dt) * (1.0 / sx)[:, None]
        self.ah = model.A * (1.0 / sx)[:, None] * sx[None, :]
        self.b2zh = model.B2 * (1.0 / sx)[:, None] * su[None, :]
        czh, dzuh = perf.Cz * sx[None, :], perf.Dzu * su[None, :]
        gram = np.hstack([czh, dzuh]).T @ np.hstack([czh, dzuh])
        lam, vec = np.linalg.eigh(gram)
        keep = lam > 1e-12 * lam.max()
        fac = np.sqrt(lam[keep])[:, None] * vec[:, keep].T
        self.lx, self.lu = fac[:, :n], fac[:, n:]
        self.nz = fac.shape[0]
        sq = math.sqrt(dt * scaling.kappa)
        self.hrows = []
        for con in self.inputs:
            self.hrows.append(sq / con.ubar * (con.H * su[None, :]))
        self.erows = []
        for k, scon in enumerate(self.states):
            s0 = scon.xbar**2 * np.eye(scon.E.shape[0]) - (1.0 + wbar**2) * scon.E @ model.B1 @ model.B1.T @ scon.E.T
            lmin = float(np.linalg.eigvalsh(s0).min())
            if lmin <= 0.0:
                raise ConfigError(f"state constraint {k}: xbar = {scon.xbar:g} is below the one-step disturbance "
                                  f"reach sqrt((1+wbar^2) |E B1|^2); (20) can never hold")
            s0ih = np.linalg.inv(np.linalg.cholesky(s0))  # L^-1 with S0 = L L'
            self.erows.append(math.sqrt(dt * scaling.kappa * (1.0 + wbar**2)) * s0ih @ (scon.E * sx[None, :]))
        self.om = math.sqrt(self.gamma2) * self.wbar / math.sqrt(scaling.c)
        self.xi_scale = 1.0 / (sx * math.sqrt(dt * scaling.kappa))
        self.n_q = n * (n + 1) // 2
        self.n_var = 1 + self.n_q + nu * n
        self.block_sizes = [n + 2, 2 * n + model.B1.shape[1] + self.nz]
        self.block_sizes += [h.shape[0] + n for h in self.hrows] + [e.shape[0] + n for e in self.erows]
        self._build_conic()

    # --- variables ---------------------------------------------------------------------------------------
    def unpack(self, v: Vector) -> tuple[float, Matrix, Matrix]:
        """(ah, Qh, Yh) from the variable vector."""
        n, nu = self.n, self.nu
        qh = v[self.qfull].reshape(n, n)
        yh = v[1 + self.n_q:].reshape(nu, n)
        return float(v[0]), qh, yh

    @functools.cached_property
    def qfull(self) -> NDArray[np.intp]:
        """The position in v of each entry of Qh (row-major; both triangles)."""
        rows, cols = self._qidx
        full = np.empty((self.n, self.n), dtype=np.intp)
        full[rows, cols] = full[cols, rows] = 1 + np.arange(self.n_q)
        return full.ravel()

    @functools.cached_property
    def _qidx(self) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        n = self.n
        rows = [i for j in range(n) for i in range(j, n)]
        cols = [j for j in range(n) for i in range(j, n)]
        return np.array(rows), np.array(cols)

    def physical(self, ah: float, qh: Matrix, yh: Matrix) -> tuple[float, Matrix, Matrix, Matrix]:
        """(alpha^2, Q, Y, F) in SI units: Q = dt kappa Sx Qh Sx, Y = dt kappa Su Yh Sx, F = Y Q^-1."""
        s = self.scaling
        k = self.model.dt * s.kappa
        q = k * s.sx[:, None] * qh * s.sx[None, :]
        y = k * s.su[:, None] * yh * s.sx[None, :]
        f = s.su[:, None] * np.linalg.solve(qh, yh.T).T * (1.0 / s.sx)[None, :]
        return s.c * ah, q, y, f

    def xi(self, x0: Vector) -> Vector:
        out: Vector = np.asarray(x0, float) * self.xi_scale
        return out

    # --- the LMIs ----------------------------------------------------------------------------------------
    def blocks(self, ah: float, qh: Matrix, yh: Matrix, xi: Vector) -> list[Matrix]:
        """The LMI matrices, each required PSD: (17h), -(18h), (19h) per H_j, (20h) per E_j."""
        n, nz = self.n, self.nz
        nw = self.b1h.shape[1]
        dt, rho = self.model.dt, self.rho
        b17 = np.zeros((n + 2, n + 2))
        b17[0, 0] = 1.0
        b17[0, 1] = b17[1, 0] = self.om
        b17[0, 2:] = b17[2:, 0] = xi
        b17[1, 1] = ah
        b17[2:, 2:] = qh
        mh = self.adh @ qh + self.b2h @ yh
        gh = self.lx @ qh + self.lu @ yh
        sdt = math.sqrt(dt)
        ie, iw, ic, iz = slice(0, n), slice(n, n + nw), slice(n + nw, 2 * n + nw), slice(2 * n + nw, 2 * n + nw + nz)
        m18 = np.zeros((2 * n + nw + nz,) * 2)
        m18[ie, ie] = -qh
        m18[ic, ie] = sdt * mh
        m18[iz, ie] = math.sqrt(dt / rho) * gh
        m18[iw, iw] = -ah * self.gamma2 * np.eye(nw)
        m18[ic, iw] = math.sqrt(rho) * ah * self.b1h
        m18[ic, ic] = mh + mh.T
        m18[iz, ic] = gh / math.sqrt(rho)
        m18[iz, iz] = -ah * np.eye(nz)
        m18 = np.tril(m18) + np.tril(m18, -1).T
        out = [b17, -m18]
        for h in self.hrows:
            nh = h.shape[0]
            b = np.zeros((nh + n, nh + n))
            b[:nh, :nh] = np.eye(nh)
            b[:nh, nh:] = h @ yh
            b[nh:, :nh] = b[:nh, nh:].T
            b[nh:, nh:] = qh
            out.append(b)
        for e in self.erows:
            ne = e.shape[0]
            b = np.zeros((ne + n, ne + n))
            b[:ne, :ne] = np.eye(ne)
            b[:ne, ne:] = e @ (self.ah @ qh + self.b2zh @ yh)
            b[ne:, :ne] = b[:ne, ne:].T
            b[ne:, ne:] = qh
            out.append(b)
        return out

    def _blocks_v(self, v: Vector, xi: Vector) -> list[Matrix]:
        ah, qh, yh = self.unpack(v)
        return self.blocks(ah, qh, yh, xi)

    def _build_conic(self) -> None:
        """A, b0 (at x0 = 0) and the rows of b that carry xi, by evaluating the affine map at unit vectors."""
        zero = np.zeros(self.n_var)
        xi0 = np.zeros(self.n)
        base_blocks = self._blocks_v(zero, xi0)
        base = np.concatenate([svec(b) for b in base_blocks])
        cols = []
        per_var = []
        for i in range(self.n_var):
            e = zero.copy()
            e[i] = 1.0
            bl = [b - b0 for b, b0 in zip(self._blocks_v(e, xi0), base_blocks, strict=True)]
            per_var.append(bl)
            cols.append(np.concatenate([svec(b) for b in bl]))
        self.F0_blocks = base_blocks
        self.F_blocks = [np.array([per_var[i][k] for i in range(self.n_var)]) for k in range(len(base_blocks))]
        amat = -np.array(cols).T  # s = b - A v
        amat[np.abs(amat) < 1e-300] = 0.0
        self.A_dense = amat
        self.A = sp.csc_matrix(amat)
        self.b0 = base
        # svec rows of (17h) entries (0, 2+i): column-major upper triangle, column j=2+i, row 0.
        self.xi_rows = np.array([(j * (j + 1)) // 2 for j in range(2, self.n + 2)])
        self.q = np.zeros(self.n_var)  # objective: ah
        self.q[0] = 1.0

    def matrix_structure(self) -> MatrixStructure:
        """Qh and Yh as one matrix X = [Qh; Yh] (12 x 10) and every block as sum_t U_t X V_t' + V_t X' U_t'.

        Lets the interior-point solver form the Schur complement of the 75 matrix variables from a few small
        products (railmpc_core.lmi.ipm.MatrixStructure); ah stays a dense variable. With Iq = [I 0], Iy = [0 I]
        (Qh = Iq X, Yh = Iy X) and row selections J of each block:
        (17h): U = Iq/2 on rows 2.., V = J_q.  -(18h): V1 = J_e, U1 = -(-J_e Iq/2 + sqrt(dt) J_c [Adh B2h]
        + sqrt(dt/rho) J_z [Lx Lu]); V2 = J_c, U2 = -(J_c [Adh B2h] + J_z [Lx Lu]/sqrt(rho)).
        (19h): U = J_t h Iy + J_b Iq/2, V = J_b.  (20h): U = J_t e [Ah B2zh] + J_b Iq/2, V = J_b.
        """
        n, nu, nz = self.n, self.nu, self.nz
        nw = self.b1h.shape[1]
        r = n + nu
        iq = np.eye(n, r)
        iy = np.eye(nu, r, n)
        dt, rho = self.model.dt, self.rho
        terms: list[list[tuple[Matrix, Matrix]]] = []
        j17 = np.eye(n + 2)[:, 2:]
        terms.append([(0.5 * j17 @ iq, j17)])
        eye18 = np.eye(2 * n + nw + nz)
        je, jc, jz = eye18[:, :n], eye18[:, n + nw:2 * n + nw], eye18[:, 2 * n + nw:]
        mx = np.hstack([self.adh, self.b2h])
        gx = np.hstack([self.lx, self.lu])
        u1 = -(-0.5 * je @ iq + math.sqrt(dt) * jc @ mx + math.sqrt(dt / rho) * jz @ gx)
        u2 = -(jc @ mx + jz @ gx / math.sqrt(rho))
        terms.append([(u1, je), (u2, jc)])
        ab = np.hstack([self.ah, self.b2zh])
        for rows, lin in [(h, h @ iy) for h in self.hrows] + [(e, e @ ab) for e in self.erows]:
            k = rows.shape[0]
            eye = np.eye(k + n)
            jt, jb = eye[:, :k], eye[:, k:]
            terms.append([(jt @ lin + 0.5 * jb @ iq, jb)])
        rows_q, cols_q = self._qidx
        pos = [[i + r * j, j + r * i if i != j else -1] for i, j in zip(rows_q, cols_q, strict=True)]
        pos += [[n + a + r * b, -1] for a in range(nu) for b in range(n)]
        return MatrixStructure((r, n), np.arange(1, self.n_var), np.array(pos), terms)

    def f0_blocks_for(self, x0: Vector) -> list[Matrix]:
        """Constant terms F0 of each LMI block at state x0 (only (17h) changes)."""
        b17 = self.F0_blocks[0].copy()
        xi = self.xi(x0)
        b17[0, 2:] = b17[2:, 0] = xi
        return [b17] + self.F0_blocks[1:]

    def b_for(self, x0: Vector) -> Vector:
        b = self.b0.copy()
        b[self.xi_rows] = math.sqrt(2.0) * self.xi(x0)
        return b

    def v_from(self, ah: float, qh: Matrix, yh: Matrix) -> Vector:
        rows, cols = self._qidx
        return np.concatenate([[ah], qh[rows, cols], yh.ravel()])

    def scaled_from_physical(self, alpha2: float, q: Matrix, y: Matrix) -> tuple[float, Matrix, Matrix]:
        s = self.scaling
        k = self.model.dt * s.kappa
        qh = q / (k * s.sx[:, None] * s.sx[None, :])
        yh = y / (k * s.su[:, None] * s.sx[None, :])
        return alpha2 / s.c, qh, yh

    def min_eigs(self, v: Vector, x0: Vector) -> Vector:
        """Smallest eigenvalue of each block (all >= 0 when v is feasible)."""
        return np.array([np.linalg.eigvalsh(b).min() for b in self._blocks_v(v, self.xi(x0))])
