"""Conversions between the contract's messages and typed numpy values, with validation.

Every ``decode_*`` checks the message against the contract (railmpc_msgs_py.contract): the names and
their order, the length of the field that carries the values, finiteness, and a valid stamp; it
raises `MessageError` naming the topic, the kind of fault and the offending value. Every ``encode_*``
checks its input the same way, so a NaN can never be published. Stamp order (monotonic per topic) is
checked by railmpc_core.loop.samples.StampGuard, and `Rejections` there counts rejected messages by kind.
`MessageError` is the core's InputError: the per-step logic (railmpc_core.loop) raises the same error.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from railmpc_core.arrays import Vector
from railmpc_core.graph import NS_PER_S as NS_PER_S  # re-exported: the stamps' time base
from railmpc_core.graph import from_ns
from railmpc_core.loop.handshake import RunDescriptor
from railmpc_core.loop.samples import InputError, stamp_to_ns
from railmpc_core.loop.sensor_frame import SensorFrames
from railmpc_core.sensors import CATALOGUE, SensorModel
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Header

from railmpc_msgs_py.contract import (
    ACTUATOR_MEASURED_TOPIC,
    ACTUATOR_TOPIC,
    DEFLECTION_TOPIC,
    SAFETY_FRAME,
    STEP_TOPIC,
    SUSPENSION_JOINTS,
    SUSPENSION_TOPIC,
    TRACK_JOINTS,
    TRACK_TOPIC,
    UNMEASURED_VARIANCE,
    VEHICLE_CHANNELS,
    VEHICLE_TOPIC,
    sensor_topics,
)

MessageError = InputError  # a message that breaks the contract: source (topic), kind, detail

# ---- stamps --------------------------------------------------------------------------------------


def time_to_ns(stamp: Time, source: str = "stamp") -> int:
    """builtin_interfaces/Time to integer nanoseconds (must be >= 0)."""
    return stamp_to_ns(int(stamp.sec), int(stamp.nanosec), source)


def ns_to_time(ns: int) -> Time:
    if ns < 0:
        raise MessageError("stamp", "stamp", f"stamp {ns} ns is negative")
    sec, nanosec = from_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


# ---- typed values ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackSample:
    """Wheel-rail vertical velocities w[k] = [leading, trailing] (m/s) at stamp t_k."""

    stamp_ns: int
    velocity: Vector


@dataclass(frozen=True)
class Measurement:
    """m[k] (15 values, railmpc_core.measurement order, SI) at stamp t_k."""

    stamp_ns: int
    values: Vector


@dataclass(frozen=True)
class ForceCommand:
    """Actuator force set-points [leading, trailing] (N) answering the measurement stamped `stamp_ns`.

    `safety` marks a zero commanded by the safety layer (watchdog or emergency stop): it answers no
    measurement (its stamp repeats the last command's) and supersedes whatever the actuator holds.
    """

    stamp_ns: int
    forces: Vector
    safety: bool = False


@dataclass(frozen=True)
class SuspensionState:
    """Deflections (m), deflection rates (m/s), and the force applied over the previous sample (N)."""

    stamp_ns: int
    deflection: Vector
    rate: Vector
    force: Vector


# ---- checks ----------------------------------------------------------------------------------------


def _vector(values: Any, n: int, source: str, what: str) -> Vector:
    try:
        v = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise MessageError(source, "type", f"{what} = {values!r} is not a vector of numbers") from None
    if v.shape != (n,):
        raise MessageError(source, "length", f"{what} has {v.size} value(s) {v.shape}, expected {n}")
    if not np.isfinite(v).all():
        bad = [i for i in range(n) if not math.isfinite(v[i])]
        raise MessageError(source, "non_finite", f"{what}[{bad[0]}] = {float(v[bad[0]])!r} is not finite")
    return v


def _field(msg: JointState, attr: str, n: int, source: str) -> Vector:
    raw = getattr(msg, attr)
    if len(raw) != n:
        raise MessageError(source, "length", f"JointState.{attr} has {len(raw)} value(s), expected {n}")
    v = np.frombuffer(raw, dtype=np.float64).copy() if isinstance(raw, array.array) else np.array(raw, dtype=float)
    if not np.isfinite(v).all():
        i = int(np.flatnonzero(~np.isfinite(v))[0])
        raise MessageError(
            source, "non_finite", f"JointState.{attr}[{i}] ({msg.name[i]}) = {float(v[i])!r} is not finite"
        )
    return v


def _joint_state(msg: Any, names: Sequence[str], source: str) -> int:
    if not isinstance(msg, JointState):
        raise MessageError(source, "type", f"expected sensor_msgs/JointState, got {type(msg).__name__}")
    if list(msg.name) != list(names):
        raise MessageError(source, "names", f"JointState.name = {list(msg.name)}, expected {list(names)}")
    return time_to_ns(msg.header.stamp, source)


def _doubles(v: Vector) -> array.array[float]:
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(v, dtype=np.float64).tobytes())
    return out


def _encode_joint_state(stamp_ns: int, names: Sequence[str], **fields_: Vector) -> JointState:
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.name = list(names)
    for attr, values in fields_.items():
        setattr(msg, attr, _doubles(values))
    return msg


# ---- per topic ---------------------------------------------------------------------------------------


def encode_track(stamp_ns: int, velocity: Any) -> JointState:
    v = _vector(velocity, 2, f"encode {TRACK_TOPIC}", "track velocity")
    return _encode_joint_state(stamp_ns, TRACK_JOINTS, velocity=v)


def decode_track(msg: Any, source: str = TRACK_TOPIC) -> TrackSample:
    stamp = _joint_state(msg, TRACK_JOINTS, source)
    return TrackSample(stamp, _field(msg, "velocity", 2, source))


def encode_vehicle(stamp_ns: int, m: Any) -> JointState:
    v = _vector(m, len(VEHICLE_CHANNELS), f"encode {VEHICLE_TOPIC}", "measurement")
    return _encode_joint_state(stamp_ns, VEHICLE_CHANNELS, position=v)


def decode_vehicle(msg: Any, source: str = VEHICLE_TOPIC) -> Measurement:
    stamp = _joint_state(msg, VEHICLE_CHANNELS, source)
    return Measurement(stamp, _field(msg, "position", len(VEHICLE_CHANNELS), source))


def encode_suspension(stamp_ns: int, deflection: Any, rate: Any, force: Any) -> JointState:
    src = f"encode {SUSPENSION_TOPIC}"
    return _encode_joint_state(
        stamp_ns,
        SUSPENSION_JOINTS,
        position=_vector(deflection, 2, src, "deflection"),
        velocity=_vector(rate, 2, src, "deflection rate"),
        effort=_vector(force, 2, src, "applied force"),
    )


def decode_suspension(msg: Any, source: str = SUSPENSION_TOPIC) -> SuspensionState:
    stamp = _joint_state(msg, SUSPENSION_JOINTS, source)
    return SuspensionState(
        stamp, _field(msg, "position", 2, source), _field(msg, "velocity", 2, source), _field(msg, "effort", 2, source)
    )


def encode_actuator(stamp_ns: int, forces: Any, safety: bool = False, topic: str = ACTUATOR_TOPIC) -> JointState:
    """A command; ``header.frame_id`` is "" for a controller command, SAFETY_FRAME for a safety zero."""
    v = _vector(forces, 2, f"encode {topic}", "actuator forces")
    if safety and v.any():
        raise MessageError(f"encode {topic}", "type", f"a safety command must be zero, got {v.tolist()}")
    msg = _encode_joint_state(stamp_ns, SUSPENSION_JOINTS, effort=v)
    msg.header.frame_id = SAFETY_FRAME if safety else ""
    return msg


def encode_measured(stamp_ns: int, forces: Any) -> JointState:
    """The forces the actuators applied (N, their load cells) over the sample answering the measurement stamped
    `stamp_ns`, on ACTUATOR_MEASURED_TOPIC: the layout of a command (decode with `decode_actuator`)."""
    return encode_actuator(stamp_ns, forces, topic=ACTUATOR_MEASURED_TOPIC)


def decode_actuator(msg: Any, source: str = ACTUATOR_TOPIC) -> ForceCommand:
    stamp = _joint_state(msg, SUSPENSION_JOINTS, source)
    forces = _field(msg, "effort", 2, source)
    frame = msg.header.frame_id
    if frame not in ("", SAFETY_FRAME):
        raise MessageError(source, "names", f"header.frame_id = '{frame}', expected '' or '{SAFETY_FRAME}'")
    if frame == SAFETY_FRAME and forces.any():
        raise MessageError(source, "type", f"a '{SAFETY_FRAME}' command must be zero, got {forces.tolist()}")
    return ForceCommand(stamp, forces, frame == SAFETY_FRAME)


def encode_imu(stamp_ns: int, frame: str, acceleration: float, variance: float) -> Imu:
    """One vertical accelerometer: linear_acceleration.z (m/s^2), its variance; nothing else measured."""
    z = _vector([acceleration], 1, frame, "linear_acceleration.z")[0]
    msg = Imu()
    msg.header.stamp, msg.header.frame_id = ns_to_time(stamp_ns), frame
    msg.linear_acceleration.z = float(z)
    msg.linear_acceleration_covariance = np.diag([UNMEASURED_VARIANCE, UNMEASURED_VARIANCE, variance]).ravel()
    msg.orientation_covariance[0] = msg.angular_velocity_covariance[0] = -1.0  # not given (REP 145)
    return msg


def decode_imu(msg: Any, frame: str, source: str) -> tuple[int, Vector]:
    """(stamp, [linear_acceleration.z]) of an Imu that must come from `frame`."""
    if not isinstance(msg, Imu):
        raise MessageError(source, "type", f"expected sensor_msgs/Imu, got {type(msg).__name__}")
    if msg.header.frame_id != frame:
        raise MessageError(source, "names", f"Imu.header.frame_id = {msg.header.frame_id!r}, expected {frame!r}")
    stamp = time_to_ns(msg.header.stamp, source)
    return stamp, _vector([msg.linear_acceleration.z], 1, source, "Imu.linear_acceleration.z")


def encode_deflections(stamp_ns: int, joints: Sequence[str], values: Any) -> JointState:
    """The deflection transducers' readings (m) as JointState.position, named by their joints."""
    return _encode_joint_state(stamp_ns, joints, position=_vector(values, len(joints), "deflections", "position"))


def decode_deflections(msg: Any, joints: Sequence[str], source: str) -> tuple[int, Vector]:
    stamp = _joint_state(msg, joints, source)
    return stamp, _field(msg, "position", len(joints), source)


def encode_sensors(stamp_ns: int, sensors: SensorModel | None, readings: Vector | None) -> list[tuple[str, Any]]:
    """(topic, message) of every sensor message of step k (railmpc_msgs_py.contract.sensor_topics), with the
    variances of `sensors`; none without sensors or readings."""
    if sensors is None or readings is None:
        return []
    names, sigma = sensors.config.names, sensors.sigma
    out: list[tuple[str, Any]] = []
    for topic, slots in sensor_topics(names):
        if topic == DEFLECTION_TOPIC:
            joints = [CATALOGUE[names[i]][1] for i in slots]
            out.append((topic, encode_deflections(stamp_ns, joints, readings[list(slots)])))
        else:
            i = slots[0]
            out.append((topic, encode_imu(stamp_ns, CATALOGUE[names[i]][1], readings[i], float(sigma[i]) ** 2)))
    return out


def decode_sensor(msg: Any, topic: str, names: tuple[str, ...], slots: tuple[int, ...]) -> tuple[int, Vector]:
    """(stamp, values) of one sensor message of the set `names` (`slots`: the readings it carries)."""
    if topic == DEFLECTION_TOPIC:
        return decode_deflections(msg, [CATALOGUE[names[i]][1] for i in slots], topic)
    return decode_imu(msg, CATALOGUE[names[slots[0]]][1], topic)


class SensorInput:
    """The controller's side of the sensor topics: each message decoded into its frame
    (railmpc_core.loop.sensor_frame.SensorFrames); a message that breaks the contract is noted and leaves
    NaN in its slots, so the frame is refused by the screen downstream, never used."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.topics = sensor_topics(names)
        self.frames = SensorFrames(tuple(slots for _, slots in self.topics))

    def take(self, index: int, msg: Any, note: Callable[[MessageError], None]) -> list[tuple[int, Vector]]:
        """The frames message `index` completes: (stamp, s[k])."""
        topic, slots = self.topics[index]
        try:
            stamp = message_stamp(msg, topic)
        except MessageError as err:
            note(err)
            return []
        try:
            values: Vector | None = decode_sensor(msg, topic, self.names, slots)[1]
        except MessageError as err:
            note(err)
            values = None
        return self.frames.add(stamp, index, values)


def message_stamp(msg: Any, source: str) -> int:
    """The stamp of a stamped message (header.stamp), MessageError when it has none or a bad one."""
    header = getattr(msg, "header", None)
    if header is None:
        raise MessageError(source, "type", f"{type(msg).__name__} has no header")
    return time_to_ns(header.stamp, source)


def encode_step(stamp: int, run: RunDescriptor) -> Header:
    """The step handshake: stamp t_k, ``frame_id`` = the run's descriptor text."""
    return Header(stamp=ns_to_time(stamp), frame_id=run.encode())


def decode_step(msg: Any, source: str = STEP_TOPIC) -> tuple[int, str]:
    """(stamp t_k in ns, the run descriptor's text: checked by whoever follows the run)."""
    if not isinstance(msg, Header):
        raise MessageError(source, "type", f"expected std_msgs/Header, got {type(msg).__name__}")
    return time_to_ns(msg.stamp, source), str(msg.frame_id)


def encode_clock(stamp_ns: int) -> Clock:
    return Clock(clock=ns_to_time(stamp_ns))


def encode_estop(engaged: bool) -> Bool:
    return Bool(data=bool(engaged))


def decode_estop(msg: Any, source: str = "/railmpc/estop") -> bool:
    if not isinstance(msg, Bool):
        raise MessageError(source, "type", f"expected std_msgs/Bool, got {type(msg).__name__}")
    return bool(msg.data)


# ---- diagnostics -------------------------------------------------------------------------------------

LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}


def diagnostic_name(node: str) -> str:
    return f"railmpc/{node}"


def encode_diagnostics(
    stamp_ns: int, node: str, level: str, message: str, values: Mapping[str, object], hardware_id: str = ""
) -> DiagnosticArray:
    """One DiagnosticStatus named ``railmpc/<node>``; values become key/value strings (floats with repr)."""
    status = DiagnosticStatus(level=LEVELS[level], name=diagnostic_name(node), message=message, hardware_id=hardware_id)
    status.values = [KeyValue(key=str(k), value=repr(v) if isinstance(v, float) else str(v)) for k, v in values.items()]
    out = DiagnosticArray()
    out.header.stamp = ns_to_time(stamp_ns)
    out.status = [status]
    return out


def decode_diagnostics(msg: DiagnosticArray) -> dict[str, dict[str, str]]:
    """{status name: {key: value}} for every status in the array (plus "level" and "message")."""
    out: dict[str, dict[str, str]] = {}
    for s in msg.status:
        level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
        entry = {"level": str(level), "message": s.message}
        entry.update({kv.key: kv.value for kv in s.values})
        out[s.name] = entry
    return out


# ---- counting rejections ---------------------------------------------------------------------------
