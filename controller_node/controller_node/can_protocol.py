"""The CAN frame layout between the `can` driver and the two secondary-suspension actuators.

Classic CAN, standard 11-bit identifiers, DLC 8, little-endian. ``base`` is the parameter
``can_base_id`` (default 0x200).

Command frame, ID ``base + 0``, controller -> actuators, one per control step::

    byte 0..2  leading force set-point   int24, 0.1 N per bit (+-838 kN), positive pushes the body up
    byte 3..5  trailing force set-point  int24, 0.1 N per bit
    byte 6     sequence counter          uint8, +1 per command frame (wraps)
    byte 7     flags                     bit0 ENABLE (apply the set-points), bit1 ESTOP (zero force now),
                                         bits 2..7 zero

Status frame, ID ``base + 1``, actuators -> controller, in reply to every command frame and every
``status_period`` (10 ms) without one::

    byte 0..2  leading force applied     int24, 0.1 N per bit
    byte 3..5  trailing force applied    int24, 0.1 N per bit
    byte 6     sequence counter of the last command frame accepted
    byte 7     status                    bit0 ENABLED, bit1 FAULT (actuator fault: zero force, needs
                                         service), bit2 TIMEOUT (no command frame within the
                                         actuator's own command timeout: zero force), bit3 ESTOP

A frame with another DLC, non-zero reserved bits, or a set-point out of range is rejected
(`CanFrameError`); the actuator applies zero force for it, as for no frame at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

FORCE_LSB = 0.1  # N per bit
INT24_MAX = 2**23 - 1
FORCE_MAX = INT24_MAX * FORCE_LSB  # N
DEFAULT_BASE_ID = 0x200
COMMAND_OFFSET, STATUS_OFFSET = 0, 1

ENABLE, ESTOP = 0x01, 0x02  # command flags
ENABLED, FAULT, TIMEOUT, ESTOPPED = 0x01, 0x02, 0x04, 0x08  # status bits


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


def _int24(value: float, what: str) -> bytes:
    if not math.isfinite(value) or abs(value) > FORCE_MAX:
        raise CanFrameError(f"{what} = {value!r} N is outside the frame's range +-{FORCE_MAX:.1f} N")
    return int(round(value / FORCE_LSB)).to_bytes(3, "little", signed=True)


def _force(data: bytes | bytearray) -> float:
    return int.from_bytes(data, "little", signed=True) / 10.0  # 0.1 N per bit (division: exact decimal)


def _check(data: bytes | bytearray, what: str) -> bytes:
    data = bytes(data)
    if len(data) != 8:
        raise CanFrameError(f"{what} frame has {len(data)} data bytes, expected 8")
    return data


def encode_command(c: Command) -> bytes:
    flags = (ENABLE if c.enable else 0) | (ESTOP if c.estop else 0)
    return (
        _int24(c.leading, "leading set-point")
        + _int24(c.trailing, "trailing set-point")
        + bytes([c.sequence & 0xFF, flags])
    )


def decode_command(data: bytes | bytearray) -> Command:
    d = _check(data, "command")
    if d[7] & ~(ENABLE | ESTOP):
        raise CanFrameError(f"command frame flags 0x{d[7]:02x} set reserved bits")
    return Command(_force(d[0:3]), _force(d[3:6]), d[6], bool(d[7] & ENABLE), bool(d[7] & ESTOP))


def encode_status(s: Status) -> bytes:
    bits = (ENABLED if s.enabled else 0) | (FAULT if s.fault else 0) | (TIMEOUT if s.timeout else 0)
    bits |= ESTOPPED if s.estop else 0
    return _int24(s.leading, "leading force") + _int24(s.trailing, "trailing force") + bytes([s.sequence & 0xFF, bits])


def decode_status(data: bytes | bytearray) -> Status:
    d = _check(data, "status")
    if d[7] & ~(ENABLED | FAULT | TIMEOUT | ESTOPPED):
        raise CanFrameError(f"status frame bits 0x{d[7]:02x} set reserved bits")
    b = d[7]
    return Status(
        _force(d[0:3]), _force(d[3:6]), d[6], bool(b & ENABLED), bool(b & FAULT), bool(b & TIMEOUT), bool(b & ESTOPPED)
    )
