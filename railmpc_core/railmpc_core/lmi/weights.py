"""Weights of the paper's mixed H2/H-infinity cost and the performance output z they define.

The cost is the plain per-sample sum (paper eq. 7, no dt factor)::

    J = sum_k z[k]' z[k],   z = [sqrt(R) u; sqrt(Q) y],   y = C x + D1u u   (D1w = 0)
    R = r1 I_2               (forces, N)
    Q = diag(q1, q1, q1, q2, q2)   (accelerations m/s^2: centre, leading, trailing; deflections m)

so z = Cz x + Dzu u with Cz = [0; sqrt(Q) C], Dzu = [sqrt(R); sqrt(Q) D1u], Dzw = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from railmpc_core.arrays import Matrix
from railmpc_core.errors import ConfigError
from railmpc_core.vehicle import N_INPUTS, N_STATES, DiscreteModel

DEFAULT_Q1 = 1.0 / 0.15**2  # (m/s^2)^-2
DEFAULT_Q2 = 1.0 / 0.02**2  # m^-2, the paper's best row
DEFAULT_R1 = 1e-8  # N^-2
DEFAULT_GAMMA2 = 1000.0


def _positive(name: str, value: float, source: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ConfigError(f"{source}: {name} = {value!r} must be a positive finite number")
    return v


@dataclass(frozen=True)
class Weights:
    """q1 on the three body accelerations, q2 on the two secondary deflections, r1 on the two forces."""

    q1: float = DEFAULT_Q1
    q2: float = DEFAULT_Q2
    r1: float = DEFAULT_R1

    def validated(self, source: str = "weights") -> Weights:
        """The same weights, or ConfigError naming the bad one."""
        return Weights(
            _positive("q1", self.q1, source), _positive("q2", self.q2, source), _positive("r1", self.r1, source)
        )


@dataclass(frozen=True)
class PerformanceOutput:
    """z = Cz x + Dzu u (7 rows: sqrt(r1) Ul, sqrt(r1) Ur, sqrt(q1) Z3c'', ..., sqrt(q2) defl_r)."""

    Cz: Matrix
    Dzu: Matrix


def performance_output(model: DiscreteModel, weights: Weights) -> PerformanceOutput:
    """Cz = [0; sqrt(Q) C], Dzu = [sqrt(R); sqrt(Q) D1u] for the model's C, D1u."""
    w = weights.validated()
    sq = np.sqrt(np.array([w.q1, w.q1, w.q1, w.q2, w.q2]))
    cz = np.vstack([np.zeros((N_INPUTS, N_STATES)), sq[:, None] * model.C])
    dzu = np.vstack([math.sqrt(w.r1) * np.eye(N_INPUTS), sq[:, None] * model.D1u])
    return PerformanceOutput(Cz=cz, Dzu=dzu)
