"""Which topics the recorder subscribes to: (topic, type, QoS) triples, parsed and validated. No ROS import.

The railmpc graph's own list comes from `railmpc_msgs_py` (the topic contract) when it is installed;
any other list is given on the command line as `--topic NAME:pkg/msg/Type[:reliable|best_effort]`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from recorder.msg_definitions import split_type_name

RELIABILITIES = ("reliable", "best_effort")
DURABILITIES = ("volatile", "transient_local")
_TOPIC = re.compile(r"^/[A-Za-z0-9_~{}/]*[A-Za-z0-9_]$")
DIAGNOSTICS = ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "reliable")


@dataclass(frozen=True)
class TopicSpec:
    """One topic to record; `reliability`/`durability` must be compatible with its publishers."""

    name: str
    type_name: str
    reliability: str = "reliable"
    durability: str = "volatile"

    def __post_init__(self) -> None:
        if not _TOPIC.match(self.name) or "//" in self.name:
            raise ValueError(f"topic name {self.name!r} is not an absolute ROS topic name like '/railmpc/track'")
        split_type_name(self.type_name)
        if self.reliability not in RELIABILITIES:
            raise ValueError(f"topic {self.name}: reliability {self.reliability!r} is not one of {RELIABILITIES}")
        if self.durability not in DURABILITIES:
            raise ValueError(f"topic {self.name}: durability {self.durability!r} is not one of {DURABILITIES}")

    @classmethod
    def parse(cls, text: str, source: str = "--topic") -> TopicSpec:
        """'NAME:pkg/msg/Type[:reliability[:durability]]' -> TopicSpec; ValueError naming `source` and the text."""
        parts = text.split(":")
        if not 2 <= len(parts) <= 4:
            raise ValueError(f"{source} {text!r}: expected NAME:pkg/msg/Type[:reliable|best_effort[:durability]]")
        try:
            return cls(*parts)
        except ValueError as exc:
            raise ValueError(f"{source} {text!r}: {exc}") from None


def _type_name(msg_type: Any) -> str:
    """'pkg/msg/Type' of a generated message class (or the string itself)."""
    if isinstance(msg_type, str):
        return msg_type
    module = msg_type.__module__.split(".")  # e.g. sensor_msgs.msg._joint_state
    return f"{module[0]}/msg/{msg_type.__name__}"


def contract_table() -> list[tuple[str, Any, Any]] | None:
    """(topic, message type, QoS) of every railmpc topic from `railmpc_msgs_py`; None if it is not installed."""
    try:
        from railmpc_msgs_py import contract as c
    except ImportError:
        return None
    table = getattr(c, "TOPICS", None)
    if table is not None:
        return [tuple(row)[:3] for row in table]
    # The contract's names and QoS; the types as its docstring table gives them.
    joint_state = "sensor_msgs/msg/JointState"
    return [
        (c.TRACK_TOPIC, joint_state, c.TRACK_QOS),
        (c.VEHICLE_TOPIC, joint_state, c.CONTROL_QOS),
        (c.SUSPENSION_TOPIC, joint_state, c.CONTROL_QOS),
        (c.ACTUATOR_TOPIC, joint_state, c.CONTROL_QOS),
        (c.STEP_TOPIC, "std_msgs/msg/Header", c.STEP_QOS),
        (c.ESTOP_TOPIC, "std_msgs/msg/Bool", c.ESTOP_QOS),
        (c.CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", c.CLOCK_QOS),
        (c.DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray", c.DIAGNOSTICS_QOS),
    ]


def contract_topics() -> list[TopicSpec] | None:
    """The railmpc graph's topics as TopicSpecs, or None when `railmpc_msgs_py` is not installed.

    Subscriptions are always volatile: a transient-local request would not match a volatile
    publisher, and the recorder is started before every other node of a run anyway.
    """
    table = contract_table()
    if table is None:
        return None
    specs = []
    for name, msg_type, qos in table:
        reliability = qos.reliability.short_key if qos is not None else "reliable"
        specs.append(TopicSpec(name, _type_name(msg_type), reliability, "volatile"))
    return specs


def contract_roles() -> dict[str, str] | None:
    """Which topic carries what, for the analyser: {"vehicle": ..., "actuator": ..., ...}; None without the contract."""
    try:
        from railmpc_msgs_py import contract as c
    except ImportError:
        return None
    return {
        "track": c.TRACK_TOPIC,
        "vehicle": c.VEHICLE_TOPIC,
        "suspension": c.SUSPENSION_TOPIC,
        "actuator": c.ACTUATOR_TOPIC,
        "step": c.STEP_TOPIC,
    }
