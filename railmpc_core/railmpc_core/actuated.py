"""A controller with the actuators behind it: the forces the plant gets for the measurement m[k].

u[k] = controller.step(m[k]), then y[k] = actuator.step(u[k]) (railmpc_core.actuator): what the sim
applies in hardware in the loop. Its linear form, when the controller has one, is the series connection
(controller c+ = Ac c + Bc m, u = Cc c + Dc m; actuator s+ = As s + Bs u, y = Cs s + Ds u)::

    [c; s]+ = [[Ac, 0], [Bs Cc, As]] [c; s] + [Bc; Bs Dc] m,   y = [Ds Cc, Cs] [c; s] + Ds Dc m

exact for the linear part of the actuators (no rate limit, rating or resolution; the load-cell noise is
a separate white input, see railmpc_core.predict).
"""

from __future__ import annotations

import numpy as np

from railmpc_core.actuator import Actuator, ActuatorParams, linear_actuator
from railmpc_core.arrays import Vector
from railmpc_core.controllers.base import Controller, LinearController


def series(controller: LinearController, actuator: ActuatorParams, dt: float) -> LinearController:
    """The linear controller-then-actuator system of the module docstring (named as the controller)."""
    act = linear_actuator(actuator, dt)
    nc, na = controller.n_states, act.A.shape[0]
    a = np.zeros((nc + na, nc + na))
    a[:nc, :nc], a[nc:, :nc], a[nc:, nc:] = controller.Ac, act.B @ controller.Cc, act.A
    b = np.vstack([controller.Bc, act.B @ controller.Dc])
    c = np.hstack([act.D @ controller.Cc, act.C])
    return LinearController(controller.name, a, b, c, act.D @ controller.Dc)


class Actuated:
    """`controller` followed by the actuators of `params` (module docstring)."""

    def __init__(self, controller: Controller, params: ActuatorParams, dt: float) -> None:
        self.controller, self.params, self.dt = controller, params, dt
        self.name = controller.name
        self.actuator = Actuator(params, dt)

    def reset(self) -> None:
        self.controller.reset()
        self.actuator.reset()

    def step(self, m: Vector) -> Vector:
        return self.actuator.step(self.controller.step(m))

    def linear_form(self) -> LinearController | None:
        """The series system, or None when the controller has no linear form or the actuator is not linear."""
        inner = self.controller.linear_form()
        if inner is None or not self.params.linear:
            return None
        return series(inner, self.params, self.dt)

    def batch_form(self) -> LinearController | None:
        """What the batch engine may run instead of stepping: the linear form of a linear controller behind
        noise-free actuators without delay (a delay line is a Jordan block at 0: no modal basis for it)."""
        if not isinstance(self.controller, LinearController) or self.params.noise_rms > 0 or self.params.delay_samples:
            return None
        return self.linear_form()

    def __getattr__(self, name: str) -> object:  # stats(), close(), ... of the controller
        return getattr(self.controller, name)
