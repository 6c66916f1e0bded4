"""Gains certified at the current state: a feasible point of (17)-(20) at x[k] for a gain solved elsewhere.

Of the LMIs of Theorem 3.1 only (17) depends on the state. For a solution (alpha^2, Q, Y = F Q) found at
some other state, write P = alpha^2 Q^-1 and scale (Q, Y, alpha^2) -> t (Q, Y, alpha^2):

- (18) is homogeneous in (Q, Y, alpha^2): it holds for every t > 0 once it holds (checked once per gain,
  in the well-conditioned form (18h) of railmpc_core.lmi.formulation);
- (17) at x: x'Q^-1 x / t + gamma^2 wbar^2 / (t alpha^2) <= 1, i.e. t alpha^2 >= x'Px + gamma^2 wbar^2;
- (19)_j, (20)_j bound t alpha^2 from above (the certificate bounds of railmpc_core.lmi.solver with X^-1
  replaced by P^-1 = Q / alpha^2)::

      t alpha^2 <= cap = min_j  ubar_j^2 / lambda_max(H_j F P^-1 F' H_j'),
                               1 / ((1+wbar^2) lambda_max(S0_j^-1/2 E_j Acl P^-1 Acl' E_j' S0_j^-1/2))

So the gain F is certified at x -- feasible for (17)-(20) at x with its own Q and alpha^2, scaled -- iff

      alpha^2(x) = x'Px + gamma^2 wbar^2 <= cap,

one quadratic form and a comparison, and alpha^2(x) is the bound on the cost it guarantees there (the
objective of Theorem 3.1 at that feasible point). The certificate of railmpc_core.lmi.solver is the case
P = X, F = F_inf. `GainBank` holds a bounded set of certified gains and picks, at x, the one certified
there with the smallest alpha^2(x).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.errors import ConfigError
from railmpc_core.lmi import kernels
from railmpc_core.lmi.config import InputConstraint, StateConstraint
from railmpc_core.lmi.formulation import LmiFormulation
from railmpc_core.vehicle import DiscreteModel

if TYPE_CHECKING:
    from railmpc_core.lmi.ipm import LmiProblem

BOUNDED_REAL_TOL = 1e-6  # (18h) smallest eigenvalue >= -tol * (1 + largest |entry|): the SDP's own tolerance


def constraint_cap(model: DiscreteModel, F: Matrix, q_unit: Matrix, wbar: float,
                   inputs: Sequence[InputConstraint], states: Sequence[StateConstraint]) -> float:
    """Largest alpha^2 at which (F, Q = alpha^2 q_unit) satisfies every (19)_j and (20)_j (inf if none).

    q_unit = P^-1 (10 x 10, SI). ConfigError when a state limit is below the one-step disturbance reach."""
    cap = math.inf
    for con in inputs:
        hf = con.H @ F
        lam = float(np.linalg.eigvalsh(hf @ q_unit @ hf.T).max())
        if lam > 0:
            cap = min(cap, con.ubar**2 / lam)
    acl = model.A + model.B2 @ F
    for scon in states:
        s0 = scon.xbar**2 * np.eye(scon.E.shape[0]) - (1 + wbar**2) * scon.E @ model.B1 @ model.B1.T @ scon.E.T
        if np.linalg.eigvalsh(s0).min() <= 0:
            raise ConfigError(f"state constraint: xbar = {scon.xbar:g} is below the one-step disturbance reach "
                             f"sqrt((1+wbar^2) |E B1|^2); (20) can never hold")
        li = np.linalg.inv(np.linalg.cholesky(s0))
        ea = li @ scon.E @ acl
        lam = float(np.linalg.eigvalsh(ea @ q_unit @ ea.T).max())
        if lam > 0:
            cap = min(cap, 1.0 / ((1 + wbar**2) * lam))
    return cap


def bounded_real_margin(form: LmiFormulation, alpha2: float, Q: Matrix, F: Matrix) -> float:
    """Smallest eigenvalue of -(18h) at (alpha^2, Q, Y = F Q), relative to 1 + its largest |entry| (>= 0 when
    (18) holds; scale-free: (18) is homogeneous)."""
    ah, qh, yh = form.scaled_from_physical(alpha2, Q, F @ Q)
    block = form.blocks(ah, qh, yh, np.zeros(form.n))[1]
    return float(np.linalg.eigvalsh(block).min()) / (1.0 + float(np.abs(block).max()))


@dataclass(frozen=True)
class ScaledCertificate:
    """A point of Theorem 3.1 feasible at x: the scaled variables t v of an iterate v, t = `t`, with
    objective `alpha2` = c t ah (SI); `cap` = c t_max ah, the largest alpha^2 at which (19)-(20) hold on
    the ray t v (CertifiedGain.cap of its gain)."""

    t: float
    alpha2: float
    cap: float


def certify_iterate(form: LmiFormulation, problem: LmiProblem, v: Vector, x: Vector,
                    tol: float = BOUNDED_REAL_TOL) -> ScaledCertificate | None:
    """The smallest t with t v feasible for (17h)-(20h) at x, for any iterate v (ah, Qh, Yh) of the scaled
    problem (`problem`: its blocks in LmiFormulation.blocks order, (17h), -(18h), (19h)..., (20h)...; only ah,
    Qh, -(18h) and the off-diagonal parts B_j of (19h), (20h) are read); None when no t > 0 makes it
    feasible. Cheap: F(v) as one sparse product, then one compiled call
    (railmpc_core.lmi.kernels.scaled_certificate), two Cholesky factors.

    With Qh = L L' > 0 and ah > 0 (Schur complements; (18h) is homogeneous, the constant blocks of (19h),
    (20h) are I)::

        (17h) at x:  t >= t_min = om^2 / ah + |L^-1 xi(x)|^2
        (18h):       -(18h)(v) >= 0, to tol (1 + largest |entry|): BOUNDED_REAL_TOL as for `certify`, or
                     0 (railmpc_core.lmi.inloop.ITERATE_TOL: positive definite by its Cholesky factor)
        (19h)/(20h): [[I, t B_j], [t B_j', t Qh]] >= 0  <=>  t <= 1 / lambda_max(B_j Qh^-1 B_j')

    with B_j = h_j Yh resp. e_j (Ah Qh + B2zh Yh); the point returned is t = t_min (the least cost), with the
    bound t_max of (19h)/(20h)."""
    flat = problem.flat_at(v)
    t, t_max = kernels.scaled_certificate(flat, problem.layout, form.n, form.om, form.xi(x), tol)
    if not (math.isfinite(t) and t > 0):
        return None
    ca = form.scaling.c * float(flat[problem.layout[0, 0] + problem.layout[0, 1] + 1])  # c (17h)[1, 1] = c ah
    return ScaledCertificate(t, ca * t, ca * t_max)


@dataclass(frozen=True)
class CertifiedGain:
    """u = F x (2 x 10) with P = alpha^2 Q^-1 (10 x 10) satisfying (18), and `cap` (the largest alpha^2 at which
    (19)-(20) hold for Q = alpha^2 P^-1). `k`: the sample whose state it was solved for (-1: not a sample)."""

    F: Matrix
    P: Matrix
    cap: float
    k: int = -1


def certify(form: LmiFormulation, inputs: Sequence[InputConstraint], states: Sequence[StateConstraint],
            alpha2: float, Q: Matrix, F: Matrix, k: int = -1) -> CertifiedGain | None:
    """The CertifiedGain of an SDP solution (alpha^2, Q, F), or None when (18) does not hold to
    BOUNDED_REAL_TOL, Q is not positive definite, or a number is not finite."""
    if not (math.isfinite(alpha2) and alpha2 > 0 and np.isfinite(Q).all() and np.isfinite(F).all()):
        return None
    q = 0.5 * (Q + Q.T)
    if np.linalg.eigvalsh(q).min() <= 0 or bounded_real_margin(form, alpha2, q, F) < -BOUNDED_REAL_TOL:
        return None
    q_unit = q / alpha2
    return certified_gain(F, q_unit, constraint_cap(form.model, F, q_unit, form.wbar, inputs, states), k)


def certified_gain(F: Matrix, q_unit: Matrix, cap: float, k: int = -1) -> CertifiedGain:
    """The CertifiedGain of a checked point: P = (Q / alpha^2)^-1, symmetrised, from q_unit = Q / alpha^2."""
    p = np.linalg.inv(q_unit)
    return CertifiedGain(np.asarray(F, dtype=float), 0.5 * (p + p.T), cap, k)


class GainBank:
    """At most `size` certified gains (the oldest dropped first); `best(x)` picks among them.

    Their P and caps live in fixed arrays, one slot per gain (an empty slot has cap -inf, so it is certified
    nowhere): adding or dropping a gain writes one slot, and the choice at x is one batched quadratic form over
    the slots (microseconds)."""

    def __init__(self, g2w2: float, size: int) -> None:
        self.g2w2, self.size = g2w2, max(1, int(size))
        self._slots: list[CertifiedGain | None] = [None] * self.size
        self._next = 0  # the slot the next gain goes to: the oldest one (or an empty one)
        self._p: NDArray[np.float64] | None = None  # (size, n, n), allocated at the first gain
        self._cap = np.full(self.size, -np.inf)
        self._k = np.full(self.size, -1, dtype=np.int64)  # the sample of each slot's gain (-1: none, or empty)

    @property
    def gains(self) -> list[CertifiedGain]:
        """The gains held, oldest first."""
        ring = (self._slots[(self._next + i) % self.size] for i in range(self.size))
        return [g for g in ring if g is not None]

    def add(self, gain: CertifiedGain) -> None:
        if self._p is None:
            n = gain.P.shape[0]
            self._p = np.zeros((self.size, n, n))
        i = self._next
        self._slots[i] = gain
        self._p[i], self._cap[i], self._k[i] = gain.P, gain.cap, gain.k
        self._next = (i + 1) % self.size

    def drop_older_than(self, k: int) -> None:
        """Forget the gains solved for samples before k (those not tied to a sample stay)."""
        for i in np.flatnonzero((self._k >= 0) & (self._k < k)):
            self._slots[i] = None
            self._cap[i], self._k[i] = -np.inf, -1

    def best(self, x: Vector) -> tuple[CertifiedGain, float] | None:
        """The gain certified at x with the smallest alpha^2(x) = x'Px + gamma^2 wbar^2, and that alpha^2;
        None when no gain is certified at x."""
        if self._p is None:
            return None
        a2 = (self._p @ x) @ x + self.g2w2
        a2 = np.where(a2 <= self._cap, a2, np.inf)
        i = int(np.argmin(a2))
        gain = self._slots[i]
        return None if gain is None or not math.isfinite(float(a2[i])) else (gain, float(a2[i]))

    def __len__(self) -> int:
        return sum(g is not None for g in self._slots)
