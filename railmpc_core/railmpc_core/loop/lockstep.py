"""The plant side in lock-step: event driven, deterministic, equal to `railmpc simulate --engine step`.

Step k advances as soon as the run holds both w[k] (from the track node) and the command stamped t_k
(answering m[k]): u[k] and w[k] are applied and m[k+1] goes out. Nothing depends on wall time, so the
same seed gives the same data on any machine. The node calls `on_timer` every few ms of wall time:

- when m[k] has waited `resend_period` it is re-published with the handshake (a best-effort sample may
  have been lost; the controller answers a repeated stamp with its cached command);
- when no command came for `command_timeout` s, zero force is applied for that step (a late command);
- when w[k] did not come for `track_timeout` s although the track node had been sending, the run stops
  with a fault (the track node died or stalled); before its first sample the run waits for it without a
  limit (the nodes may be started by hand, one after the other);
- after 2 s of waiting a warning names what the step waits for (once per step).
"""

from __future__ import annotations

from dataclasses import dataclass

from railmpc_core.arrays import Vector
from railmpc_core.loop.plant_run import ZERO, PlantRun, StepOutput

WAIT_WARNING = 2.0  # s of waiting for one step before the warning


@dataclass(frozen=True)
class LockstepTimeouts:
    """Wall-clock limits, s: command (then zero force for the step), track (then a fault), re-send period."""

    command: float = 30.0
    track: float = 10.0
    resend: float = 0.02


class LockstepStepper:
    """See the module docstring. Every method returns the step outputs to publish, in order."""

    def __init__(self, run: PlantRun, timeouts: LockstepTimeouts, announce_every: int) -> None:
        self.run, self.timeouts, self.announce_every = run, timeouts, announce_every
        self.cmd_for_k: Vector | None = None  # the command stamped t_k
        self.t_waiting = run.now()
        self.t_published = run.now()
        self.warned_at = -1
        self.track_seen = False  # a track sample has arrived: from now on its absence is a fault

    def set_command_timeout(self, seconds: float) -> None:
        self.timeouts = LockstepTimeouts(seconds, self.timeouts.track, self.timeouts.resend)

    def _output(self, resend: bool = False) -> StepOutput:
        run = self.run
        k = run.k
        out = run.output(announce=resend or k % self.announce_every == 0 or k not in run.track_buf)
        self.t_published = run.pub_time[k]
        return out

    def begin(self) -> list[StepOutput]:
        """m[0] (the start gate is open)."""
        self.t_waiting = self.run.now()
        return [self._output()]

    def on_track(self, stamp_ns: int, w: Vector) -> list[StepOutput]:
        self.run.take_track(stamp_ns, w)
        self.track_seen = True
        return self._advance()

    def on_command(self, stamp_ns: int, forces: Vector, safety: bool, received: float) -> list[StepOutput]:
        """A command for step j (`received`: unused, nothing here depends on wall time); InputError if it
        answers no measurement. A safety zero answers no step."""
        run = self.run
        j = run.command_step(stamp_ns)
        if safety:
            run.counters.safety_zeros += 1
            return []  # lock-step waits for the command of step k
        if j == run.k and self.cmd_for_k is None and not run.finished:
            self.cmd_for_k = forces
            return self._advance()
        run.counters.superseded_commands += 1
        return []

    def _advance(self) -> list[StepOutput]:
        run, out = self.run, []
        while not run.finished and self.cmd_for_k is not None and run.k in run.track_buf:
            u, w = self.cmd_for_k, run.track_buf.pop(run.k)
            self.cmd_for_k = None
            run.advance(u, w)
            self.t_waiting = run.now()
            if run.k < run.n:
                out.append(self._output())
            else:
                run.stop()
        return out

    def on_timer(self, gate_open: bool) -> tuple[list[StepOutput], str | None]:
        """Re-sends, timeouts and faults due now; the outputs and a warning to log (or None)."""
        run = self.run
        if run.finished or (run.k == 0 and run.t_first is None and not gate_open):
            return [], None
        now = run.now()
        waited = now - self.t_waiting
        if self.cmd_for_k is None and run.t_first is not None and waited > self.timeouts.command:
            run.counters.late_commands += 1
            run.counters.command_timeouts += 1
            self.cmd_for_k = ZERO.copy()
            return self._advance(), None
        if run.published_k < run.k:  # m[0] held by the start gate until now: its first publication
            return self.begin(), None
        if self.track_seen and run.k not in run.track_buf and waited > self.timeouts.track:
            run.stop(f"no track sample for step {run.k} within {self.timeouts.track:g} s (the track node stopped "
                     "sending)")
            return [], None
        out = []
        if now - self.t_published > self.timeouts.resend:
            run.counters.resends += 1
            out.append(self._output(resend=True))
        return out, self._warning(waited)

    def _warning(self, waited: float) -> str | None:
        run = self.run
        if waited <= WAIT_WARNING or self.warned_at == run.k:
            return None
        self.warned_at = run.k
        missing = [what for what, ok in (("command", self.cmd_for_k is not None), ("track", run.k in run.track_buf))
                   if not ok]
        return f"lock-step: step {run.k} waits for {' and '.join(missing)} (re-sending)"

