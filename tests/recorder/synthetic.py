"""Write a railmpc-shaped log from arrays, without ROS: CDR serialised by `rosbags` (an independent encoder).

The topics and their content follow railmpc_msgs_py.contract: /railmpc/vehicle JointState position = m[k]
stamped t_k, /railmpc/actuator effort = u[k] with the stamp of m[k], /railmpc/vehicle/suspension effort =
u[k-1] stamped t_k. The roles are stored in the `railmpc` metadata record, as the recorder does.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from recorder.mcap_writer import McapWriter, OfferedQos
from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = "sensor_msgs/msg/JointState"
ROLES = {
    "vehicle": "/railmpc/vehicle",
    "actuator": "/railmpc/actuator",
    "suspension": "/railmpc/vehicle/suspension",
    "track": "/railmpc/track",
    "step": "/railmpc/step",
}
EPOCH_NS = 1_700_000_000 * 1_000_000_000  # wall-clock origin of the log times


def joint_state_cdr(stamp_ns: int, names: list[str], position=(), velocity=(), effort=()) -> bytes:
    t = TYPESTORE.types
    msg = t[JOINT_STATE](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=""
        ),
        name=names,
        position=np.ascontiguousarray(position, dtype=np.float64),
        velocity=np.ascontiguousarray(velocity, dtype=np.float64),
        effort=np.ascontiguousarray(effort, dtype=np.float64),
    )
    return bytes(TYPESTORE.serialize_cdr(msg, JOINT_STATE))


def diagnostics_cdr(stamp_ns: int) -> bytes:
    t = TYPESTORE.types
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=""
    )
    msg = t["diagnostic_msgs/msg/DiagnosticArray"](header=header, status=[])
    return bytes(TYPESTORE.serialize_cdr(msg, "diagnostic_msgs/msg/DiagnosticArray"))


def write_run(
    path: Path, m: np.ndarray, u: np.ndarray, dt: float, controller: str = "synthetic", diagnostics: bool = False, **kw
) -> Path:
    """A complete log of m[k] (n, 15) and u[k] (n, 2) sampled every dt s (and an empty /diagnostics each
    second with `diagnostics`)."""
    dt_ns = int(round(dt * 1e9))
    config = {"controller": controller, "contract_topics": json.dumps(ROLES), "seed": "0"}
    with McapWriter(path, run_config=config, **kw) as w:
        qos = [OfferedQos(history="unknown", depth=0, reliability="best_effort")]
        ch_v = w.add_topic(ROLES["vehicle"], JOINT_STATE, qos)
        ch_a = w.add_topic(ROLES["actuator"], JOINT_STATE, qos)
        ch_s = w.add_topic(ROLES["suspension"], JOINT_STATE, qos)
        ch_d = w.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", qos) if diagnostics else None
        names = [f"m{i}" for i in range(m.shape[1])]
        ends = ["leading_secondary", "trailing_secondary"]
        for k in range(m.shape[0]):
            stamp = k * dt_ns
            log = EPOCH_NS + stamp
            w.write(ch_v, joint_state_cdr(stamp, names, position=m[k]), log + 1000, log, k + 1)
            w.write(ch_a, joint_state_cdr(stamp, ends, effort=u[k]), log + 2000, log + 1500, k + 1)
            previous = u[k - 1] if k else np.zeros(2)
            w.write(ch_s, joint_state_cdr(stamp, ends, position=m[k, 13:15], effort=previous), log + 1100, log, k + 1)
            if ch_d is not None and k % round(1 / dt) == 0:
                w.write(ch_d, diagnostics_cdr(stamp), log + 3000, log + 3000, k + 1)
    return path


def write_track(path: Path, w: np.ndarray, dt: float) -> Path:
    """A log of the track topic alone: w[k] (n, 2) m/s as JointState velocity stamped t_k."""
    dt_ns = int(round(dt * 1e9))
    qos = [OfferedQos(history="unknown", depth=0, reliability="reliable")]
    with McapWriter(path, run_config={"contract_topics": json.dumps(ROLES)}) as writer:
        ch = writer.add_topic(ROLES["track"], JOINT_STATE, qos)
        for k in range(w.shape[0]):
            stamp = k * dt_ns
            data = joint_state_cdr(stamp, ["leading_wheel", "trailing_wheel"], velocity=w[k])
            writer.write(ch, data, EPOCH_NS + stamp, EPOCH_NS + stamp, k + 1)
    return path
