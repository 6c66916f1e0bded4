"""The discrete plant, one sample at a time: the same arithmetic in `simulate` and in the ROS sim node.

At sample k the plant holds x[k] and the force applied during the previous sample u[k-1]; it reports
m[k] = [x[k]; C x[k] + D1u u[k-1]] (railmpc_core.measurement), then advances with the command u[k]
and the track input w[k], both held over the sample: x[k+1] = A x[k] + B1 w[k] + B2 u[k].
"""

from __future__ import annotations

import numpy as np

from railmpc_core.arrays import Vector
from railmpc_core.vehicle import N_DISTURBANCES, N_INPUTS, N_STATES, DiscreteModel


class Plant:
    """Zero-order-hold vehicle state, advanced by `advance`; `measure` gives m[k]."""

    def __init__(self, model: DiscreteModel, x0: Vector | None = None) -> None:
        self.model = model
        self.x: Vector = np.zeros(N_STATES) if x0 is None else np.array(x0, dtype=float)
        self.u_prev: Vector = np.zeros(N_INPUTS)
        self.w_prev: Vector = np.zeros(N_DISTURBANCES)  # the track input of the sample that ended at t_k
        self.k = 0

    def measure(self) -> Vector:
        """m[k] = [x[k]; C x[k] + D1u u[k-1]]."""
        m = self.model
        return np.concatenate([self.x, m.C @ self.x + m.D1u @ self.u_prev])

    def advance(self, u: Vector, w: Vector) -> None:
        """x[k+1] = A x[k] + B1 w[k] + B2 u[k]; u in N, w in m/s."""
        m = self.model
        self.x = m.A @ self.x + m.B1 @ w + m.B2 @ u
        self.u_prev = np.array(u, dtype=float)
        self.w_prev = np.array(w, dtype=float)
        self.k += 1
