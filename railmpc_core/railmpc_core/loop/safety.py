"""The safety layer every actuator driver sits behind: clamp, slew-rate limit, watchdog, latched e-stop.

`SafeActuator.command(stamp_ns, forces)` is the only way the controller node reaches an actuator driver
(any object with the `ForceSink` methods; the controller node's drivers derive from
controller_node.drivers.base.ActuatorDriver):

1. a command that is not two finite numbers is refused (counted; zero force is written instead);
2. while the emergency stop is latched, zero force is written whatever was asked;
3. each force is clamped to [-max_force, max_force] (N);
4. the change from the previous output is limited to max_slew_rate * (t_k - t_prev) (N/s; t from the
   stamps, i.e. sample time, so a lock-step run is deterministic); where there is no previous command to
   measure from (the first one, the first after a watchdog zero or an e-stop) the gap is one sample dt,
   so the force ramps up from zero; a value inside the limits passes through unchanged to the bit;
5. a repeated stamp (the sim re-asked for step k) re-sends the output already computed for it.

The watchdog is a thread of its own (so it still runs when the control loop hangs in Python code): when
no fresh command came for `watchdog_timeout` seconds of wall time, it writes zero force once (a
*safety* write, stamp SAFETY_STAMP) and counts a trip; the next fresh command then slews up from zero
(in real time; in lock-step the sim never applies a safety zero, so the slew reference stays put).
The emergency stop (`engage_estop`) writes zero at once and latches until `reset_estop`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from railmpc_core.arrays import Vector
from railmpc_core.graph import NS_PER_S

SAFETY_STAMP = -1  # the stamp passed to write_forces for a safety zero (watchdog, e-stop)
ZERO = np.zeros(2)


class ForceSink(Protocol):
    """What the safety layer needs of an actuator driver (the life cycle is the driver's own)."""

    def activate(self) -> None: ...
    def write_forces(self, stamp_ns: int, forces: Vector) -> None: ...
    def emergency_stop(self) -> None: ...
    def release_estop(self) -> None: ...
    def deactivate(self) -> None: ...


@dataclass
class SafetyLimits:
    max_force: float = 50e3  # N, per actuator
    max_slew_rate: float = 2e7  # N/s
    watchdog_timeout: float = 0.01  # s of wall time without a fresh command

    def check(self) -> None:
        for name in ("max_force", "max_slew_rate", "watchdog_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"safety limit {name} = {v!r} must be positive and finite")


class SafeActuator:
    def __init__(
        self,
        driver: ForceSink,
        limits: SafetyLimits,
        logger: Any = None,
        clock: Callable[[], float] = time.monotonic,
        safety_zero_applied: bool = True,
        dt: float = 1e-3,
    ) -> None:
        """dt: the sample period (s), the slew gap when there is no previous command to measure from."""
        limits.check()
        self.dt_ns = int(round(dt * NS_PER_S))
        # False in lock-step: the lock-step sim never applies a safety zero (it waits for the step's command),
        # so the slew reference stays the last command and the data do not depend on wall time.
        self.safety_zero_applied = safety_zero_applied
        self.driver = driver
        self.limits = limits
        self.logger = logger
        self.clock = clock
        self.lock = threading.RLock()
        self.latched = False
        self.latched_at = 0.0
        self.active = False
        self.prev_stamp: int | None = None
        self.prev_out: Vector = ZERO.copy()  # what the actuator holds now
        self.cached: tuple[int, Vector] | None = None  # (stamp, output) of the last fresh command
        self.last_fresh: float | None = None
        self.tripped = False
        self.counters = dict.fromkeys(
            ("commands", "repeats", "clamped", "slew_limited", "refused", "watchdog_trips", "estops"), 0
        )
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ---- life cycle ------------------------------------------------------------------------------
    def start(self) -> None:
        self.driver.activate()
        self.active = True
        self._thread = threading.Thread(target=self._watchdog, name="railmpc-watchdog", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        with self.lock:
            if self.active:
                self.active = False
                self.driver.deactivate()

    def set_limits(self, **values: float) -> None:
        with self.lock:
            new = SafetyLimits(**{**self.limits.__dict__, **values})
            new.check()
            self.limits = new

    # ---- commands --------------------------------------------------------------------------------
    def command(self, stamp_ns: int, forces: Any) -> Vector:
        """Write the safe version of `forces` (N) answering the measurement stamped `stamp_ns`; return it."""
        with self.lock:
            self.last_fresh = self.clock()
            self.tripped = False
            u = np.asarray(forces, dtype=np.float64)
            if u.shape != (2,) or not np.isfinite(u).all():
                self.counters["refused"] += 1
                if self.logger is not None and self.counters["refused"] == 1:
                    self.logger.error(f"safety: refused controller output {forces!r} (not two finite forces); zero")
                out = ZERO.copy()
            elif self.latched:
                out = ZERO.copy()
            elif self.cached is not None and self.cached[0] == stamp_ns:
                self.counters["repeats"] += 1
                out = self.cached[1]
            else:
                out = self._limit(stamp_ns, u)
            self.counters["commands"] += 1
            self.cached = (stamp_ns, out)
            self.prev_stamp, self.prev_out = stamp_ns, out
            self.driver.write_forces(stamp_ns, out)
            return out

    def _limit(self, stamp_ns: int, u: Vector) -> Vector:
        lim = self.limits
        out = u
        if np.abs(u).max() > lim.max_force:
            out = np.clip(u, -lim.max_force, lim.max_force)
            self.counters["clamped"] += 1
        gap_ns = self.dt_ns if self.prev_stamp is None else stamp_ns - self.prev_stamp
        if gap_ns > 0:
            step = lim.max_slew_rate * gap_ns * 1e-9  # N; gap in ns
            delta = out - self.prev_out
            if np.abs(delta).max() > step:
                out = self.prev_out + np.clip(delta, -step, step)
                self.counters["slew_limited"] += 1
        return out

    def _safety_zero(self) -> None:
        if self.safety_zero_applied:  # the actuator now holds zero: the next command ramps up from it
            self.prev_out, self.prev_stamp = ZERO.copy(), None
        self.driver.write_forces(SAFETY_STAMP, ZERO.copy())

    # ---- emergency stop --------------------------------------------------------------------------
    def engage_estop(self) -> None:
        with self.lock:
            if not self.latched and self.logger is not None:
                self.logger.warning("emergency stop engaged: zero force until reset")
            if not self.latched:
                self.latched_at = time.time()  # wall time: compared with the operator's release file (loop.operator)
            self.latched = True
            self.counters["estops"] += 1
            self.prev_out, self.prev_stamp = ZERO.copy(), None
            self.driver.emergency_stop()

    def reset_estop(self) -> None:
        with self.lock:
            self.latched = False
            self.cached = None
            self.driver.release_estop()
            if self.logger is not None:
                self.logger.info("emergency stop reset")

    # ---- watchdog --------------------------------------------------------------------------------
    def _watchdog(self) -> None:
        idle = 0.001  # poll period while not armed (no command yet, or already tripped)
        pause = idle
        while not self._stop.wait(pause):
            pause = idle
            with self.lock:
                if not self.active or self.last_fresh is None or self.tripped:
                    continue
                timeout = self.limits.watchdog_timeout
                left = self.last_fresh + timeout - self.clock()
                if left > 0:  # sleep until the newest command would expire
                    pause = left + 50e-6
                else:
                    self.tripped = True
                    self.counters["watchdog_trips"] += 1
                    if self.logger is not None and self.counters["watchdog_trips"] == 1:
                        self.logger.warning(f"watchdog: no fresh command for {timeout * 1e3:g} ms, zero force")
                    self._safety_zero()

    def values(self) -> dict[str, object]:
        return {**self.counters, "estop_latched": self.latched, "watchdog_tripped": self.tripped}
