"""A state-feedback law run from the sensors: the Kalman filter's estimate in place of the state.

At sample k, with readings s[k] (railmpc_core.sensors) and the force of the previous sample u[k-1]::

    x_hat[k] = KalmanFilter.correct(s[k], u[k-1])            (railmpc_core.estimator)
    m_hat[k] = [x_hat[k]; C x_hat[k] + D1u u[k-1]]           (what the law would see from a full-state plant)
    u[k]     = law.step(m_hat[k]);   then the filter predicts x[k+1] with u[k]

The law is the ideal skyhook (U_i = -c v_i on the estimated absolute velocities) or the LMI-MPC (Theorem 3.1
solved at x_hat[k], certificate and SDP as with full state). `coast()` is the step without a reading:
the model prediction stands in for the estimate (railmpc_core.loop.sensor_screen decides when).
"""

from __future__ import annotations

import numpy as np

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.controllers.base import Controller, LinearController
from railmpc_core.errors import ConfigError
from railmpc_core.estimator import KalmanFilter
from railmpc_core.vehicle import N_INPUTS, DiscreteModel


class EstimatedStateController:
    """`law` (a Controller over m[k]) fed with m_hat[k] from the filter (see the module docstring)."""

    def __init__(self, law: Controller, kalman: KalmanFilter, model: DiscreteModel, sensor_names: tuple[str, ...]
                 ) -> None:
        self.law, self.kalman, self.model, self.sensor_names = law, kalman, model, sensor_names
        self.name = f"{law.name}-estimated"
        self.n_sensors = int(kalman.model.H.shape[0])
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        self.kalman.reset()
        self.u_prev: Vector = np.zeros(N_INPUTS)
        self.estimate: Vector = np.zeros(self.model.A.shape[0])

    def _apply(self, x_hat: Vector) -> Vector:
        self.estimate = x_hat
        m_hat = np.concatenate([x_hat, self.model.C @ x_hat + self.model.D1u @ self.u_prev])
        u = np.asarray(self.law.step(m_hat), dtype=float)
        self.kalman.advance(u)
        self.u_prev = u
        return u

    def step(self, s: Vector) -> Vector:
        """u[k] from the readings s[k] (one per sensor of the set, in its order)."""
        return self._apply(self.kalman.correct(np.asarray(s, dtype=float), self.u_prev))

    def coast(self) -> Vector:
        """u[k] with no usable reading: the law on the model prediction x_hat[k|k-1]."""
        return self._apply(self.kalman.coast())

    def applied(self, u: Vector) -> None:
        """The force actually applied over sample k when the safety layer changed it: the filter predicts
        with that one."""
        self.kalman.xp = self.kalman.xp + self.kalman.model.Bu @ (np.asarray(u, dtype=float) - self.u_prev)
        self.u_prev = np.array(u, dtype=float)

    def static_gain(self) -> Matrix:
        """The law as u = Dc m (2 x 15) for the exact RMS, or ConfigError when it is not a static linear one."""
        linear: LinearController | None = self.law.linear_form()
        if linear is None or linear.n_states != 0:
            raise ConfigError(f"controller '{self.law.name}': estimated state needs a static linear law to analyse")
        return linear.Dc

    def linear_form(self) -> LinearController | None:
        """None: the input is s[k], not m[k]; railmpc_core.predict.predict_estimated analyses it."""
        return None
