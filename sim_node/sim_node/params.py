"""The sim node's parameters (declared by sim_node.node; ros2_ws/params/railmpc.yaml is generated from them),
and the core objects they build."""

from __future__ import annotations

import time
from typing import Any

from railmpc_core.graph import MODES
from railmpc_core.loop.guard import ActuatorRating
from railmpc_core.loop.lockstep import LockstepStepper, LockstepTimeouts
from railmpc_core.loop.plant_run import PlantRun
from railmpc_core.loop.realtime import RealtimeLimits, RealtimeTicker
from railmpc_core.params import VehicleParams
from railmpc_core.sensors import SensorModel
from railmpc_msgs_py.params import SENSOR_PARAMS, ParamSpec, sensor_config
from railmpc_msgs_py.runtime import AFFINITY_PARAM, CPU_LATENCY_PARAM, PRIORITY_PARAM

from railmpc_msgs_py import contract as c

LOCKSTEP, REALTIME, RATING = LockstepTimeouts(), RealtimeLimits(), ActuatorRating()
FORCE_SOURCES = ("command", "measured")
PARAMS = (
    ParamSpec("vehicle_params", "", "vehicle parameter YAML (empty: the core's shipped set)", read_only=True),
    ParamSpec("mode", "lockstep", "lockstep (deterministic) or realtime (1 kHz wall clock)", True, choices=MODES),
    ParamSpec(
        "force_source",
        "command",
        "the force applied to the vehicle: command (/railmpc/actuator, an ideal actuator) or measured "
        "(/railmpc/actuator/measured, what the actuators applied)",
        read_only=True,
        choices=FORCE_SOURCES,
    ),
    ParamSpec("duration", 2.0, "run length, s (the track node follows it)", read_only=True, low=0.001, high=1e5),
    ParamSpec(
        "command_timeout",
        REALTIME.command_timeout,
        "realtime: zero force when the newest command is older than this (counted from the measurement it "
        "answers; an on-time command is one period old when applied), s (run time: lower only)",
        low=0.002,
        high=1.0,
        tighten_only=True,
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
        "actuator_max_force",
        RATING.max_force,
        "the actuator's rating: it never applies more, whatever it is commanded, N per actuator",
        read_only=True,
        low=1.0,
        high=1e6,
    ),
    ParamSpec(
        "actuator_slew_rate",
        RATING.max_slew_rate,
        "the actuator's own slew-rate limit (zero force is applied at once), N/s",
        read_only=True,
        low=1.0,
        high=1e12,
    ),
    ParamSpec(
        "lockstep_command_timeout",
        LOCKSTEP.command,
        "lockstep: wall time to wait for the command of a step before applying zero force, s (run time: lower only)",
        low=0.1,
        high=3600.0,
        tighten_only=True,
    ),
    ParamSpec(
        "track_timeout",
        LOCKSTEP.track,
        "lockstep: wall time to wait for a track sample, once the track node has been sending, before the run "
        "stops with a fault, s",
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


FORCE_TOPICS = {"command": c.ACTUATOR_TOPIC, "measured": c.ACTUATOR_MEASURED_TOPIC}


def plant_side(
    p: dict[str, Any], vehicle: VehicleParams, force_topic: str
) -> tuple[PlantRun, LockstepStepper | RealtimeTicker, SensorModel | None]:
    """The core's plant side the parameters describe: the run (with the actuator's own rating), its stepper
    for the mode, and the sensor model when the sim publishes sensor readings."""
    rating = ActuatorRating(p["actuator_max_force"], p["actuator_slew_rate"])
    plant = PlantRun.for_vehicle(vehicle, p["duration"], p["mode"], time.monotonic, "node 'sim' parameter 'duration'",
                                 force_topic, c.TRACK_TOPIC, rating)
    stepper: LockstepStepper | RealtimeTicker
    if p["mode"] == "lockstep":
        timeouts = LockstepTimeouts(p["lockstep_command_timeout"], p["track_timeout"], c.RESEND_PERIOD)
        stepper = LockstepStepper(plant, timeouts, c.STEP_EVERY)
    else:
        stepper = RealtimeTicker(plant, RealtimeLimits(p["command_timeout"], p["track_hold"]), c.STEP_EVERY)
    sensors = SensorModel(vehicle, sensor_config(p, "node 'sim'")) if p["publish_sensors"] else None
    return plant, stepper, sensors
