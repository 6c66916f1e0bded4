"""The controller side of estimated state: the readings of one sample assembled from their messages.

`SensorFrames` gathers the readings s[k] of stamp t_k from their messages (one per accelerometer and one
for the deflections, each carrying some sensors of the set). A frame is complete when every message of
its stamp came in, good or bad; a bad message (rejected by the contract, e.g. a NaN) leaves NaN in its
slots. In real time a message of a newer stamp also closes an older incomplete frame (a dropout: the
missing slots are NaN too).
The frame then goes to the screened estimator (railmpc_core.controllers.estimated.ScreenedEstimator).
"""

from __future__ import annotations

import numpy as np

from railmpc_core.arrays import Vector


class SensorFrames:
    """Readings by stamp: `slots[i]` are the indices into s[k] that message i carries."""

    def __init__(self, slots: tuple[tuple[int, ...], ...]) -> None:
        self.slots = slots
        self.n = sum(len(s) for s in slots)
        self.pending: dict[int, tuple[Vector, set[int]]] = {}
        self.dropouts = 0
        self.newest_done = -1

    def _frame(self, stamp_ns: int) -> tuple[Vector, set[int]]:
        if stamp_ns not in self.pending:
            self.pending[stamp_ns] = (np.full(self.n, np.nan), set())
        return self.pending[stamp_ns]

    def add(self, stamp_ns: int, message: int, values: Vector | None) -> list[tuple[int, Vector]]:
        """Message `message` of stamp t_k (values None: it was rejected). Returns the frames completed by it,
        oldest first: (stamp, s) with NaN where a reading is missing or bad."""
        if stamp_ns <= self.newest_done:  # a re-send of a frame handed on: once, for the cached command
            return [(stamp_ns, np.full(self.n, np.nan))] if stamp_ns == self.newest_done and message == 0 else []
        frame, seen = self._frame(stamp_ns)
        if values is not None:
            frame[list(self.slots[message])] = values
        seen.add(message)
        done: list[tuple[int, Vector]] = []
        for stamp in sorted(self.pending):
            older = stamp < stamp_ns
            if older or len(self.pending[stamp][1]) == len(self.slots):
                values_k, got = self.pending.pop(stamp)
                self.dropouts += int(older and len(got) < len(self.slots))
                done.append((stamp, values_k))
                self.newest_done = max(self.newest_done, stamp)
        return done
