"""The paper's LMI-MPC as a Controller: at each sample solve Theorem 3.1 at x0 = x[k], apply u[k] = F x[k].

Without constraints the LMI optimum is the central H-infinity gain at every state (railmpc_core.lmi), so
the controller is then the static state feedback of `linear_form()` and `predict` gives its exact RMS.
With u_max / defl_max set, states whose certificate fails get a fresh SDP solve; the result of every
step is kept in `last_result` and the path counts in `path_counts`. This is the controller of `railmpc
simulate` and of the lock-step graph; in real time the SDP runs in another process
(railmpc_core.controllers.mpc_realtime).
"""

from __future__ import annotations

import argparse
from collections import Counter, deque
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.controllers.base import LinearController
from railmpc_core.controllers.gain_path import GainPath
from railmpc_core.errors import ConfigError
from railmpc_core.lmi.config import SOLVE_TIMES_KEPT, SUGGESTED_DEFL_MAX, SUGGESTED_U_MAX, LmiConfig
from railmpc_core.measurement import N_MEASUREMENTS, STATE
from railmpc_core.params import VehicleParams
from railmpc_core.track import sample_variance
from railmpc_core.vehicle import N_INPUTS, discrete_model

if TYPE_CHECKING:
    from railmpc_core.lmi.solver import LmiResult

MpcConfig = LmiConfig  # one configuration dataclass for the solver and the controller
DEFAULT_MAX_GAIN_AGE = 10_000  # samples: the real-time MPC drops SDP gains solved for older states (docs/lmi.md, 6)
MAX_PREDICTION_HORIZON = 50  # samples: the farthest the real-time MPC predicts the state it hands its solver
MAX_SOLVER_PRIORITY = 98  # SCHED_FIFO 1-99 for the real-time MPC's solver process, kept below the loop's own
INLOOP_PHASES = ("before", "after")  # the real-time MPC's in-loop iterations: before the command, at x[k]; or after


class MpcController:
    """LMI-MPC state feedback u[k] = F(x[k]) x[k], F(x0) = Y Q^-1 from Theorem 3.1 at x0."""

    def __init__(self, p: VehicleParams, config: MpcConfig | None = None, source: str = "mpc") -> None:
        """Every step solves the LMI at x[k] before returning (exact; slow while constraints bind)."""
        self.config = (config or MpcConfig()).validated(source)
        from railmpc_core.lmi.solver import LmiMpcSolver  # here: the option parsers import this module, not the solver

        self.solver = LmiMpcSolver(discrete_model(p), self.config, w_variance=sample_variance(p), source=source)
        self.name = "mpc"
        self.gain_age = self.gain_age_max = 0  # the gain is always solved for the current state
        self.prediction_horizon = 0  # for x[k] itself
        self.solver_priority = 0  # no solver process: the LMI is solved inline
        self.solver_failed = False
        self.solve_ms: deque[float] = deque(maxlen=SOLVE_TIMES_KEPT)  # the newest SDP solve times
        self.last_result: LmiResult | None = None  # the LMI result of the last step
        self.path_counts: Counter[GainPath] = Counter()
        self.status_counts: Counter[str] = Counter()

    @property
    def oracle_gain(self) -> Matrix:
        """The central H-infinity gain F_inf (2 x 10): the unconstrained LMI optimum at every state."""
        return self.solver.oracle.F

    def reset(self) -> None:
        self.solver.reset()
        self.last_result = None
        self.path_counts.clear()
        self.status_counts.clear()
        self.solve_ms.clear()

    def gain(self, x: Vector) -> LmiResult:
        """Solve the LMI at state x (10,) without applying it."""
        return self.solver.solve(x)

    @property
    def last_path(self) -> GainPath | None:
        return None if self.last_result is None else self.last_result.path

    def step(self, m: Vector) -> Vector:
        x = np.asarray(m, dtype=float)[STATE]
        result = self.last_result = self.solver.solve(x)
        self.path_counts[result.path] += 1
        self.status_counts[result.status] += 1
        if result.backend is not None:
            self.solve_ms.append(result.solve_ms)
        u: Vector = result.F @ x
        return u

    def solve_times_ms(self) -> list[float]:
        """The newest SDP solve times (ms), bounded."""
        return list(self.solve_ms)

    def linear_form(self) -> LinearController | None:
        """The unconstrained limit u = F_inf x (exactly this controller when no constraint is set)."""
        gain = np.zeros((N_INPUTS, N_MEASUREMENTS))
        gain[:, STATE] = self.oracle_gain
        return LinearController.static("mpc", gain)

    def stats(self) -> dict[str, Any]:
        return {"paths": dict(self.path_counts), "statuses": dict(self.status_counts)}


def mpc_config_from_args(args: argparse.Namespace, base: MpcConfig | None = None) -> MpcConfig:
    """MpcConfig from CLI options added by `add_mpc_options` (attributes missing from args keep defaults)."""
    cfg = base or MpcConfig()
    values: dict[str, Any] = {}
    for key in ("gamma2", "q1", "q2", "r1", "wbar", "u_max", "defl_max", "backend"):
        value = getattr(args, key, None)
        if value is not None:
            values[key] = value
    if getattr(args, "no_certificate", False):
        values["use_certificate"] = False
    if getattr(args, "no_tracking", False):
        values["use_tracking"] = False
    if getattr(args, "constraints", False):
        values.setdefault("u_max", getattr(args, "u_max", None) or SUGGESTED_U_MAX)
        values.setdefault("defl_max", getattr(args, "defl_max", None) or SUGGESTED_DEFL_MAX)
    return replace(cfg, **values).validated("--mpc options")


def add_mpc_options(parser: argparse.ArgumentParser) -> None:
    """--gamma2 --q1 --q2 --r1 --wbar --u-max --defl-max --constraints --backend --no-certificate --no-tracking."""
    from railmpc_core.lmi.config import BACKENDS

    def num(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
        return value

    g = parser.add_argument_group("LMI-MPC (Theorem 3.1)")
    g.add_argument("--gamma2", type=num, metavar="G2", help="H-infinity level gamma^2 (default: 1000)")
    g.add_argument("--q1", type=num, metavar="Q1", help="weight on body accelerations, (m/s^2)^-2 (default: 1/0.15^2)")
    g.add_argument("--q2", type=num, metavar="Q2", help="weight on secondary deflections, m^-2 (default: 1/0.02^2)")
    g.add_argument("--r1", type=num, metavar="R1", help="weight on actuator forces, N^-2 (default: 1e-8)")
    g.add_argument("--wbar", type=num, metavar="W", help="disturbance bound ||w||_2, m/s (default: 0.5)")
    g.add_argument("--u-max", dest="u_max", type=num, metavar="N", help="force limit per actuator, N (default: off)")
    g.add_argument("--defl-max", dest="defl_max", type=num, metavar="M",
                   help="secondary deflection limit, m (default: off)")
    g.add_argument("--constraints", action="store_true",
                   help=f"switch both constraints on at the documented values (u_max = {SUGGESTED_U_MAX:g} N, "
                   f"defl_max = {SUGGESTED_DEFL_MAX:g} m) unless given")
    g.add_argument("--backend", choices=BACKENDS,
                   help="SDP backend, among those that pass the accuracy tests (default: ipm; reference solvers for "
                   "comparison: railmpc bench lmi --backends, docs/lmi.md)")
    g.add_argument("--no-certificate", action="store_true", help="always solve the SDP (no oracle fast path)")
    g.add_argument("--no-tracking", action="store_true",
                   help="constrained: solve the full SDP at every binding sample instead of tracking the previous "
                   "sample's solution (railmpc_core.lmi.inloop: tracked gains are certified within 1e-3 of the "
                   "optimum)")


def mpc_from_args(p: VehicleParams, args: argparse.Namespace | None = None, config: MpcConfig | None = None,
                  source: str = "--controller mpc") -> MpcController:
    """The factory's entry: an MpcController for vehicle p from CLI args (add_mpc_options) and/or a config."""
    cfg = config or MpcConfig()
    if args is not None:
        cfg = mpc_config_from_args(args, cfg)
    try:
        return MpcController(p, cfg, source=source)
    except np.linalg.LinAlgError as exc:
        raise ConfigError(f"{source}: the LMI-MPC could not be built ({exc})") from exc

