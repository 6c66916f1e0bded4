"""Fault injection for the controller node's tests, installed as a third-party driver would be.

`StallingTopicDriver` ("stalling_topic") is the topic driver, except that the control loop hangs (in
Python, outside the safety layer's lock, as a controller stuck in a solver would) at the measurement
number given by the environment variable RAILMPC_STALL_AT_STEP. Found through the entry-point group
railmpc.actuator_drivers from the dist-info beside this file (put this folder on PYTHONPATH).

It also reports each safety zero the safety layer writes through it (on stderr, the node's log), timed on
the controller process's own monotonic clock from the fresh command written before it: the test judges
the watchdog by this, not by when a probe process happens to receive the messages.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

from controller_node.drivers.topic import TopicDriver

SAFETY_ZERO = "stalling_topic: safety zero written {gap_ms:.3f} ms after the command stamped {stamp} ns"


class StallingTopicDriver(TopicDriver):
    name = "stalling_topic"

    def configure(self, node: Any, params: dict[str, Any]) -> None:
        super().configure(node, params)
        self.node = node
        self.stall_at = int(os.environ["RAILMPC_STALL_AT_STEP"])
        self.last_fresh: tuple[float, int] | None = None  # (monotonic s, stamp) of the last command written

    def activate(self) -> None:
        """The node's control loop exists now: wrap its controller's step."""
        controller = self.node.loop.controller
        step, calls = controller.step, [0]

        def stalling_step(m: Any) -> Any:
            if calls[0] == self.stall_at:
                print(f"stalling_topic: the control loop hangs at step {self.stall_at}", file=sys.stderr, flush=True)
                while True:
                    time.sleep(0.05)
            calls[0] += 1
            return step(m)

        controller.step = stalling_step

    def write_forces(self, stamp_ns: int, forces: Any) -> None:
        """The topic driver's write; the time it was asked for (before the message goes out) is noted for a
        fresh command, and reported, as the gap since the last fresh one, for a safety zero (stamp < 0)."""
        now = time.monotonic()
        super().write_forces(stamp_ns, forces)
        if stamp_ns >= 0:
            self.last_fresh = (now, stamp_ns)
        elif self.last_fresh is not None:
            t, stamp = self.last_fresh
            print(SAFETY_ZERO.format(gap_ms=1e3 * (now - t), stamp=stamp), file=sys.stderr, flush=True)
