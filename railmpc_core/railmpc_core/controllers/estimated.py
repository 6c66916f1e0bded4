"""A state-feedback law run from the sensors: the Kalman filter's estimate in place of the state.

At sample k, with readings s[k] (railmpc_core.sensors) and the force of the previous sample u[k-1]::

    x_hat[k] = KalmanFilter.correct(s[k], u[k-1])            (railmpc_core.estimator)
    m_hat[k] = [x_hat[k]; C x_hat[k] + D1u u[k-1]]           (what the law would see from a full-state plant)
    u[k]     = law.step(m_hat[k]);   then the filter predicts x[k+1] with u[k]

The law is the ideal skyhook (U_i = -c v_i on the estimated absolute velocities) or the LMI-MPC (Theorem
3.1 solved at x_hat[k], certificate and SDP as with full state). `coast()` is the step without a reading:
the model prediction stands in for the estimate.

Warm start. The trailing wheel starts on track the leading wheel crossed before the run: the delay-line
filter would take that history as known (zero) and its error would decay over seconds. So the first N
samples run the "white" filter (trailing input as fresh noise), whose estimates of wl[k-1] then fill the
delay line of the "line" filter, which runs from sample N on.

`ScreenedEstimator` is the Controller that the control loop (and `railmpc simulate`) steps with s[k]. A
frame is bad when a reading is not finite (NaN or a dropout), stuck (bit-identical for `stuck_samples`
samples in a row, checked only for a sensor with noise: a healthy noisy sensor never repeats itself
exactly) or a burst (an innovation beyond `burst_sigma` standard deviations of the innovation,
sqrt(diag(H P H' + R)), the larger of the two filters'; armed `burst_settle` samples after the handover,
whose innovations reach ~30 standard deviations: the test is wide, for spikes, not drifts). A bad frame
is never used: the filter coasts on its model prediction; after `coast_limit` bad frames in a row the
force is zero (safe). A disagreement that outlasts the coast limit means the prediction, not the sensors,
has lost track: the filter re-acquires from the next finite, non-stuck frames. When good frames return,
the burst test rests for N + `burst_settle` samples: the leading input of a coasted sample is never
estimated, so its hole in the delay line reaches the trailing bogie N samples later as a surprise the
filter cannot tell from a burst. Every bad frame is counted by kind.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.controllers.base import Controller, LinearController
from railmpc_core.errors import ConfigError
from railmpc_core.estimator import KalmanFilter
from railmpc_core.vehicle import N_INPUTS, N_STATES, DiscreteModel


class EstimatedStateController:
    """`law` (a Controller over m[k]) fed with m_hat[k] from the filter (see the module docstring).
    `warmup`: the white-model filter of the first samples when `kalman` is the delay-line one."""

    def __init__(self, law: Controller, kalman: KalmanFilter, model: DiscreteModel, sensor_names: tuple[str, ...],
                 warmup: KalmanFilter | None = None) -> None:
        self.law, self.steady, self.model, self.sensor_names = law, kalman, model, sensor_names
        self.warmup = warmup
        self.name = f"{law.name}-estimated"
        self.handover = kalman.model.n - N_STATES - 1  # N: the delay line holds wl[k-1..k-N-1]
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        self.steady.reset()
        self.kalman = self.steady if self.warmup is None else self.warmup
        self.kalman.reset()
        self.u_prev: Vector = np.zeros(N_INPUTS)
        self.estimate: Vector = np.zeros(N_STATES)
        self.leading: list[float] = []  # the warm-up filter's wl[k-1] estimates

    def _apply(self, x_hat: Vector) -> Vector:
        self.estimate = x_hat
        m_hat = np.concatenate([x_hat, self.model.C @ x_hat + self.model.D1u @ self.u_prev])
        u = np.asarray(self.law.step(m_hat), dtype=float)
        self.kalman.advance(u)
        self.u_prev = u
        if self.kalman is self.warmup:
            self.leading.append(float(self.kalman.xf[N_STATES]))
            if len(self.leading) > self.handover:
                self._hand_over()
        return u

    def _hand_over(self) -> None:
        """From the white filter to the delay line: xp = [x_p; wl[k] predicted 0; wl[k-1], ..., wl[k-N]]."""
        xp = np.zeros(self.steady.model.n)
        xp[:N_STATES] = self.kalman.xp[:N_STATES]
        xp[N_STATES + 1:] = self.leading[::-1][: self.handover]
        self.steady.xp, self.kalman = xp, self.steady

    def step(self, s: Vector) -> Vector:
        """u[k] from the readings s[k] (one per sensor of the set, in its order)."""
        return self._apply(self.kalman.correct(np.asarray(s, dtype=float), self.u_prev))

    def coast(self) -> Vector:
        """u[k] with no usable reading: the law on the model prediction x_hat[k|k-1]."""
        return self._apply(self.kalman.coast())

    def applied(self, u: Vector) -> None:
        """The force that acted over sample k when it was not the law's (the safety layer, the screen):
        the filter predicts with that one."""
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


@dataclass(frozen=True)
class ScreenLimits:
    """Bad-reading rules (see the module docstring): samples and standard deviations."""

    coast_limit: int = 20  # bad frames in a row the filter coasts through before the force is zero
    stuck_samples: int = 20
    burst_sigma: float = 40.0
    burst_settle: int = 1000  # samples after the filter handover before the burst test is armed

    def validated(self, source: str) -> ScreenLimits:
        if self.coast_limit < 0 or self.stuck_samples < 2 or not self.burst_sigma > 0 or self.burst_settle < 0:
            raise ConfigError(f"{source}: coast_limit = {self.coast_limit}, stuck_samples = {self.stuck_samples}, "
                              f"burst_sigma = {self.burst_sigma!r}, burst_settle = {self.burst_settle} "
                              "(need >= 0, >= 2, > 0, >= 0)")
        return self


class ScreenedEstimator:
    """An EstimatedStateController behind the bad-reading screen (see the module docstring); `sigma` is the
    noise of each sensor the filter was designed for, `noisy` which sensors really have noise (stuck test)."""

    def __init__(self, inner: EstimatedStateController, sigma: Vector, noisy: NDArray[np.bool_],
                 limits: ScreenLimits | None = None) -> None:
        self.inner, self.limits = inner, (limits or ScreenLimits()).validated("sensor screen")
        self.name = inner.name
        r = np.asarray(sigma, dtype=float) ** 2
        self.noisy = np.asarray(noisy, dtype=bool)
        filters = [f for f in (inner.steady, inner.warmup) if f is not None]
        self.innovation_std: Vector = np.max([np.sqrt(np.einsum("ij,jk,ik->i", f.model.H, f.P_prior, f.model.H) + r)
                                              for f in filters], axis=0)
        self.counts: Counter[str] = Counter()
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        self.last = np.full(len(self.noisy), np.nan)
        self.same = np.zeros(len(self.noisy), dtype=int)
        self.bad_run = 0
        self.k = 0
        self.armed_from = self.inner.handover + self.limits.burst_settle  # the sample the burst test starts at
        self.counts.clear()

    def check(self, s: Vector) -> str | None:
        """Why the frame s[k] is bad (non_finite | stuck | burst), or None."""
        self.same = np.where(s == self.last, self.same + 1, 0)
        self.last = s.copy()
        if not np.isfinite(s).all():
            return "non_finite"
        if np.any(self.noisy & (self.same >= self.limits.stuck_samples - 1)):
            return "stuck"
        armed = self.k >= self.armed_from and self.bad_run <= self.limits.coast_limit
        kf = self.inner.kalman
        innovation = s - kf.model.H @ kf.xp - kf.model.Hu @ self.inner.u_prev
        if armed and np.any(np.abs(innovation) > self.limits.burst_sigma * self.innovation_std):
            return "burst"
        return None

    def step(self, s: Vector) -> Vector:
        """u[k] from s[k]: the filter on a good frame, its prediction on a bad one, zero past the limit."""
        s = np.asarray(s, dtype=float)
        reason = self.check(s)
        self.k += 1
        if reason is None:
            if self.bad_run:
                self.armed_from = self.k + self.inner.handover + self.limits.burst_settle
            self.bad_run = 0
            return self.inner.step(s)
        self.counts[reason] += 1
        self.bad_run += 1
        u = self.inner.coast()
        if self.bad_run > self.limits.coast_limit:
            self.counts["safe_zero"] += 1
            u = np.zeros(N_INPUTS)
            self.inner.applied(u)
        else:
            self.counts["coasted"] += 1
        return u

    @property
    def estimate(self) -> Vector:
        return self.inner.estimate

    def values(self) -> dict[str, int]:
        """The counters for /diagnostics (sensor_<kind>)."""
        kinds = ("non_finite", "stuck", "burst", "coasted", "safe_zero")
        return {f"sensor_{k}": self.counts[k] for k in kinds} | {"sensor_bad_run": self.bad_run}

    def linear_form(self) -> LinearController | None:
        return None
