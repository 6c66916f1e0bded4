"""The LMI-MPC in the controller node: the core's MpcController in lock-step, a GIL-free variant in real time.

Lock-step: `railmpc_core.controllers.factory.make_controller("mpc", ...)` exactly as `railmpc simulate`
runs it (certificate or SDP solved inline, every step), so the graph equals the core to the bit.

Real time: `RealtimeMpc` keeps the SDP out of the 1 kHz loop's process (railmpc_core.lmi.background: the
solver holds the GIL for milliseconds, DESIGN.md §3) and applies, every step, the first valid gain of:

1. ``certificate``: the oracle gain F_inf when the certificate holds at x[k] (the exact LMI optimum);
2. ``sdp``: the newest SDP gain from the solver process while it is fresh (state at most
   ``max_gain_age`` samples old);
3. ``oracle``: F_inf (the unconstrained optimum: stabilising, constraints not certified at x[k]);
4. ``fallback``: zero force, if the gain or its force is not finite.

`last_path` and `gain_age` say which was used (the node reports them on /diagnostics); `path_counts`
counts them.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
from railmpc_core.arrays import Vector
from railmpc_core.controllers.base import LinearController
from railmpc_core.lmi.backends import BACKENDS
from railmpc_core.measurement import STATE
from railmpc_core.params import VehicleParams
from railmpc_core.track import white_noise_intensity
from railmpc_core.vehicle import N_INPUTS, discrete_model
from railmpc_msgs_py.params import ParamSpec

# Node parameters of the MPC (0 = constraint off). Defaults are the core's (railmpc_core.lmi).
PARAMS = (
    ParamSpec("mpc_gamma2", 1000.0, "LMI-MPC H-infinity level gamma^2", read_only=True, low=1e-6, high=1e12),
    ParamSpec("mpc_q1", 1.0 / 0.15**2, "weight on body accelerations, (m/s^2)^-2", True, low=0.0, high=1e12),
    ParamSpec("mpc_q2", 1.0 / 0.02**2, "weight on secondary deflections, m^-2", read_only=True, low=0.0, high=1e12),
    ParamSpec("mpc_r1", 1e-8, "weight on actuator forces, N^-2", read_only=True, low=0.0, high=1e6),
    ParamSpec("mpc_wbar", 0.5, "disturbance bound ||w||_2, m/s", read_only=True, low=1e-9, high=1e3),
    ParamSpec("mpc_u_max", 0.0, "force constraint per actuator, N (0: off)", read_only=True, low=0.0, high=1e7),
    ParamSpec("mpc_defl_max", 0.0, "secondary deflection constraint, m (0: off)", read_only=True, low=0.0, high=1.0),
    ParamSpec(
        "mpc_backend",
        "ipm",
        "SDP backend: those that pass the accuracy tests (railmpc_core.lmi.backends.BACKENDS)",
        read_only=True,
        choices=BACKENDS,
    ),
    ParamSpec("mpc_max_gain_age", 250, "realtime: an SDP gain is fresh for this many samples", True, 1, 100000),
)


def mpc_config(p: dict[str, Any]) -> Any:
    from railmpc_core.lmi.solver import LmiConfig

    cfg = LmiConfig(
        gamma2=float(p["mpc_gamma2"]),
        q1=float(p["mpc_q1"]),
        q2=float(p["mpc_q2"]),
        r1=float(p["mpc_r1"]),
        wbar=float(p["mpc_wbar"]),
        u_max=float(p["mpc_u_max"]) or None,
        defl_max=float(p["mpc_defl_max"]) or None,
        backend=str(p["mpc_backend"]),
    )
    return cfg.validated("node 'controller' mpc_* parameters")


def lockstep_mpc(vehicle: VehicleParams, p: dict[str, Any]) -> Any:
    """The core's MpcController through the factory, as `railmpc simulate --controller mpc` builds it."""
    from railmpc_core.controllers.factory import ControllerOptions, make_controller

    return make_controller("mpc", vehicle, ControllerOptions(mpc=mpc_config(p)))


class RealtimeMpc:
    """See the module docstring."""

    name = "mpc"

    def __init__(self, vehicle: VehicleParams, p: dict[str, Any]) -> None:
        from railmpc_core.lmi.background import BackgroundLmiSolver

        self.max_age = int(p["mpc_max_gain_age"])
        w_variance = white_noise_intensity(vehicle) / vehicle.sample_time
        self.solver = BackgroundLmiSolver(discrete_model(vehicle), mpc_config(p), w_variance=w_variance)
        self.oracle = np.asarray(self.solver.local.oracle.F, dtype=float)
        self.last_path = "none"
        self.gain_age = 0
        self.path_counts: Counter[str] = Counter()

    def reset(self) -> None:
        self.path_counts.clear()

    def step(self, m: Vector) -> Vector:
        x = np.asarray(m, dtype=float)[STATE]
        g = self.solver.gain(x)
        if g.path == "certificate":
            f, path = g.F, "certificate"
        elif g.path == "sdp-async" and g.age <= self.max_age:
            f, path = g.F, "sdp"
        else:
            f, path = self.oracle, "oracle"
        u: Vector = np.asarray(f, dtype=float) @ x
        if u.shape != (N_INPUTS,) or not np.isfinite(u).all():
            u, path = np.zeros(N_INPUTS), "fallback"
        self.last_path, self.gain_age = path, int(g.age)
        self.path_counts[path] += 1
        return u

    def linear_form(self) -> LinearController | None:
        return None

    def close(self) -> None:
        self.solver.close()
