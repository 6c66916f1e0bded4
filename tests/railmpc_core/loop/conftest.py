"""A plant run on a fake clock, for the plant-side state machines."""

from __future__ import annotations

import pytest
from railmpc_core.loop.plant_run import PlantRun
from railmpc_core.params import load_params


class FakeClock:
    """Monotonic seconds that move only when the test says so."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def advance(self, seconds: float) -> None:
        self.t += seconds


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


def plant_run(mode: str, duration: float, clock: FakeClock) -> PlantRun:
    return PlantRun.for_vehicle(load_params(), duration, mode, clock, "duration", "/railmpc/actuator", "/railmpc/track")
