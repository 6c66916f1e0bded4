"""The discrete-time H-infinity state-feedback oracle: game Riccati solution X and central gain F.

For x[k+1] = A x + B1 w + B2 u, z = Cz x + Dzu u (Dzw = 0) and level gamma, stack v = [u; w]:
B = [B2 B1], R = blkdiag(Dzu'Dzu, -gamma^2 I), S = Cz'[Dzu 0], and solve the DARE

    X = A'XA + Cz'Cz - (A'XB + S)(R + B'XB)^-1 (B'XA + S')

(scipy.linalg.solve_discrete_are). The saddle point is v = -(R + B'XB)^-1 (B'XA + S') x; its u rows are
the central gain F. X is admissible iff X >= 0, gamma^2 I - B1'XB1 > 0 and A + B2 F + B1 Fw is Schur.
Then X is the smallest P of the bounded-real inequality K(P, F) <= 0 (paper eq. 14, 18), so without
the constraints (19)-(20) the LMI optimum at any x0 is P = X, F = this F, alpha^2 = x0'Xx0 + gamma^2 wbar^2
(docs/architecture.md, "The LMI numerics").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from railmpc_core.arrays import Matrix
from railmpc_core.lmi.weights import PerformanceOutput
from railmpc_core.vehicle import DiscreteModel


class InfeasibleGammaError(ValueError):
    """No admissible H-infinity state feedback exists at this gamma^2."""


@dataclass(frozen=True)
class HinfSolution:
    """X (Riccati solution, P of the LMI at the optimum), F (central gain, u = F x), gamma2."""

    X: Matrix
    F: Matrix
    gamma2: float
    margin: float  # lambda_min(gamma^2 I - B1'XB1): > 0 when admissible

    @property
    def closed_loop_spectral_radius(self) -> float:
        return float("nan")


def hinf_oracle(model: DiscreteModel, perf: PerformanceOutput, gamma2: float) -> HinfSolution:
    """X and F for level gamma^2, or InfeasibleGammaError if gamma^2 is below the achievable level."""
    a, b1, b2 = model.A, model.B1, model.B2
    nu, nw = b2.shape[1], b1.shape[1]
    b = np.hstack([b2, b1])
    r = np.zeros((nu + nw, nu + nw))
    r[:nu, :nu] = perf.Dzu.T @ perf.Dzu
    r[nu:, nu:] = -gamma2 * np.eye(nw)
    s = np.hstack([perf.Cz.T @ perf.Dzu, np.zeros((a.shape[0], nw))])
    qx = perf.Cz.T @ perf.Cz
    try:
        x = scipy.linalg.solve_discrete_are(a, b, qx, r, s=s)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InfeasibleGammaError(f"gamma^2 = {gamma2:g}: game Riccati equation has no solution ({exc})") from exc
    x = 0.5 * (x + x.T)
    gain = -np.linalg.solve(r + b.T @ x @ b, b.T @ x @ a + s.T)
    f, fw = gain[:nu], gain[nu:]
    margin = float(np.linalg.eigvalsh(gamma2 * np.eye(nw) - b1.T @ x @ b1).min())
    xmin = float(np.linalg.eigvalsh(x).min())
    rho = float(np.abs(np.linalg.eigvals(a + b2 @ f + b1 @ fw)).max())
    if not (np.all(np.isfinite(x)) and margin > 0.0 and xmin > -1e-9 * max(1.0, float(np.abs(x).max())) and rho < 1.0):
        raise InfeasibleGammaError(
            f"gamma^2 = {gamma2:g} is not achievable (gamma^2 - lambda_max(B1'XB1) = {margin:.3g}, "
            f"lambda_min(X) = {xmin:.3g}, worst-case closed-loop spectral radius = {rho:.6f})"
        )
    return HinfSolution(X=x, F=f, gamma2=float(gamma2), margin=margin)


def min_feasible_gamma2(
    model: DiscreteModel, perf: PerformanceOutput, lo: float = 1.0, hi: float = 1e6, rel_tol: float = 1e-3
) -> float:
    """Smallest admissible gamma^2 in [lo, hi] by bisection on log(gamma^2) (to rel_tol), from the oracle."""

    def ok(g2: float) -> bool:
        try:
            hinf_oracle(model, perf, g2)
            return True
        except InfeasibleGammaError:
            return False

    if not ok(hi):
        raise InfeasibleGammaError(f"no admissible gamma^2 up to {hi:g}")
    if ok(lo):
        return lo
    while hi / lo > 1.0 + rel_tol:
        mid = float(np.sqrt(lo * hi))
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi
