"""The controller interface, and the linear time-invariant controller that passive and skyhook are.

A controller maps the measurement vector m[k] (railmpc_core.measurement) to the two actuator forces
u[k] = [U_leading, U_trailing] in N, one sample at a time, so the same object runs in the offline
simulation and inside the ROS controller node.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.measurement import N_MEASUREMENTS
from railmpc_core.vehicle import N_INPUTS


class Controller(Protocol):
    """One step of a controller: forces u[k] (N) from the measurement m[k]."""

    name: str

    def reset(self) -> None:
        """Forget all internal state (a new run starts)."""

    def step(self, m: Vector) -> Vector:
        """Forces u[k] (shape (2,), N) for the measurement m[k] (shape (15,))."""
        ...

    def linear_form(self) -> LinearController | None:
        """The controller as an LTI system if it is one (for exact RMS analysis), else None."""
        ...


@dataclass
class LinearController:
    """c[k+1] = Ac c[k] + Bc m[k],  u[k] = Cc c[k] + Dc m[k]  (c: controller state)."""

    name: str
    Ac: Matrix
    Bc: Matrix
    Cc: Matrix
    Dc: Matrix
    _c: Vector = field(init=False, repr=False)

    def __post_init__(self) -> None:
        nc = self.Ac.shape[0]
        if self.Ac.shape != (nc, nc) or self.Bc.shape != (nc, N_MEASUREMENTS):
            raise ValueError(f"{self.name}: Ac {self.Ac.shape} / Bc {self.Bc.shape} do not fit {nc} states")
        if self.Cc.shape != (N_INPUTS, nc) or self.Dc.shape != (N_INPUTS, N_MEASUREMENTS):
            raise ValueError(f"{self.name}: Cc {self.Cc.shape} / Dc {self.Dc.shape} do not fit the 2 forces")
        self.reset()

    @classmethod
    def static(cls, name: str, gain: Matrix) -> LinearController:
        """u[k] = gain m[k], no internal state."""
        empty = np.zeros((0, 0))
        return cls(name, empty, np.zeros((0, N_MEASUREMENTS)), np.zeros((N_INPUTS, 0)), np.asarray(gain, float))

    @property
    def n_states(self) -> int:
        return int(self.Ac.shape[0])

    def reset(self) -> None:
        self._c = np.zeros(self.n_states)

    def step(self, m: Vector) -> Vector:
        u: Vector = self.Cc @ self._c + self.Dc @ m
        self._c = self.Ac @ self._c + self.Bc @ m
        return u

    def linear_form(self) -> LinearController:
        return self
