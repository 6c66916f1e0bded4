"""The lock-step plant side (LockstepStepper) without DDS: it equals the core's step simulation to the bit,
and its handshake, re-sends, timeouts and stale-input accounting behave as the sim node documents."""

from __future__ import annotations

import numpy as np
import pytest
from railmpc_core.controllers.factory import make_controller
from railmpc_core.loop.lockstep import LockstepStepper, LockstepTimeouts
from railmpc_core.loop.samples import InputError
from railmpc_core.params import load_params
from railmpc_core.simulate import simulate
from railmpc_core.track import make_track
from railmpc_core.vehicle import discrete_model

from .conftest import FakeClock, plant_run

DT_NS = 1_000_000


def stepper(clock: FakeClock, duration: float = 0.01, **timeouts: float) -> LockstepStepper:
    return LockstepStepper(plant_run("lockstep", duration, clock), LockstepTimeouts(**timeouts), announce_every=4)


@pytest.mark.parametrize("name", ["passive", "skyhook", "mpc"])
def test_a_run_fed_sample_by_sample_equals_the_step_simulation_to_the_bit(name: str, clock: FakeClock) -> None:
    """The track samples arrive ahead (as the track node sends them) and each command answers the newest
    measurement: the reference is `railmpc simulate --engine step` on the same track."""
    p = load_params()
    track = make_track("random", p, 0.5, 3)
    reference = simulate(make_controller(name, p), discrete_model(p), track, "step")
    s = stepper(clock, 0.5)
    controller = make_controller(name, p)
    controller.reset()
    w = track.inputs()
    pending = s.begin()
    for k in range(8):
        s.on_track(k * DT_NS, w[k])
    while pending:
        out = pending.pop()
        if out.k + 8 < len(w):
            s.on_track((out.k + 8) * DT_NS, w[out.k + 8])
        pending = s.on_command(out.stamp_ns, controller.step(out.measurement), False, clock())
    run = s.run
    assert run.finished and run.fault is None and run.k == len(w)
    assert np.array_equal(run.m_rec, reference.measurements) and np.array_equal(run.u_rec, reference.forces)
    assert np.array_equal(run.w_rec, reference.inputs)


def test_a_step_waits_for_both_its_track_sample_and_its_command(clock: FakeClock) -> None:
    s = stepper(clock)
    (m0,) = s.begin()
    assert m0.k == 0 and m0.announce, "step 0 announces itself: the track node is paced by it"
    assert s.on_command(0, np.array([1.0, 2.0]), False, clock()) == []
    (m1,) = s.on_track(0, np.zeros(2))
    assert m1.k == 1 and m1.announce, "w[1] missing: step 1 asks the track node for it"
    np.testing.assert_array_equal(s.run.u_rec[0], [1.0, 2.0])


def test_repeats_and_safety_zeros_answer_no_step_and_are_counted(clock: FakeClock) -> None:
    s = stepper(clock)
    s.begin()
    s.on_track(0, np.zeros(2))
    s.on_track(DT_NS, np.zeros(2))
    assert s.on_command(0, np.zeros(2), True, clock()) == [], "a safety zero is not the command of step 0"
    assert len(s.on_command(0, np.ones(2), False, clock())) == 1
    assert s.on_command(0, np.ones(2), False, clock()) == [], "step 0 is done: a second command for it"
    s.on_track(0, np.zeros(2))  # a re-sent sample for a step already taken
    c = s.run.counters
    assert (c.safety_zeros, c.superseded_commands, c.stale_track) == (1, 1, 1)


def test_commands_that_answer_no_measurement_are_rejected(clock: FakeClock) -> None:
    s = stepper(clock)
    s.begin()
    for stamp, text in ((5 * DT_NS, "answers no measurement yet"), (DT_NS // 2, "not on the 1000000 ns sample grid")):
        with pytest.raises(InputError, match=text):
            s.on_command(stamp, np.zeros(2), False, clock())
    assert s.run.k == 0


def test_a_waiting_step_is_resent_then_given_zero_force_after_the_command_timeout(clock: FakeClock) -> None:
    s = stepper(clock, command=5.0, resend=0.02)
    s.begin()
    s.on_track(0, np.zeros(2))
    s.on_track(DT_NS, np.zeros(2))
    s.on_command(0, np.ones(2), False, clock())  # step 0 done: m[1] out, its command never comes
    clock.advance(0.03)
    outputs, warning = s.on_timer(gate_open=True)
    assert [o.k for o in outputs] == [1] and outputs[0].announce and warning is None
    clock.advance(2.5)
    _, warning = s.on_timer(gate_open=True)
    assert warning == "lock-step: step 1 waits for command (re-sending)"
    s.on_track(2 * DT_NS, np.zeros(2))
    clock.advance(3.0)
    outputs, _ = s.on_timer(gate_open=True)
    assert [o.k for o in outputs] == [2], "after 5 s without a command: zero force for step 1"
    assert not s.run.u_rec[1].any() and s.run.counters.late_commands == s.run.counters.command_timeouts == 1


def test_a_track_that_stops_coming_fails_the_run_naming_the_step(clock: FakeClock) -> None:
    s = stepper(clock, track=10.0)
    s.begin()
    clock.advance(60.0)
    assert s.on_timer(gate_open=True)[1] == "lock-step: step 0 waits for command and track (re-sending)"
    assert not s.run.finished, "before the first track sample the run waits for the track node"
    s.on_track(0, np.zeros(2))
    s.on_command(0, np.zeros(2), False, clock())  # step 0 done; w[1] never comes
    clock.advance(9.0)
    s.on_timer(gate_open=True)
    assert not s.run.finished
    clock.advance(1.5)
    s.on_timer(gate_open=True)
    assert s.run.finished and s.run.fault == "no track sample for step 1 within 10 s (the track node stopped sending)"


def test_step_0_waits_for_the_start_gate(clock: FakeClock) -> None:
    s = stepper(clock)
    assert s.on_timer(gate_open=False) == ([], None)
    outputs, _ = s.on_timer(gate_open=True)
    assert [o.k for o in outputs] == [0]
