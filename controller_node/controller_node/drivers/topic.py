"""The `topic` driver: the set-points go on /railmpc/actuator (sensor_msgs/JointState, effort), to the sim.

The stamp of each command is that of the measurement it answers; a zero from the watchdog or the
emergency stop repeats the stamp of the last command (the sim treats it as superseding that command).
"""

from __future__ import annotations

from typing import Any

from railmpc_core.arrays import Vector
from railmpc_msgs_py.convert import encode_actuator

from controller_node.drivers.base import ActuatorDriver, DriverError, DriverStatus
from railmpc_msgs_py import contract as c


class TopicDriver(ActuatorDriver):
    name = "topic"
    drives_sim = True

    def __init__(self) -> None:
        self.pub: Any = None
        self.last_stamp = 0
        self.writes = 0

    def configure(self, node: Any, params: dict[str, Any]) -> None:
        self.pub = node.create_publisher(
            c.JointState, c.ACTUATOR_TOPIC, c.CONTROL_QOS, event_callbacks=c.hot_publisher_events()
        )

    def write_forces(self, stamp_ns: int, forces: Vector) -> None:
        if self.pub is None:
            raise DriverError("topic driver: write_forces before configure")
        safety = stamp_ns < 0  # a safety zero: repeat the last stamp, marked as such
        stamp = self.last_stamp if safety else stamp_ns
        self.last_stamp = stamp
        self.pub.publish(encode_actuator(stamp, forces, safety=safety))
        self.writes += 1

    def status(self) -> DriverStatus:
        return DriverStatus(values={"writes": self.writes})
