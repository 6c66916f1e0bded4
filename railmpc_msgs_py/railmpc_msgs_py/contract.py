"""The railmpc topic contract: every topic name, QoS profile, message type, field order and unit.

All topics use standard ``common_interfaces`` messages, so ``ros2 topic echo``, rosbag2, Foxglove and
PlotJuggler decode them with nothing to build (docs/architecture.md, "What lives where"). Every per-step
message is stamped with the *sample time* of the step it belongs to, ``t_k = k * dt`` (integer
nanoseconds, ``dt`` the vehicle sample time, 1 ms by default); the stamp is the step index on the wire,
in lock-step and in real time.
Units are SI on every topic.

======================================  ======================================  =============================
topic / type                            content (field order)                   QoS, who
======================================  ======================================  =============================
``/railmpc/track``                      wheel-rail vertical velocity Z0i' at    TRACK_QOS (reliable,
sensor_msgs/JointState                  the leading and trailing wheels (m/s):  keep-last 64). track -> sim.
                                        ``name = TRACK_JOINTS``,                Published ahead of the sim
                                        ``velocity = [leading, trailing]``,     by a small look-ahead
                                        position/effort empty; stamp t_k.       window (see below).
``/railmpc/vehicle``                    the measurement m[k] of                 CONTROL_QOS. sim ->
sensor_msgs/JointState                  railmpc_core.measurement, one message   controller (and tools).
                                        per step: ``name = VEHICLE_CHANNELS``
                                        (10 ``state/...`` then 5 ``sensor/...``),
                                        ``position = m[k]`` in CHANNEL_UNITS,
                                        velocity/effort empty; stamp t_k.
``/railmpc/vehicle/suspension``         the two secondary suspensions as        CONTROL_QOS. sim -> tools,
sensor_msgs/JointState                  prismatic joints: ``name =              tests (the force the sim
                                        SUSPENSION_JOINTS``, ``position`` =     actually applied).
                                        deflection Z3i-Z1i (m), ``velocity`` =
                                        deflection rate (m/s), ``effort`` =
                                        force applied during the sample that
                                        ended at t_k, u[k-1] (N); stamp t_k.
``/railmpc/actuator``                   actuator force set-points (N, positive  CONTROL_QOS. controller's
sensor_msgs/JointState                  pushing the body up): ``name =          ``topic`` driver -> sim.
                                        SUSPENSION_JOINTS``, ``effort = [Ul,
                                        Ur]``, position/velocity empty; stamp
                                        = stamp of the measurement answered;
                                        ``frame_id`` "" (a command) or
                                        "safety" (a zero from the watchdog or
                                        e-stop, repeating the last stamp).
``/railmpc/step``                       the step handshake: the sim is at step  STEP_QOS (reliable,
std_msgs/Header                         k and needs w[k] (and u[k]): stamp t_k, keep-last 1). sim -> track,
                                        sent at every STEP_EVERY-th step and    (STEP_EVERY < LOOKAHEAD,
                                        whenever the sim waits for w[k].        so w[k] is always there).
                                        ``frame_id`` = the run's descriptor
                                        (railmpc_core.loop.handshake: mode,
                                        steps, vehicle fingerprint).
``/railmpc/sensors/imu/<frame>``        one vertical accelerometer of the       CONTROL_QOS. sim -> the
sensor_msgs/Imu                         sensor set (railmpc_core.sensors):      controller with state_source
                                        ``frame_id`` = its place (body_leading, estimated (and tools), when
                                        bogie_trailing, ...), ``linear_         the sim publishes sensors.
                                        acceleration.z`` (m/s^2, x = y = 0),
                                        covariance diag(UNMEASURED_VARIANCE,
                                        UNMEASURED_VARIANCE, sigma^2);
                                        orientation and angular velocity not
                                        given (covariance[0] = -1); stamp t_k.
``/railmpc/sensors/deflection``         the deflection transducers of the set:  CONTROL_QOS. as above.
sensor_msgs/JointState                  ``name`` = their joints (leading_
                                        secondary, ...), ``position`` =
                                        readings (m); stamp t_k.
``/railmpc/estop``                      emergency stop: ``data = true``         ESTOP_QOS (reliable,
std_msgs/Bool                           engages; latched in the driver layer    transient-local, keep-last
                                        until the controller's ``~/reset_estop`` 1). anyone -> controller.
                                        service (std_srvs/Trigger) is called.
                                        ``false`` never releases.
``/clock``                              sim time t_k, once per step.            CLOCK_QOS (best-effort,
rosgraph_msgs/Clock                                                             keep-last 1, what rclpy's
                                                                                TimeSource subscribes with).
``/diagnostics``                        one DiagnosticStatus per node, name     DIAGNOSTICS_QOS (reliable,
diagnostic_msgs/DiagnosticArray         ``railmpc/<node>``, key/values          keep-last 10). every node.
                                        (counters, rejections by kind, and for
                                        the controller: path, solve time, gain
                                        age, deadline misses).
======================================  ======================================  =============================

Why these types. The secondary suspension is a prismatic joint between bogie and body, so JointState
fits it exactly and gives the actuator command a stamp and names. The measurement m[k] is sent as *one*
stamped, named JointState (a named vector: every channel in ``position``) because the controller needs
all of it every step and one message per step is what keeps the lock-step graph above 1000 steps/s
(measured here: one message each way 2500 round trips/s, three messages 1400). The channel names are
the core's STATE_NAMES / OUTPUT_NAMES prefixed ``state/`` and ``sensor/`` (the deflection is both a
state and a sensor reading; the prefix keeps names unique). It is the ground truth of the sim, for
analysis and for full-state control. A controller with ``state_source: estimated`` reads only the sensor
topics: an Imu per accelerometer (what a real accelerometer driver publishes) and one JointState of the
deflection transducers, all stamped t_k, so the sim can be swapped for hardware drivers.

Why these QoS. Control topics (vehicle, suspension, actuator) are best-effort keep-last depth 1: a
late sample is useless, the newest wins. The lock-step graph must not lose what it waits for, so: the
track stream is reliable with a depth larger than the look-ahead window (the track node never runs more
than LOOKAHEAD samples ahead of the newest /railmpc/step it saw, so nothing is ever overwritten); the
step handshake is reliable keep-last 1 (only the newest step matters); and the sim re-publishes its
measurement and step message when it has waited RESEND_PERIOD for a command or track sample, the
controller answering a repeated stamp with its cached command (it never steps its controller twice for
one stamp). So a lost best-effort sample costs RESEND_PERIOD of wall time, never a different result.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray as DiagnosticArray  # re-exported: the contract's types
from railmpc_core.graph import MODES as MODES  # re-exported: lockstep, realtime (defined without ROS)
from railmpc_core.sensors import ACCELEROMETER, CATALOGUE
from railmpc_core.vehicle import OUTPUT_NAMES, STATE_NAMES, STATE_UNITS
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as Clock
from sensor_msgs.msg import Imu as Imu
from sensor_msgs.msg import JointState as JointState
from std_msgs.msg import Bool as Bool
from std_msgs.msg import Header as Header

# ---- topic names -------------------------------------------------------------------------------
TRACK_TOPIC = "/railmpc/track"
VEHICLE_TOPIC = "/railmpc/vehicle"
SUSPENSION_TOPIC = "/railmpc/vehicle/suspension"
ACTUATOR_TOPIC = "/railmpc/actuator"
ACTUATOR_MEASURED_TOPIC = "/railmpc/actuator/measured"  # what the actuators did (load cells), for the sim
STEP_TOPIC = "/railmpc/step"
ESTOP_TOPIC = "/railmpc/estop"
CLOCK_TOPIC = "/clock"
DIAGNOSTICS_TOPIC = "/diagnostics"
ESTOP_RESET_SERVICE = "reset_estop"  # private to the controller node: /controller/reset_estop
IMU_TOPIC_PREFIX = "/railmpc/sensors/imu/"  # + the accelerometer's frame
DEFLECTION_TOPIC = "/railmpc/sensors/deflection"
UNMEASURED_VARIANCE = 1e6  # (m/s^2)^2: the variance given for an Imu's unmeasured x and y axes
IMU_TOPICS = tuple(IMU_TOPIC_PREFIX + frame for kind, frame in CATALOGUE.values() if kind == ACCELEROMETER)


def sensor_topics(names: tuple[str, ...]) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """(topic, the indices into s[k] it carries) of a sensor set: one Imu per accelerometer, in set order,
    then the deflection JointState (when the set has deflection transducers)."""
    imu = [(IMU_TOPIC_PREFIX + CATALOGUE[n][1], (i,)) for i, n in enumerate(names) if CATALOGUE[n][0] == ACCELEROMETER]
    defl = tuple(i for i, n in enumerate(names) if CATALOGUE[n][0] != ACCELEROMETER)
    return tuple(imu) + (((DEFLECTION_TOPIC, defl),) if defl else ())

TOPIC_TYPES: dict[str, type] = {
    TRACK_TOPIC: JointState,
    VEHICLE_TOPIC: JointState,
    SUSPENSION_TOPIC: JointState,
    ACTUATOR_TOPIC: JointState,
    ACTUATOR_MEASURED_TOPIC: JointState,
    STEP_TOPIC: Header,
    ESTOP_TOPIC: Bool,
    CLOCK_TOPIC: Clock,
    DIAGNOSTICS_TOPIC: DiagnosticArray,
    DEFLECTION_TOPIC: JointState,
    **{topic: Imu for topic in IMU_TOPICS},
}

# ---- names in the messages (field order) ---------------------------------------------------------
TRACK_JOINTS = ("leading_wheel", "trailing_wheel")
SUSPENSION_JOINTS = ("leading_secondary", "trailing_secondary")
VEHICLE_CHANNELS = tuple(f"state/{n}" for n in STATE_NAMES) + tuple(f"sensor/{n}" for n in OUTPUT_NAMES)
CHANNEL_UNITS = tuple(STATE_UNITS) + ("m/s^2", "m/s^2", "m/s^2", "m", "m")
assert len(VEHICLE_CHANNELS) == len(set(VEHICLE_CHANNELS)) == len(CHANNEL_UNITS) == 15

SAFETY_FRAME = "safety"  # header.frame_id of a zero commanded by the safety layer (watchdog, e-stop)

# ---- QoS -----------------------------------------------------------------------------------------
LOOKAHEAD = 32  # samples the track node may publish ahead of the newest step it saw (32 ms of slack in real time)
STEP_EVERY = LOOKAHEAD // 2  # the sim publishes /railmpc/step at every STEP_EVERY-th step (and when waiting)
RESEND_PERIOD = 0.02  # s of wall time the lock-step sim waits before re-publishing a step
START_SETTLE = 1.0  # s a publisher waits after its awaited subscribers (e.g. a recorder) matched, before step 0

CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
TRACK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=8 * LOOKAHEAD,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
STEP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
ESTOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# (topic, message type, QoS) of every topic of the graph, for tools (the recorder).
TOPICS: tuple[tuple[str, type, QoSProfile], ...] = (
    (TRACK_TOPIC, JointState, TRACK_QOS),
    (VEHICLE_TOPIC, JointState, CONTROL_QOS),
    (SUSPENSION_TOPIC, JointState, CONTROL_QOS),
    (ACTUATOR_TOPIC, JointState, CONTROL_QOS),
    (ACTUATOR_MEASURED_TOPIC, JointState, CONTROL_QOS),
    (STEP_TOPIC, Header, STEP_QOS),
    (ESTOP_TOPIC, Bool, ESTOP_QOS),
    (CLOCK_TOPIC, Clock, CLOCK_QOS),
    (DIAGNOSTICS_TOPIC, DiagnosticArray, DIAGNOSTICS_QOS),
    (DEFLECTION_TOPIC, JointState, CONTROL_QOS),
    *((topic, Imu, CONTROL_QOS) for topic in IMU_TOPICS),
)


def hot_publisher_events() -> PublisherEventCallbacks:
    """No QoS-event handlers on the per-step publishers: each one costs executor time every wake-up."""
    return PublisherEventCallbacks(use_default_callbacks=False)


def hot_subscription_events() -> SubscriptionEventCallbacks:
    """No QoS-event handlers on the per-step subscriptions (see hot_publisher_events)."""
    return SubscriptionEventCallbacks(use_default_callbacks=False)
