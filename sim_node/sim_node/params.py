"""The sim node's parameters (declared by sim_node.node; ros2_ws/params/railmpc.yaml is generated from them)."""

from __future__ import annotations

from railmpc_core.graph import MODES
from railmpc_core.loop.lockstep import LockstepTimeouts
from railmpc_core.loop.realtime import RealtimeLimits
from railmpc_msgs_py.params import SENSOR_PARAMS, ParamSpec
from railmpc_msgs_py.runtime import AFFINITY_PARAM, CPU_LATENCY_PARAM, PRIORITY_PARAM

LOCKSTEP, REALTIME = LockstepTimeouts(), RealtimeLimits()
PARAMS = (
    ParamSpec("vehicle_params", "", "vehicle parameter YAML (empty: the core's shipped set)", read_only=True),
    ParamSpec("mode", "lockstep", "lockstep (deterministic) or realtime (1 kHz wall clock)", True, choices=MODES),
    ParamSpec("duration", 2.0, "run length, s (the track node follows it)", read_only=True, low=0.001, high=1e5),
    ParamSpec(
        "command_timeout",
        REALTIME.command_timeout,
        "realtime: zero force when the newest command is older than this, s",
        low=0.001,
        high=1.0,
    ),
    ParamSpec(
        "track_hold",
        REALTIME.track_hold,
        "realtime: a missing track sample is replaced by the last one at most this many samples in a row, "
        "then the run stops with a fault",
        read_only=True,
        low=0,
        high=1000,
    ),
    ParamSpec(
        "lockstep_command_timeout",
        LOCKSTEP.command,
        "lockstep: wall time to wait for the command of a step before applying zero force, s",
        low=0.1,
        high=3600.0,
    ),
    ParamSpec(
        "track_timeout",
        LOCKSTEP.track,
        "lockstep: wall time to wait for a track sample before the run stops with a fault, s",
        low=0.1,
        high=3600.0,
    ),
    ParamSpec("start_timeout", 30.0, "realtime: wait this long for the graph to connect, s", True, 1.0, 600.0),
    PRIORITY_PARAM,
    CPU_LATENCY_PARAM,
    AFFINITY_PARAM,
    ParamSpec("publish_suspension", True, "publish /railmpc/vehicle/suspension every step", read_only=True),
    ParamSpec("publish_sensors", False, "publish the sensor readings (Imu per accelerometer, deflection JointState) "
              "every step", read_only=True),
    *SENSOR_PARAMS,
    ParamSpec(
        "output_dir",
        "",
        "write sim_run.npz and sim_summary.json here at the end (empty: a new folder sim-<date>-<time> in the "
        "working directory)",
        True,
    ),
    ParamSpec("exit_when_done", True, "exit after the last step", read_only=True),
    ParamSpec("diagnostics_period", 1.0, "period of /diagnostics, s", read_only=True, low=0.05, high=60.0),
    ParamSpec(
        "min_vehicle_subscribers",
        1,
        "step 0 waits until the vehicle topic has this many matched subscribers (2: controller and recorder)",
        read_only=True,
        low=0,
        high=100,
    ),
    ParamSpec(
        "min_sensor_subscribers",
        1,
        "with publish_sensors: step 0 waits until each sensor topic has this many matched subscribers",
        read_only=True,
        low=0,
        high=100,
    ),
    ParamSpec(
        "min_suspension_subscribers",
        0,
        "step 0 waits until the suspension topic has this many matched subscribers (1 with a recorder)",
        read_only=True,
        low=0,
        high=100,
    ),
)
