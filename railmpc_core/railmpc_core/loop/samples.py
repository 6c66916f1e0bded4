"""The sample grid and the faults a per-step input can have, without ROS.

Every per-step value in the graph is stamped t_k = k dt in integer nanoseconds (the stamp is the step
index on the wire). `SampleClock` maps stamps to step indices and back, `StampGuard` keeps a stream's
stamps in order, `InputError` is the one error a rejected input raises (the ROS contract's
``MessageError`` is this class), and `Rejections` counts them by kind for diagnostics.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from railmpc_core.graph import NS_PER_S, to_ns

# The kinds of fault an input can have; diagnostics count rejections under these names.
# "writer": from a publisher other than the stream's pinned writer (railmpc_core.loop.guard.WriterPin).
KINDS = ("type", "names", "length", "non_finite", "stamp", "out_of_order", "stale", "writer")


class InputError(ValueError):
    """An input (a message, or a value to be published) that breaks the contract.

    `source` is the topic (or node/parameter) it came from, `kind` one of KINDS, and the text names
    the offending value.
    """

    def __init__(self, source: str, kind: str, detail: str) -> None:
        assert kind in KINDS, kind
        super().__init__(f"{source}: {detail}")
        self.source = source
        self.kind = kind
        self.detail = detail


def stamp_to_ns(sec: int, nanosec: int, source: str = "stamp") -> int:
    """A (sec, nanosec) time stamp as integer nanoseconds (must be >= 0 with nanosec < 1 s)."""
    if sec < 0 or not 0 <= nanosec < NS_PER_S:
        raise InputError(source, "stamp", f"stamp {sec} s + {nanosec} ns is not a valid time")
    return to_ns(sec, nanosec)


@dataclass(frozen=True)
class SampleClock:
    """Sample k <-> stamp t_k = k * dt_ns (integer nanoseconds, exact)."""

    dt_ns: int

    @classmethod
    def from_seconds(cls, dt: float) -> SampleClock:
        dt_ns = int(round(dt * NS_PER_S))
        if dt_ns <= 0 or abs(dt_ns - dt * NS_PER_S) > 1e-6 * dt * NS_PER_S:
            raise InputError("sample_time", "stamp", f"sample time {dt!r} s is not a positive whole number of ns")
        return cls(dt_ns)

    @property
    def dt(self) -> float:
        """The sample time, s."""
        return self.dt_ns / NS_PER_S

    def stamp(self, k: int) -> int:
        return k * self.dt_ns

    def step(self, stamp_ns: int, source: str) -> int:
        """The sample index of a stamp; a stamp between samples is a contract error."""
        k, rest = divmod(stamp_ns, self.dt_ns)
        if rest:
            raise InputError(source, "stamp", f"stamp {stamp_ns} ns is not on the {self.dt_ns} ns sample grid")
        return k


@dataclass(frozen=True)
class AheadLimit:
    """How far ahead of the newest stamp a stream may jump: `samples` of `dt_ns`, plus the wall time since
    the newest stamp came (`now`, monotonic s) converted to samples, times 2 (a stream that was cut off for
    a while resumes where its sender is now; a single message far in the future is not adopted)."""

    samples: int
    dt_ns: int
    now: Callable[[], float] = time.monotonic

    def bound(self, newest: int, since: float) -> int:
        """The largest acceptable stamp, ns, when the newest accepted one is `newest` (received at `since`)."""
        elapsed = max(self.now() - since, 0.0)
        return newest + self.samples * self.dt_ns + int(2 * elapsed * NS_PER_S)


class StampGuard:
    """Stamps on one stream must not go backwards: equal = a repeat (allowed, reported), older = rejected.

    With `ahead`, a stamp beyond `AheadLimit.bound` of the newest (t = 0 before the first: every run starts
    there) is rejected too (kind "stamp") and does not become the reference, so one message stamped far in
    the future cannot make the stream's later, genuine stamps look out of order."""

    def __init__(self, source: str, ahead: AheadLimit | None = None) -> None:
        self.source, self.ahead = source, ahead
        self.newest: int | None = None
        self.since = ahead.now() if ahead is not None else 0.0

    def check(self, stamp_ns: int) -> bool:
        """True when `stamp_ns` repeats the newest stamp, False when it is newer; raises when older or too far
        ahead."""
        if self.newest is not None and stamp_ns < self.newest:
            raise InputError(
                self.source, "out_of_order", f"stamp {stamp_ns} ns is older than the newest seen ({self.newest} ns)"
            )
        if self.ahead is not None:
            bound = self.ahead.bound(self.newest or 0, self.since)
            if stamp_ns > bound:
                raise InputError(self.source, "stamp", f"stamp {stamp_ns} ns is beyond the next expected samples "
                                 f"(newest {self.newest} ns, at most {bound} ns): not adopted")
            self.since = self.ahead.now()
        repeat = stamp_ns == self.newest
        self.newest = stamp_ns
        return repeat


class Logger(Protocol):
    def warning(self, message: str) -> Any: ...


@dataclass
class Rejections:
    """Rejected inputs counted by kind (and by source); the first of each (source, kind) is logged."""

    logger: Logger | None = None
    by_kind: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    by_topic: dict[str, int] = field(default_factory=dict)

    def note(self, error: InputError) -> None:
        key = f"{error.source}:{error.kind}"
        first = key not in self.by_topic
        self.by_kind[error.kind] = self.by_kind.get(error.kind, 0) + 1
        self.by_topic[key] = self.by_topic.get(key, 0) + 1
        if first and self.logger is not None:
            self.logger.warning(f"rejected: {error} (further '{error.kind}' faults on {error.source} are only counted)")

    @property
    def total(self) -> int:
        return sum(self.by_kind.values())

    def as_values(self) -> dict[str, int]:
        """Diagnostics key/values: rejected_total, rejected_<kind>, rejected[<source>:<kind>]."""
        out = {"rejected_total": self.total}
        out.update({f"rejected_{k}": n for k, n in self.by_kind.items()})
        out.update({f"rejected[{k}]": n for k, n in sorted(self.by_topic.items())})
        return out
