"""The topic contract's conversions and validation (no node, no DDS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from railmpc_core.loop.handshake import RunDescriptor
from railmpc_core.measurement import MEASUREMENT_NAMES, N_MEASUREMENTS
from railmpc_core.vehicle import OUTPUT_NAMES, STATE_NAMES
from railmpc_msgs_py.convert import (
    MessageError,
    decode_actuator,
    decode_diagnostics,
    decode_estop,
    decode_step,
    decode_suspension,
    decode_track,
    decode_vehicle,
    encode_actuator,
    encode_clock,
    encode_diagnostics,
    encode_estop,
    encode_step,
    encode_suspension,
    encode_track,
    encode_vehicle,
    ns_to_time,
    time_to_ns,
)
from railmpc_msgs_py.params import ParamSpec

from railmpc_msgs_py import contract as c


def test_channel_names_follow_the_core_order() -> None:
    assert len(c.VEHICLE_CHANNELS) == N_MEASUREMENTS == len(MEASUREMENT_NAMES)
    assert c.VEHICLE_CHANNELS[:10] == tuple(f"state/{n}" for n in STATE_NAMES)
    assert c.VEHICLE_CHANNELS[10:] == tuple(f"sensor/{n}" for n in OUTPUT_NAMES)
    assert c.CHANNEL_UNITS[10:] == ("m/s^2", "m/s^2", "m/s^2", "m", "m")


def test_qos_profiles() -> None:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    assert c.CONTROL_QOS.reliability == ReliabilityPolicy.BEST_EFFORT and c.CONTROL_QOS.depth == 1
    assert c.CONTROL_QOS.history == HistoryPolicy.KEEP_LAST
    assert c.TRACK_QOS.reliability == ReliabilityPolicy.RELIABLE and c.TRACK_QOS.depth > c.LOOKAHEAD
    assert c.STEP_QOS.reliability == ReliabilityPolicy.RELIABLE and c.STEP_EVERY < c.LOOKAHEAD
    assert c.ESTOP_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert {t for t, _, _ in c.TOPICS} == set(c.TOPIC_TYPES)


def test_round_trips_are_exact() -> None:
    rng = np.random.default_rng(0)
    m = rng.standard_normal(15) * 10.0 ** rng.integers(-9, 4, 15)
    got = decode_vehicle(encode_vehicle(123_000_000, m))
    assert got.stamp_ns == 123_000_000 and np.array_equal(got.values, m) and got.values.dtype == np.float64
    w = np.array([0.5123456789, -1e-300])
    assert np.array_equal(decode_track(encode_track(0, w)).velocity, w)
    cmd = decode_actuator(encode_actuator(5_000_000, [1.5, -2.5]))
    assert (cmd.stamp_ns, cmd.forces.tolist(), cmd.safety) == (5_000_000, [1.5, -2.5], False)
    zero = decode_actuator(encode_actuator(5_000_000, [0.0, 0.0], safety=True))
    assert zero.safety and zero.stamp_ns == 5_000_000
    s = decode_suspension(encode_suspension(7, [0.01, 0.02], [0.1, 0.2], [100.0, 200.0]))
    assert s.deflection.tolist() == [0.01, 0.02] and s.force.tolist() == [100.0, 200.0]
    run = RunDescriptor("realtime", 60_000, "0123abcd")
    assert decode_step(encode_step(9_000_000, run)) == (9_000_000, "realtime steps=60000 vehicle=0123abcd")
    assert decode_estop(encode_estop(True)) is True
    assert encode_clock(1_500_000_001).clock == Time(sec=1, nanosec=500_000_001)


def test_messages_name_their_content() -> None:
    msg = encode_vehicle(0, np.zeros(15))
    assert list(msg.name) == list(c.VEHICLE_CHANNELS) and len(msg.velocity) == len(msg.effort) == 0
    assert list(encode_actuator(0, [0.0, 0.0]).name) == list(c.SUSPENSION_JOINTS)
    assert list(encode_track(0, [0.0, 0.0]).name) == list(c.TRACK_JOINTS)


@pytest.mark.parametrize(
    "mutate, kind, text",
    [
        (lambda m: setattr(m, "name", list(reversed(m.name))), "names", "expected ['leading_secondary'"),
        (lambda m: setattr(m, "effort", [1.0]), "length", "has 1 value(s), expected 2"),
        (lambda m: setattr(m, "effort", [1.0, math.nan]), "non_finite", "effort[1] (trailing_secondary) = nan"),
        (lambda m: setattr(m, "effort", [math.inf, 1.0]), "non_finite", "= inf is not finite"),
        (lambda m: setattr(m.header, "stamp", Time(sec=-1)), "stamp", "not a valid time"),
        (lambda m: setattr(m.header, "frame_id", "mine"), "names", "frame_id = 'mine'"),
        (lambda m: (setattr(m.header, "frame_id", c.SAFETY_FRAME), setattr(m, "effort", [1.0, 0.0])), "type", "zero"),
    ],
)
def test_bad_actuator_messages_are_rejected_with_their_kind(mutate, kind: str, text: str) -> None:  # type: ignore[no-untyped-def]
    msg = encode_actuator(1_000_000, [10.0, 20.0])
    mutate(msg)
    with pytest.raises(MessageError) as err:
        decode_actuator(msg)
    assert err.value.kind == kind and err.value.source == c.ACTUATOR_TOPIC
    assert str(err.value).startswith("/railmpc/actuator: ") and text in str(err.value)


def test_a_message_of_the_wrong_type_is_rejected() -> None:
    with pytest.raises(MessageError, match="expected sensor_msgs/JointState") as err:
        decode_vehicle(encode_step(0, RunDescriptor("lockstep", 1, "0123abcd")))
    assert err.value.kind == "type"
    with pytest.raises(MessageError, match="expected std_msgs/Header"):
        decode_step(encode_clock(0))


def test_encoders_refuse_to_publish_bad_values() -> None:
    with pytest.raises(MessageError, match="measurement has 14 value"):
        encode_vehicle(0, np.zeros(14))
    with pytest.raises(MessageError, match=r"actuator forces\[0\] = nan"):
        encode_actuator(0, [math.nan, 0.0])
    with pytest.raises(MessageError, match="must be zero"):
        encode_actuator(0, [1.0, 0.0], safety=True)
    with pytest.raises(MessageError, match="negative"):
        encode_track(-1, [0.0, 0.0])


def test_stamps() -> None:
    assert time_to_ns(ns_to_time(3_000_000_123)) == 3_000_000_123
    with pytest.raises(MessageError, match="negative"):
        ns_to_time(-1)


def test_diagnostics_round_trip() -> None:
    msg = encode_diagnostics(10, "controller", "warn", "certificate", {"steps": 3, "solve_time_ms": 0.25, "x": True})
    got = decode_diagnostics(msg)["railmpc/controller"]
    assert got["steps"] == "3" and float(got["solve_time_ms"]) == 0.25 and got["x"] == "True"
    assert got["level"] == "1" and got["message"] == "certificate"


def test_param_spec_checks() -> None:
    spec = ParamSpec("max_force", 50e3, "force clamp, N", low=1.0, high=1e6)
    assert spec.check(1e3, "n") is None
    assert "outside [1.0, 1000000.0]" in str(spec.check(-1.0, "node 'controller'"))
    assert "not finite" in str(spec.check(math.nan, "n"))
    d = spec.descriptor()
    assert d.floating_point_range[0].from_value == 1.0 and not d.read_only
    mode = ParamSpec("mode", "lockstep", "run mode", read_only=True, choices=c.MODES)
    assert "not one of: lockstep, realtime" in str(mode.check("fast", "n")) and mode.descriptor().read_only


def test_sensor_messages_round_trip_with_the_noise_models_covariance():
    from railmpc_core.params import load_params
    from railmpc_core.sensors import SensorModel, load_sensors
    from railmpc_msgs_py.convert import decode_sensor, encode_sensors

    sensors = SensorModel(load_params(), load_sensors())
    readings = np.array([0.1, -0.2, 0.3, -0.4, 0.005, -0.006])
    msgs = encode_sensors(7_000_000, sensors, readings)
    assert [t for t, _ in msgs] == [t for t, _ in c.sensor_topics(sensors.config.names)]
    decoded = [decode_sensor(msg, t, sensors.config.names, slots)
               for (t, msg), (_, slots) in zip(msgs, c.sensor_topics(sensors.config.names), strict=True)]
    assert all(stamp == 7_000_000 for stamp, _ in decoded)
    assert np.concatenate([v for _, v in decoded]).tolist() == readings.tolist()
    imu = msgs[0][1]
    assert imu.header.frame_id == "body_leading" and imu.orientation_covariance[0] == -1.0
    assert imu.linear_acceleration_covariance[8] == sensors.sigma[0] ** 2
    assert list(msgs[-1][1].name) == ["leading_secondary", "trailing_secondary"]
    assert encode_sensors(7_000_000, None, readings) == []


def test_an_imu_from_the_wrong_place_or_with_nan_is_refused():
    from railmpc_core.params import load_params
    from railmpc_core.sensors import SensorModel, load_sensors
    from railmpc_msgs_py.convert import MessageError, decode_imu, encode_sensors

    sensors = SensorModel(load_params(), load_sensors())
    topic, msg = encode_sensors(0, sensors, np.zeros(6))[0]
    with pytest.raises(MessageError, match="frame_id = 'body_leading', expected 'bogie_leading'"):
        decode_imu(msg, "bogie_leading", topic)
    msg.linear_acceleration.z = float("nan")
    with pytest.raises(MessageError, match="not finite"):
        decode_imu(msg, "body_leading", topic)
    with pytest.raises(MessageError, match="not finite"):
        encode_sensors(0, sensors, np.array([np.nan, 0, 0, 0, 0, 0]))
