"""The plant side in real time: one step per period of wall time, the newest command applied.

The node waits for each deadline t0 + k dt (taking commands and track samples as they arrive) and calls
`tick()`, which completes sample k-1 and returns m[k]:

- the command applied is the newest one held; it is late when it does not answer m[k-1], and replaced
  by zero force when it is older than `command_timeout` (the actuator-side watchdog: a dead controller
  cannot leave a force applied). Its age counts from when the measurement it answers went out, not from
  when the command was taken: a sim the host descheduled takes the commands queued meanwhile only when it
  runs again, and those answer measurements that may be long gone. Each stretch of such zero-force ticks
  is an outage (the controller died, stalled, or the network between it and the sim was cut), counted
  in `command_outages`, the longest in `command_outage_max_s` (its ticks times dt);
- a late command whose m[k-1] went out more than SIM_BEHIND periods after its deadline (the sim itself
  was stalled) is also counted in `late_commands_sim_behind`;
- w[k-1] missing: the last sample is held for at most `track_hold` samples (counted in `late_track`);
  beyond that the run stops with a fault: the plant is never driven by a held value silently;
- a stall (the sim itself stopped: SIGSTOP, a host pause) of more than `max_lag` behind its schedule is not
  caught up in a burst: the schedule restarts from the current time (t0 moves by the lag, counted in
  `stalls` and `stall_time_s`), so the plant pauses with the sim; the first tick after it applies zero
  force (its newest command is older than `command_timeout`) and the loop resumes with fresh commands.
  A lag up to `max_lag` is caught up (ticks back to back, each taking the messages that came);
- the sensor-to-command latency of step j is the receive time of the first command stamped t_j minus the
  time m[j] went out (both on the node's monotonic clock).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from railmpc_core.arrays import Vector
from railmpc_core.loop.plant_run import ZERO, PlantRun, StepOutput

SIM_BEHIND = 0.25  # periods: m[k] published later than this after its deadline means the sim ran behind


@dataclass(frozen=True)
class RealtimeLimits:
    """command_timeout: s of wall time a command stays valid after the measurement it answers went out;
    track_hold: samples w may be held; max_lag: s behind schedule beyond which the schedule restarts from now
    (a stall) instead of catching up."""

    command_timeout: float = 0.01
    track_hold: int = 100
    max_lag: float = 0.05


class RealtimeTicker:
    """See the module docstring. `start(t0)` gives m[0]; `tick()` at each deadline gives m[k] (None at the end)."""

    def __init__(self, run: PlantRun, limits: RealtimeLimits, announce_every: int) -> None:
        self.run, self.limits, self.announce_every = run, limits, announce_every
        self.dt = run.plant.model.dt
        self.t0 = 0.0
        self.newest: tuple[int, Vector, float] | None = None  # (step answered, forces, when its m went out)
        self.w_hold = ZERO.copy()
        self.held = 0  # consecutive samples with the track held
        self.timed_out = 0  # consecutive ticks with the newest command timed out (the current outage)

    def set_command_timeout(self, seconds: float) -> None:
        self.limits = replace(self.limits, command_timeout=seconds)

    def on_track(self, stamp_ns: int, w: Vector) -> list[StepOutput]:
        """Buffer w[j] (nothing to publish: the ticks publish)."""
        self.run.take_track(stamp_ns, w)
        return []

    def on_command(self, stamp_ns: int, forces: Vector, safety: bool, received: float) -> list[StepOutput]:
        """A command (or a safety zero) received at monotonic time `received`, held for the next tick;
        InputError if it is rejected."""
        run = self.run
        j = run.command_step(stamp_ns)
        if safety:
            run.counters.safety_zeros += 1
        self.newest = (j, forces, run.pub_time[j])
        if not safety and j < run.n and run.latency[j] != run.latency[j]:  # NaN: the first command for step j
            run.latency[j] = received - run.pub_time[j]
        return []

    def _output(self) -> StepOutput:
        k = self.run.k
        return self.run.output(announce=k % self.announce_every == 0 or k not in self.run.track_buf)

    def start(self, t0: float) -> StepOutput:
        self.t0 = t0
        return self._output()

    def time_left(self, now: float) -> float:
        """Seconds until the next deadline (0 when it has passed; more than a period late is an overrun, more
        than `max_lag` a stall: the schedule restarts from now)."""
        deadline = self.t0 + (self.run.k + 1) * self.dt
        if now < deadline:
            return deadline - now
        lag, c = now - deadline, self.run.counters
        if lag > self.limits.max_lag:
            self.t0 += lag
            c.stalls += 1
            c.stall_time_s += lag
        elif lag > self.dt:
            c.sim_overruns += 1
        return 0.0

    def _timed_out(self) -> None:
        """Count a tick whose newest command timed out: in command_timeouts, and in the outage it belongs to."""
        c = self.run.counters
        c.command_timeouts += 1
        self.timed_out += 1
        c.command_outages += self.timed_out == 1
        c.command_outage_max_s = max(c.command_outage_max_s, self.timed_out * self.dt)

    def tick(self, now: float) -> StepOutput | None:
        """Complete sample j = k-1 with the newest command and w[j]; m[k], or None when the run ends."""
        run, dt = self.run, self.dt
        j = run.k
        c = run.counters
        newest = self.newest
        late = True
        if newest is None or not now - newest[2] <= self.limits.command_timeout:  # (NaN: not valid)
            u = ZERO
            if newest is not None:
                self._timed_out()
        else:
            self.timed_out = 0
            u = newest[1]
            late = newest[0] < j
        if late:
            c.late_commands += 1
            if run.pub_time[j] - (self.t0 + j * dt) > SIM_BEHIND * dt:  # m[j] itself went out late
                c.late_commands_sim_behind += 1
        w = run.track_buf.pop(j, None)
        if w is None:
            c.late_track += 1
            self.held += 1
            if self.held > self.limits.track_hold:
                run.stop(f"no track sample for step {j}: held the last one for {self.limits.track_hold} samples "
                         "(the track node stalled or died)")
                return None
            w = self.w_hold
        else:
            self.held = 0
        self.w_hold = w
        run.advance(u, w)
        if run.k < run.n:
            return self._output()
        run.stop()
        return None
