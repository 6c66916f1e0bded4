"""The controller side's per-sample logic: a measurement in, the safe force out, everything counted.

Each measurement comes from the one writer `writer` pinned (railmpc_core.loop.guard.WriterPin: the sim,
the first writer to send while it alone is matched; any other is refused and raises the alarm). For each
measurement m[k] (stamp t_k, already decoded): the stamp must be on the sample grid, not
older than the newest one and not far ahead of it (railmpc_core.loop.samples.AheadLimit: MAX_AHEAD samples
plus twice the wall time since the newest, so one message stamped far in the future is rejected, not
adopted); a repeated stamp (the lock-step sim re-asking) re-sends the command already computed for it, so
the controller is stepped exactly once per sample. Otherwise u[k] = controller.step(m[k]) goes through the
safety layer (railmpc_core.loop.safety.SafeActuator: clamp, slew, watchdog, latched e-stop) to the driver;
then, with the command out, a controller that prepares ahead (PreparesAhead: the real-time MPC's in-loop
solver) does the state-independent half of its next step.
For an estimated-state controller m[k] is the frame of sensor readings s[k], and its filter predicts with
the force the safety layer let through. `values()` gives the diagnostics: the gain path of the last step
and the count of each (railmpc_core.controllers.gain_path.GainPath), gain age (last and largest), the
median and 99th percentile of the LMI-MPC's SDP solve times (once there is one), step time, deadline
misses, and the safety layer's counters.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from railmpc_core.arrays import Vector
from railmpc_core.controllers.base import Controller
from railmpc_core.controllers.estimated import ScreenedEstimator
from railmpc_core.controllers.gain_path import GainPath
from railmpc_core.loop.guard import WriterPin
from railmpc_core.loop.safety import SafeActuator
from railmpc_core.loop.samples import AheadLimit, SampleClock, StampGuard

MAX_AHEAD = 100  # samples a measurement stamp may jump ahead of the newest (plus the wall time since it)


@runtime_checkable
class ReportsGainPath(Protocol):
    """A controller that says which rule produced its last force (the LMI-MPCs)."""

    last_path: GainPath | None
    gain_age: int
    gain_age_max: int
    prediction_horizon: int  # samples: gains solved for the state predicted this far ahead (gain_age counts from it)
    solver_priority: int  # the solver process's SCHED_FIFO priority (0: normal scheduling, -1: refused by the OS)
    solver_failed: bool  # the solver process died: the loop goes on without its gains
    path_counts: Counter[GainPath]

    def solve_times_ms(self) -> list[float]: ...


@runtime_checkable
class PreparesAhead(Protocol):
    """A controller with work for its next step that does not need the next measurement (the preparation
    phase of a real-time iteration: railmpc_core.lmi.inloop.InLoopSolver.prepare), done after each command."""

    def prepare(self) -> None: ...


class ControlLoop:
    """See the module docstring. `period` (s) is the deadline of one step (the sample time)."""

    def __init__(self, controller: Controller, safety: SafeActuator, clock: SampleClock, period: float,
                 source: str, timer: Callable[[], float] = time.perf_counter) -> None:
        self.controller, self.safety, self.clock, self.period = controller, safety, clock, period
        self.source, self.timer = source, timer
        self.guard = StampGuard(source, AheadLimit(MAX_AHEAD, clock.dt_ns))
        self.writer = WriterPin(source)  # the one measurement writer obeyed
        self.estimator = controller if isinstance(controller, ScreenedEstimator) else None
        self.law = controller if self.estimator is None else self.estimator.inner.law  # the state-feedback law
        self.reporter = self.law if isinstance(self.law, ReportsGainPath) else None
        # (isinstance checks only that the attribute exists)
        self.preparer = self.law if isinstance(self.law, PreparesAhead) and callable(self.law.prepare) else None
        self.prepare_sum = 0.0  # s spent preparing, after the commands
        self.linear_steps: Counter[GainPath] = Counter()
        self.steps = 0
        self.deadline_misses = 0
        self.step_last = self.step_max = self.step_sum = 0.0

    def on_measurement(self, stamp_ns: int, m: Vector) -> Vector | None:
        """The force written for m[k] (stamp t_k, N), None if nothing was; InputError when the stamp is off
        the grid, older than the newest or too far ahead of it."""
        self.clock.step(stamp_ns, self.source)
        if self.guard.check(stamp_ns):  # a repeat: the cached command again
            cached = self.safety.cached
            return self.safety.command(stamp_ns, cached[1]) if cached is not None and cached[0] == stamp_ns else None
        t0 = self.timer()
        u = self.safety.command(stamp_ns, self.controller.step(m))
        if self.estimator is not None:
            self.estimator.inner.applied(u)
        self.steps += 1
        if self.reporter is None:
            self.linear_steps[GainPath.LINEAR] += 1
        elapsed = self.timer() - t0
        self.step_last, self.step_max = elapsed, max(self.step_max, elapsed)
        self.step_sum += elapsed
        if elapsed > self.period:
            self.deadline_misses += 1
        if self.preparer is not None:  # the command is out: the next step's state-independent work now
            t1 = self.timer()
            self.preparer.prepare()
            self.prepare_sum += self.timer() - t1
        return u

    @property
    def path(self) -> str:
        """The path of the last step's force ("none" before the first)."""
        if self.reporter is None:
            return str(GainPath.LINEAR) if self.steps else "none"
        last = self.reporter.last_path
        return "none" if last is None else str(last)

    def _solve_percentiles(self) -> dict[str, float]:
        """solve_ms_p50 / solve_ms_p99 of the LMI-MPC's newest SDP solves (absent before the first SDP)."""
        times = [] if self.reporter is None else self.reporter.solve_times_ms()
        if not times:
            return {}
        p50, p99 = np.percentile(times, [50, 99])
        return {"solve_ms_p50": float(p50), "solve_ms_p99": float(p99)}

    def values(self) -> dict[str, object]:
        counts = self.linear_steps if self.reporter is None else self.reporter.path_counts
        return {
            "controller": self.controller.name,
            "steps": self.steps,
            "path": self.path,
            "solve_time_ms": 1e3 * self.step_last,
            "solve_time_max_ms": 1e3 * self.step_max,
            "solve_time_mean_ms": 1e3 * self.step_sum / max(self.steps, 1),
            **({} if self.preparer is None else {"prepare_time_mean_ms": 1e3 * self.prepare_sum / max(self.steps, 1)}),
            "gain_age": 0 if self.reporter is None else self.reporter.gain_age,
            "gain_age_max": 0 if self.reporter is None else self.reporter.gain_age_max,
            "prediction_horizon": 0 if self.reporter is None else self.reporter.prediction_horizon,
            "solver_priority": 0 if self.reporter is None else self.reporter.solver_priority,
            "solver_failed": False if self.reporter is None else self.reporter.solver_failed,
            **self._solve_percentiles(),
            **{f"path_{p}": n for p, n in sorted(counts.items())},
            "deadline_misses": self.deadline_misses,
            **({} if self.estimator is None else self.estimator.values()),
            **self.safety.values(),
            **self.writer.values(),
        }
