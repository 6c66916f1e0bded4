"""The `null` driver: accepts every command and sends it nowhere (keeps the last one for inspection)."""

from __future__ import annotations

import numpy as np
from railmpc_core.arrays import Vector

from controller_node.drivers.base import ActuatorDriver, DriverStatus


class NullDriver(ActuatorDriver):
    name = "null"

    def __init__(self) -> None:
        self.last: tuple[int, Vector] | None = None
        self.writes = 0

    def write_forces(self, stamp_ns: int, forces: Vector) -> None:
        self.last = (stamp_ns, np.array(forces, dtype=float))
        self.writes += 1

    def status(self) -> DriverStatus:
        return DriverStatus(values={"writes": self.writes})
