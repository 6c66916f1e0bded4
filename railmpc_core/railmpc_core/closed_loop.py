"""The vehicle in closed loop with a linear controller, as one discrete LTI system driven by w[k].

Closed-loop state z = [x (10); c (controller states); u_prev (2)]; with m = Mx x + Mu u_prev
(railmpc_core.measurement) and the controller c+ = Ac c + Bc m, u = Cc c + Dc m::

    m[k] = Gm z[k],  Gm = [Mx, 0, Mu]
    u[k] = Gu z[k],  Gu = [Dc Mx, Cc, Dc Mu]
    z[k+1] = Acl z[k] + Bcl w[k],
    Acl = blkdiag(A, Ac, 0) + [B2; 0; I] Gu + [0; Bc; 0] Gm,   Bcl = [B1; 0; 0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from railmpc_core.arrays import Matrix
from railmpc_core.controllers.base import LinearController
from railmpc_core.measurement import measurement_matrices
from railmpc_core.vehicle import N_INPUTS, N_STATES, DiscreteModel


@dataclass(frozen=True)
class ClosedLoop:
    """z[k+1] = Acl z[k] + Bcl w[k];  m[k] = Gm z[k];  u[k] = Gu z[k]."""

    Acl: Matrix
    Bcl: Matrix
    Gm: Matrix
    Gu: Matrix

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.Acl))))


def close_loop(model: DiscreteModel, controller: LinearController) -> ClosedLoop:
    """Assemble the closed loop of the vehicle with `controller` (see the module docstring)."""
    mx, mu = measurement_matrices(model)
    nc = controller.n_states
    nz = N_STATES + nc + N_INPUTS
    xs, cs, us = slice(0, N_STATES), slice(N_STATES, N_STATES + nc), slice(N_STATES + nc, nz)
    gm = np.zeros((mx.shape[0], nz))
    gm[:, xs], gm[:, us] = mx, mu
    gu = np.zeros((N_INPUTS, nz))
    gu[:, xs], gu[:, cs], gu[:, us] = controller.Dc @ mx, controller.Cc, controller.Dc @ mu
    acl = np.zeros((nz, nz))
    acl[xs, xs], acl[cs, cs] = model.A, controller.Ac
    acl[xs] += model.B2 @ gu
    acl[us] += gu
    acl[cs] += controller.Bc @ gm
    bcl = np.zeros((nz, model.B1.shape[1]))
    bcl[xs] = model.B1
    return ClosedLoop(Acl=acl, Bcl=bcl, Gm=gm, Gu=gu)
