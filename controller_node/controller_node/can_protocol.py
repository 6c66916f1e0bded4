"""The CAN frames between the `can` driver and the two secondary-suspension actuators, as the DBC file
controller_node/data/railmpc_actuators.dbc describes them (the industry's CAN database format: the same
file opens in a rig's CAN tools); encoded and decoded by cantools from that file.

Classic CAN, standard 11-bit identifiers, DLC 8, little-endian (Intel). ``base`` is the parameter
``can_base_id`` (default 0x200, the IDs in the DBC).

Command frame, ID ``base + 0``, controller -> actuators, one per new command::

    bits 0..23   LeadingSetpoint    signed, 0.1 N per bit (+-838 kN), positive pushes the body up
    bits 24..47  TrailingSetpoint   signed, 0.1 N per bit
    bits 48..55  Sequence           +1 per new command (wraps); a re-sent command keeps its number
    bit 56       Enable             apply the set-points (0: zero force; a safety zero)
    bit 57       Estop              zero force now
    bits 58..63  Reserved           zero

Status frame, ID ``base + 1``, actuators -> controller, in reply to every command frame, and every
``status_period`` without one (every sample in real time)::

    bits 0..23   LeadingForce       signed, 0.1 N per bit: the force applied (load cell)
    bits 24..47  TrailingForce      signed, 0.1 N per bit
    bits 48..55  Sequence           of the last command frame accepted
    bit 56..59   Enabled, Fault (zero force, needs service), Timeout (no command within the actuator's own
                 command timeout: zero force), Estopped
    bits 60..63  Reserved           zero

A frame with another DLC, non-zero reserved bits, or a value out of range is rejected
(`CanFrameError`); the actuator applies zero force for it, as for no frame at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import cantools

DBC_NAME = "railmpc_actuators.dbc"
FORCE_LSB = 0.1  # N per bit
FORCE_MAX = (2**23 - 1) * FORCE_LSB  # N
DEFAULT_BASE_ID = 0x200
COMMAND_OFFSET, STATUS_OFFSET = 0, 1


class CanFrameError(ValueError):
    """A CAN frame that breaks the layout above."""


@dataclass(frozen=True)
class Command:
    leading: float  # N
    trailing: float  # N
    sequence: int
    enable: bool
    estop: bool


@dataclass(frozen=True)
class Status:
    leading: float  # N applied
    trailing: float  # N applied
    sequence: int
    enabled: bool
    fault: bool
    timeout: bool
    estop: bool


def dbc_path() -> str:
    """Where the DBC file is installed."""
    return str(resources.files("controller_node") / "data" / DBC_NAME)


@cache
def database() -> Any:
    """The DBC, loaded once (cantools.database.can.Database)."""
    return cantools.database.load_file(dbc_path())


def _encode(message: str, values: dict[str, float | int]) -> bytes:
    for key in ("LeadingSetpoint", "TrailingSetpoint", "LeadingForce", "TrailingForce"):
        if key in values and not (math.isfinite(values[key]) and abs(values[key]) <= FORCE_MAX):
            raise CanFrameError(f"{key} = {values[key]!r} N is outside the frame's range +-{FORCE_MAX:.1f} N")
    try:
        return bytes(database().get_message_by_name(message).encode({**values, "Reserved": 0}))
    except (cantools.database.EncodeError, ValueError) as exc:
        raise CanFrameError(f"{message} frame: {exc}") from None


def _decode(message: str, data: bytes | bytearray) -> dict[str, Any]:
    if len(data) != 8:
        raise CanFrameError(f"{message.lower()} frame has {len(data)} data bytes, expected 8")
    try:
        values: dict[str, Any] = database().get_message_by_name(message).decode(bytes(data), decode_choices=False)
    except cantools.database.DecodeError as exc:
        raise CanFrameError(f"{message.lower()} frame: {exc}") from None
    if values["Reserved"]:
        raise CanFrameError(f"{message.lower()} frame sets reserved bits ({values['Reserved']:#x})")
    return values


def encode_command(c: Command) -> bytes:
    values = {"LeadingSetpoint": c.leading, "TrailingSetpoint": c.trailing, "Sequence": c.sequence & 0xFF}
    return _encode("Command", {**values, "Enable": int(c.enable), "Estop": int(c.estop)})


def decode_command(data: bytes | bytearray) -> Command:
    v = _decode("Command", data)
    return Command(v["LeadingSetpoint"], v["TrailingSetpoint"], v["Sequence"], bool(v["Enable"]), bool(v["Estop"]))


def encode_status(s: Status) -> bytes:
    values = {"LeadingForce": s.leading, "TrailingForce": s.trailing, "Sequence": s.sequence & 0xFF}
    flags = {"Enabled": s.enabled, "Fault": s.fault, "Timeout": s.timeout, "Estopped": s.estop}
    return _encode("Status", {**values, **{k: int(v) for k, v in flags.items()}})


def decode_status(data: bytes | bytearray) -> Status:
    v = _decode("Status", data)
    flags = (bool(v[k]) for k in ("Enabled", "Fault", "Timeout", "Estopped"))
    return Status(v["LeadingForce"], v["TrailingForce"], v["Sequence"], *flags)
