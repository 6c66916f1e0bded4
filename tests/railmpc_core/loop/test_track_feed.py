"""The track node's logic (TrackFeeder): it follows the sim's run, paced by the step handshake."""

from __future__ import annotations

import numpy as np
import pytest
from railmpc_core.errors import ConfigError
from railmpc_core.loop.handshake import RunDescriptor
from railmpc_core.loop.samples import InputError, SampleClock
from railmpc_core.loop.track_feed import TrackFeeder

CLOCK = SampleClock(1_000_000)
RUN = RunDescriptor("lockstep", 20, "0123abcd")


def track(n: int) -> np.ndarray:
    return np.column_stack([np.arange(n), -np.arange(n)]).astype(float)


def feeder(steps: int | None = None, lookahead: int = 4) -> TrackFeeder:
    return TrackFeeder(track, "0123abcd", steps, lookahead, CLOCK, "/railmpc/step")


def test_the_track_is_made_for_the_sims_number_of_steps_and_sent_ahead_of_it() -> None:
    f = feeder()
    first = f.on_step(0, RUN.encode(), gate_open=True)
    assert [k for k, _ in first] == [0, 1, 2, 3, 4] and f.samples == 20
    np.testing.assert_array_equal(first[4][1], track(20)[4])
    assert [k for k, _ in f.on_step(CLOCK.stamp(3), RUN.encode(), True)] == [5, 6, 7]
    assert f.sent == 7


def test_samples_wait_for_the_start_gate_and_a_repeated_step_resends_what_may_be_lost() -> None:
    f = feeder()
    assert f.on_step(0, RUN.encode(), gate_open=False) == []
    assert [k for k, _ in f.on_step(0, RUN.encode(), gate_open=True)] == [0, 1, 2, 3, 4]
    again = f.on_step(0, RUN.encode(), gate_open=True)
    assert [k for k, _ in again] == [0, 1, 2, 3, 4] and f.resent == 5
    np.testing.assert_array_equal(again[2][1], [2.0, -2.0])


def test_the_last_sample_is_the_runs_last() -> None:
    f = feeder(lookahead=8)
    sent = [k for j in range(0, 20, 4) for k, _ in f.on_step(CLOCK.stamp(j), RUN.encode(), True)]
    assert sent == list(range(20))


def test_a_sim_with_another_vehicle_or_duration_is_refused_naming_both_values() -> None:
    with pytest.raises(ConfigError, match="fingerprint ffffffff.* differ from this node's \\(0123abcd\\)"):
        feeder().on_step(0, RunDescriptor("lockstep", 20, "ffffffff").encode(), True)
    with pytest.raises(ConfigError, match="gives 2000 steps, the sim's 20"):
        feeder(steps=2000).on_step(0, RUN.encode(), True)
    assert feeder(steps=20).on_step(0, RUN.encode(), True)  # an explicit duration that agrees


def test_no_message_can_switch_the_run_or_skip_ahead_of_a_lockstep_sim() -> None:
    f = feeder()
    f.on_step(0, RUN.encode(), True)
    for text in ("realtime steps=20 vehicle=0123abcd", "lockstep steps=21 vehicle=0123abcd", "fast"):
        with pytest.raises(InputError) as err:
            f.on_step(CLOCK.stamp(1), text, True)
        assert err.value.kind == "names"
    with pytest.raises(InputError, match="beyond the samples sent") as err:
        f.on_step(CLOCK.stamp(9), RUN.encode(), True)
    assert err.value.kind == "stamp" and f.sent == 4
    with pytest.raises(InputError, match="not on the 1000000 ns sample grid"):
        f.on_step(CLOCK.stamp(1) + 1, RUN.encode(), True)


def test_a_descriptor_round_trips_and_a_malformed_one_is_refused() -> None:
    assert RunDescriptor.parse(RUN.encode(), "s") == RUN
    for text in ("", "lockstep", "lockstep steps=x vehicle=a", "lockstep steps=2 vehicle=", "turbo steps=2 vehicle=a",
                 "lockstep steps=2 vehicle=a extra=1"):
        with pytest.raises(InputError, match="is not 'MODE steps=N vehicle=FINGERPRINT'"):
            RunDescriptor.parse(text, "s")
