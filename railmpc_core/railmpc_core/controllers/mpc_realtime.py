"""The LMI-MPC for a 1 kHz loop: the certificate in the loop, the SDP in another process, a gain always ready.

At every sample, u[k] = F x[k] with the first valid F of:

1. CERTIFICATE: F_inf when the certificate holds at x[k] (the exact LMI optimum, microseconds);
2. SDP_AGED: the newest SDP gain from the solver process (railmpc_core.lmi.background) while its state
   is at most `max_gain_age` samples old;
3. HINF: F_inf (the unconstrained optimum: stabilising, the constraints not certified at x[k]);
4. ZERO: zero force, if the gain or its force is not finite.

Without constraints the certificate always holds and no solver process is started. `last_path` and
`gain_age` say which gain the last step used, `path_counts` counts them; `close()` stops the process.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from railmpc_core.arrays import Vector
from railmpc_core.controllers.base import LinearController
from railmpc_core.controllers.gain_path import GainPath
from railmpc_core.controllers.mpc import MpcConfig
from railmpc_core.lmi.background import BackgroundLmiSolver
from railmpc_core.lmi.solver import LmiMpcSolver
from railmpc_core.measurement import STATE
from railmpc_core.params import VehicleParams
from railmpc_core.track import sample_variance
from railmpc_core.vehicle import N_INPUTS, discrete_model

DEFAULT_MAX_GAIN_AGE = 250  # samples


class RealtimeMpcController:
    """See the module docstring."""

    name = "mpc"

    def __init__(self, p: VehicleParams, config: MpcConfig, max_gain_age: int = DEFAULT_MAX_GAIN_AGE,
                 source: str = "mpc") -> None:
        cfg = config.validated(source)
        model, w_variance = discrete_model(p), sample_variance(p)
        self.solver = LmiMpcSolver(model, cfg, w_variance=w_variance, source=source)
        self.oracle = np.asarray(self.solver.oracle.F, dtype=float)
        self.max_gain_age = int(max_gain_age)
        self.background = BackgroundLmiSolver(model, cfg, w_variance) if self.solver.constrained else None
        self.k = -1
        self.last_path: GainPath | None = None
        self.gain_age = 0
        self.path_counts: Counter[GainPath] = Counter()

    def reset(self) -> None:
        self.path_counts.clear()

    def step(self, m: Vector) -> Vector:
        self.k += 1
        x = np.asarray(m, dtype=float)[STATE]
        f, path, age = self.oracle, GainPath.CERTIFICATE, 0
        if self.background is not None and self.solver.certified_alpha2(x) is None:
            self.background.offer(self.k, x)
            solved = self.background.newest()
            age = 0 if solved is None else self.k - solved.k
            if solved is not None and age <= self.max_gain_age:
                f, path = solved.F, GainPath.SDP_AGED
            else:
                path = GainPath.HINF
        u: Vector = np.asarray(f, dtype=float) @ x
        if u.shape != (N_INPUTS,) or not np.isfinite(u).all():
            u, path = np.zeros(N_INPUTS), GainPath.ZERO
        self.last_path, self.gain_age = path, age
        self.path_counts[path] += 1
        return u

    def solve_times_ms(self) -> list[float]:
        """The solver process's newest SDP solve times (ms), bounded."""
        return [] if self.background is None else list(self.background.solve_ms)

    def linear_form(self) -> LinearController | None:
        return None

    def close(self) -> None:
        if self.background is not None:
            self.background.close()
            self.background = None
