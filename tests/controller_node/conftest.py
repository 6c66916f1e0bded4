"""The controller node holds a PM QoS CPU wake-up latency request while it runs (railmpc_msgs_py.runtime.
RealtimeTuning, cpu_latency_us = 0): the in-process tests of its timing (the watchdog, the CAN actuator's
command timeout) run under the same request, so they measure what the node does, not how slowly this
virtual machine wakes an idle vCPU. Where the request is refused, the tests run without it."""

from __future__ import annotations

import sys
from collections.abc import Iterator

import pytest
from railmpc_msgs_py.runtime import RealtimeTuning


@pytest.fixture(autouse=True)
def node_cpu_latency_request() -> Iterator[None]:
    switch_interval = sys.getswitchinterval()  # apply() sets the node's; the other tests keep Python's
    tuning = RealtimeTuning(priority=0, cpu_latency_us=0)
    tuning.apply()
    yield
    tuning.release()
    sys.setswitchinterval(switch_interval)
