"""Node parameters as data: each node lists `ParamSpec`s; `declare` turns them into ROS parameters.

Every parameter gets a ParameterDescriptor with its description (unit included), its range
(FloatingPointRange / IntegerRange) and read_only where changing it at run time is unsafe (the model,
the controller, the track, the mode). A run-time change is refused, with a reason naming the value,
when it is read-only, out of range, not finite, not one of the allowed choices, or loosens a safety limit
(`tighten_only`: no DDS peer may make the actuator less safe); the node then keeps
its old value (rclpy applies nothing from a refused set). The shipped YAML (ros2_ws/params/railmpc.yaml)
carries the same defaults; a test checks that it matches the specs.

ParamSpec itself is plain data: rcl_interfaces and rclpy are imported only by `ParamSpec.descriptor` and
`declare`, so the specs (and the `railmpc up` options built from them) load where ROS 2 is not installed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from railmpc_core.loop.operator import tightening_only

if TYPE_CHECKING:
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

Value = bool | int | float | str


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: name, default (its type is the parameter's type), description with unit."""

    name: str
    default: Value
    description: str
    read_only: bool = False
    low: float | int | None = None
    high: float | int | None = None
    choices: Sequence[str] | None = None
    tighten_only: bool = False  # a safety limit: a run-time change may lower it only (railmpc_core.loop.operator)

    def descriptor(self) -> ParameterDescriptor:
        """The ROS ParameterDescriptor: description, read_only, range, allowed choices."""
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        d = ParameterDescriptor(name=self.name, description=self.description, read_only=self.read_only)
        if self.choices:
            d.additional_constraints = f"one of: {', '.join(self.choices)}"
        if self.low is not None and self.high is not None:
            if isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(from_value=float(self.low), to_value=float(self.high))]
            elif isinstance(self.default, int) and not isinstance(self.default, bool):
                d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
        return d

    def check(self, value: Any, source: str) -> str | None:
        """The reason `value` is refused, or None when it is acceptable."""
        if isinstance(value, float) and not math.isfinite(value):
            return f"{source}: parameter '{self.name}' = {value!r} is not finite"
        if self.low is not None and self.high is not None and isinstance(value, int | float):
            if not (self.low <= value <= self.high):
                return f"{source}: parameter '{self.name}' = {value!r} is outside [{self.low}, {self.high}]"
        if self.choices is not None and value not in self.choices:
            return f"{source}: parameter '{self.name}' = {value!r} is not one of: {', '.join(self.choices)}"
        return None


def declare(
    node: Node, specs: Sequence[ParamSpec], on_change: Callable[[str, Any], None] | None = None
) -> dict[str, Any]:
    """Declare `specs` on `node`; return their (validated) start values.

    Values from the parameter file or command line are checked like run-time changes; a bad start value
    raises ValueError (the node refuses to start). `on_change(name, value)` runs after an accepted change.
    """
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.exceptions import InvalidParameterTypeException

    by_name = {s.name: s for s in specs}
    values: dict[str, Any] = {}
    for s in specs:
        try:
            p = node.declare_parameter(s.name, s.default, s.descriptor())
        except InvalidParameterTypeException as exc:  # e.g. -p cpu_affinity:=1 for a text parameter
            raise ValueError(f"node '{node.get_name()}': {exc}") from None
        reason = s.check(p.value, f"node '{node.get_name()}'")
        if reason is not None:
            raise ValueError(reason)
        values[s.name] = p.value

    def callback(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            spec = by_name.get(p.name)
            if spec is None:
                continue
            reason = spec.check(p.value, f"node '{node.get_name()}' run-time change")
            if reason is None and spec.tighten_only:
                reason = tightening_only(p.name, node.get_parameter(p.name).value, p.value)
            if reason is not None:
                node.get_logger().warning(f"refused: {reason}; keeping {node.get_parameter(p.name).value!r}")
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def post(params: list[Parameter]) -> None:
        for p in params:
            if p.name in by_name and on_change is not None:
                on_change(p.name, p.value)

    def pre(params: list[Parameter]) -> list[Parameter]:
        """Log every refused change (rclpy refuses read-only and out-of-range ones before `callback`)."""
        for p in params:
            spec = by_name.get(p.name)
            if spec is None:
                continue
            reason = "read-only" if spec.read_only else spec.check(p.value, f"node '{node.get_name()}'")
            if reason is not None:
                old = node.get_parameter(p.name).value
                node.get_logger().warning(f"refused run-time change {p.name} = {p.value!r} ({reason}); keeping {old!r}")
        return params

    node.add_pre_set_parameters_callback(pre)
    node.add_on_set_parameters_callback(callback)
    node.add_post_set_parameters_callback(post)
    return values


# The sensor set, shared by the sim (which publishes it) and the controller (which estimates from it).
SENSOR_PARAMS = (
    ParamSpec("sensors", "", "sensor set and noise YAML (empty: the core's shipped set)", read_only=True),
    ParamSpec("sensor_noise", "", "noise level of the sensor file: ideal | typical | poor (empty: the file's)",
              read_only=True, choices=("", "ideal", "typical", "poor")),
    ParamSpec("sensor_seed", -1, "sensor-noise seed (-1: the file's)", read_only=True, low=-1, high=2**31 - 1),
)


def sensor_config(p: Any, source: str) -> Any:
    """The core's SensorConfig from the SENSOR_PARAMS values in `p`."""
    from dataclasses import replace

    from railmpc_core.sensors import load_sensors

    config = load_sensors(p["sensors"] or None)
    if p["sensor_noise"]:
        config = config.with_level(p["sensor_noise"], f"{source} parameter 'sensor_noise'")
    return config if int(p["sensor_seed"]) < 0 else replace(config, seed=int(p["sensor_seed"]))
