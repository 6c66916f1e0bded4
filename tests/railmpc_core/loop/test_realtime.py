"""The real-time plant side (RealtimeTicker) without DDS: which command each tick applies, what counts as
late, the actuator-side command timeout, the bounded hold of a missing track sample, and latency."""

from __future__ import annotations

import numpy as np
import pytest
from railmpc_core.loop.realtime import RealtimeLimits, RealtimeTicker

from .conftest import FakeClock, plant_run

DT, DT_NS = 0.001, 1_000_000


def ticker(clock: FakeClock, duration: float = 0.05, **limits: float) -> RealtimeTicker:
    t = RealtimeTicker(plant_run("realtime", duration, clock), RealtimeLimits(**limits), announce_every=4)  # type: ignore[arg-type]
    for k in range(t.run.n):
        t.on_track(k * DT_NS, np.full(2, 0.01 * k))
    return t


def test_each_tick_applies_the_command_answering_the_previous_measurement(clock: FakeClock) -> None:
    t = ticker(clock)
    m0 = t.start(clock())
    clock.advance(0.0002)
    t.on_command(m0.stamp_ns, np.array([5.0, 6.0]), False, clock())
    assert t.run.latency[0] == pytest.approx(0.0002)
    clock.advance(0.0008)
    assert t.time_left(clock()) == 0.0
    m1 = t.tick(clock())
    assert m1 is not None and m1.k == 1
    np.testing.assert_array_equal(t.run.u_rec[0], [5.0, 6.0])
    np.testing.assert_array_equal(t.run.w_rec[0], [0.0, 0.0])
    assert t.run.counters.late_commands == 0


def test_an_older_command_is_applied_but_late_and_a_stale_one_gives_zero_force(clock: FakeClock) -> None:
    t = ticker(clock, command_timeout=0.01)
    t.start(clock())
    t.on_command(0, np.array([1.0, 1.0]), False, clock())
    clock.advance(DT)
    t.tick(clock())  # sample 0: answered in time
    clock.advance(DT)
    t.tick(clock())  # sample 1: the newest command answers m[0]: applied, late
    np.testing.assert_array_equal(t.run.u_rec[1], [1.0, 1.0])
    assert t.run.counters.late_commands == 1
    clock.advance(0.02)
    t.tick(clock())  # 22 ms after it arrived: the actuator-side watchdog gives zero force
    assert not t.run.u_rec[2].any() and t.run.counters.command_timeouts == 1


def test_each_stretch_of_timed_out_ticks_is_one_outage_and_the_longest_is_kept(clock: FakeClock) -> None:
    t = ticker(clock, duration=0.1, command_timeout=0.0105)
    t.start(clock())
    for stretch in (0, 30, 0, 12, 0):  # ticks with no fresh command; 0: a command every tick
        for _ in range(max(stretch, 3)):
            if not stretch:
                t.on_command(t.run.clock.stamp(t.run.k), np.ones(2), False, clock())
            clock.advance(DT)
            t.tick(clock())
    c = t.run.counters
    # a command stays valid 10.5 ms; its age at the n-th tick after the last one is n + 1 ms: 30 ticks
    # without one zero 21 (ages 11-31 ms), 12 ticks zero 3 (ages 11-13 ms)
    assert (c.command_outages, c.command_timeouts) == (2, 21 + 3)
    assert c.command_outage_max_s == pytest.approx(21 * DT)


def test_a_late_command_after_the_sim_itself_ran_behind_is_counted_apart(clock: FakeClock) -> None:
    t = ticker(clock)
    t.start(clock())
    t.on_command(0, np.zeros(2), False, clock())
    clock.advance(0.005)  # the sim stalled: m[1] goes out 4 ms after its deadline
    assert t.time_left(clock()) == 0.0 and t.run.counters.sim_overruns == 1
    t.tick(clock())
    clock.advance(0.0001)
    t.tick(clock())  # sample 1's command did not come: late, and m[1] itself went out late
    c = t.run.counters
    assert c.late_commands == c.late_commands_sim_behind == 1


def test_a_missing_track_sample_is_held_for_at_most_track_hold_samples_then_the_run_fails(clock: FakeClock) -> None:
    t = RealtimeTicker(plant_run("realtime", 0.05, clock), RealtimeLimits(track_hold=3), announce_every=4)
    t.on_track(0, np.array([0.2, 0.1]))
    t.start(clock())
    for k in range(4):
        assert t.tick(clock()) is not None, f"sample {k}"
    np.testing.assert_array_equal(t.run.w_rec[3], [0.2, 0.1])
    assert t.run.counters.late_track == 3
    assert t.tick(clock()) is None and t.run.finished
    assert t.run.fault == "no track sample for step 4: held the last one for 3 samples (the track node stalled or died)"


def test_the_run_ends_after_its_last_sample(clock: FakeClock) -> None:
    t = ticker(clock, duration=0.003)
    t.start(clock())
    outputs = [t.tick(clock()) for _ in range(3)]
    assert [o.k if o else None for o in outputs] == [1, 2, None]
    assert t.run.finished and t.run.fault is None and t.run.k == 3


def test_after_a_stall_the_schedule_restarts_from_now_and_the_loop_takes_fresh_commands(clock: FakeClock) -> None:
    t = ticker(clock, duration=0.05, command_timeout=0.01)
    t.start(clock())
    t.on_command(0, np.array([3.0, 3.0]), False, clock())
    clock.advance(DT)
    t.tick(clock())
    clock.advance(4.0)  # SIGSTOP ... SIGCONT
    assert t.time_left(clock()) == 0.0
    c = t.run.counters
    assert c.stalls == 1 and c.stall_time_s == pytest.approx(4.0 - DT) and c.sim_overruns == 0
    assert t.time_left(clock()) == 0.0, "the next deadline is now, not 4000 periods ago"
    out = t.tick(clock())
    assert out is not None and not t.run.u_rec[1].any(), "the 4 s old command is not applied"
    assert t.time_left(clock()) == pytest.approx(DT), "one period to the next tick: no catch-up burst"
    t.on_command(out.stamp_ns, np.array([7.0, 7.0]), False, clock())
    clock.advance(DT)
    t.tick(clock())
    np.testing.assert_array_equal(t.run.u_rec[2], [7.0, 7.0])


def test_the_actuator_side_clamps_slews_and_obeys_the_estop_whoever_commands(clock: FakeClock) -> None:
    t = ticker(clock, duration=0.05)
    t.start(clock())
    for k, forces in enumerate(([1e6, -1e6], [1e6, -1e6])):
        t.on_command(k * DT_NS, np.array(forces), False, clock())
        clock.advance(DT)
        t.tick(clock())
    np.testing.assert_array_equal(t.run.u_rec[:2], [[20e3, -20e3], [40e3, -40e3]])  # 2e7 N/s, 1 ms
    t.run.actuator.estop(True)
    t.on_command(2 * DT_NS, np.array([1e3, 1e3]), False, clock())
    clock.advance(DT)
    t.tick(clock())
    assert not t.run.u_rec[2].any()


def test_a_command_taken_late_is_as_old_as_the_measurement_it_answers(clock: FakeClock) -> None:
    """The sim descheduled for 15 ms takes, when it runs again, the command that answered m[1] while it was
    away: just received, but the state it was computed from is 15 ms old, past the 10 ms command_timeout, so
    the catch-up ticks apply zero force, not that command."""
    t = ticker(clock, command_timeout=0.01)
    t.start(clock())
    t.on_command(0, np.array([2.0, 2.0]), False, clock())
    clock.advance(DT)
    m1 = t.tick(clock())
    assert m1 is not None
    clock.advance(0.015)  # descheduled; the command for m[1] waited in the queue
    t.on_command(m1.stamp_ns, np.array([9.0, 9.0]), False, clock())
    assert t.time_left(clock()) == 0.0
    t.tick(clock())  # a catch-up tick: sample 1
    assert not t.run.u_rec[1].any() and t.run.counters.command_timeouts == 1
    np.testing.assert_array_equal(t.run.u_rec[0], [2.0, 2.0])
