"""The sample grid, stamp order and rejection counts (railmpc_core.loop.samples), without ROS."""

from __future__ import annotations

import pytest
from railmpc_core.loop.samples import KINDS, AheadLimit, InputError, Rejections, SampleClock, StampGuard, stamp_to_ns


def test_the_clock_maps_stamps_to_steps_and_refuses_stamps_between_samples() -> None:
    clock = SampleClock.from_seconds(0.001)
    assert clock.dt_ns == 1_000_000 and clock.stamp(1234) == 1_234_000_000 and clock.step(1_234_000_000, "t") == 1234
    with pytest.raises(InputError, match="not on the 1000000 ns sample grid") as err:
        clock.step(1_234_000_001, "/railmpc/track")
    assert err.value.kind == "stamp" and err.value.source == "/railmpc/track"
    with pytest.raises(InputError, match="not a positive whole number of ns"):
        SampleClock.from_seconds(1e-10)


def test_a_guard_allows_repeats_and_newer_stamps_and_rejects_older_ones() -> None:
    guard = StampGuard("/railmpc/vehicle")
    assert guard.check(5) is False and guard.check(5) is True and guard.check(6) is False
    with pytest.raises(InputError, match="older than the newest seen") as err:
        guard.check(4)
    assert err.value.kind == "out_of_order" and guard.newest == 6


def test_stamps_are_whole_nanoseconds_from_valid_times() -> None:
    assert stamp_to_ns(3, 123, "s") == 3_000_000_123
    for sec, nanosec in ((-1, 0), (0, 1_000_000_000)):
        with pytest.raises(InputError, match="not a valid time"):
            stamp_to_ns(sec, nanosec, "s")


class _Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, message: str) -> None:
        self.lines.append(message)


def test_rejections_are_counted_and_logged_once_per_kind() -> None:
    log = _Log()
    r = Rejections(log)
    for _ in range(5):
        r.note(InputError("/railmpc/track", "non_finite", "x"))
    r.note(InputError("/railmpc/track", "names", "y"))
    r.note(InputError("/railmpc/actuator", "names", "z"))
    assert r.total == 7 and r.by_kind["non_finite"] == 5 and r.by_kind["names"] == 2
    assert len(log.lines) == 3
    values = r.as_values()
    assert values["rejected[/railmpc/track:non_finite]"] == 5 and values["rejected_total"] == 7
    assert set(KINDS) <= {k.removeprefix("rejected_") for k in values}


def test_a_stamp_far_ahead_is_rejected_and_not_adopted_but_a_stream_resumes_after_an_outage() -> None:
    class Wall:
        t = 10.0

        def __call__(self) -> float:
            return self.t

    wall = Wall()
    guard = StampGuard("/railmpc/vehicle", AheadLimit(100, 1_000_000, wall))
    with pytest.raises(InputError, match="beyond the next expected samples"):
        guard.check(101_000_000)  # before the first: the run starts at t = 0
    assert guard.check(0) is False and guard.check(1_000_000) is False
    with pytest.raises(InputError, match="not adopted") as err:
        guard.check(100_000 * 1_000_000_000)  # t = 100 000 s
    assert err.value.kind == "stamp" and guard.newest == 1_000_000
    assert guard.check(2_000_000) is False, "the genuine stream goes on"
    wall.t += 2.0  # a 2 s outage: the stream resumes where its sender is now, 2000 samples on
    assert guard.check(2_002_000_000) is False
