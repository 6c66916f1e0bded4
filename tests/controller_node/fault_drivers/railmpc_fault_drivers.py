"""Fault injection for the controller node's tests, installed as a third-party driver would be.

`StallingTopicDriver` ("stalling_topic") is the topic driver, except that the control loop hangs (in
Python, outside the safety layer's lock, as a controller stuck in a solver would) at the measurement
number given by the environment variable RAILMPC_STALL_AT_STEP. Found through the entry-point group
railmpc.actuator_drivers from the dist-info beside this file (put this folder on PYTHONPATH).
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

from controller_node.drivers.topic import TopicDriver


class StallingTopicDriver(TopicDriver):
    name = "stalling_topic"

    def configure(self, node: Any, params: dict[str, Any]) -> None:
        super().configure(node, params)
        self.node = node
        self.stall_at = int(os.environ["RAILMPC_STALL_AT_STEP"])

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
