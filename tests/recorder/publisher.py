"""A small test publisher process: N messages at R Hz on a few topics, then a JSON line with the counts.

    python publisher.py --count 500 --rate 1000 [--wait-subscribers 1] [--forever]

Topics: /test/joint (sensor_msgs/JointState, best effort), /test/imu (sensor_msgs/Imu, reliable),
/diagnostics (diagnostic_msgs/DiagnosticArray, reliable, every 100th step). Message k carries k in
position[0] / linear_acceleration.z and stamp = k ms, so a reader can check every message.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

TOPICS = (
    ("/test/joint", "sensor_msgs/msg/JointState", "best_effort"),
    ("/test/imu", "sensor_msgs/msg/Imu", "reliable"),
    ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "reliable"),
)
TOPIC_ARGS = [f"--topic={name}:{t}:{rel}" for name, t, rel in TOPICS[:2]]


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--wait-subscribers", type=int, default=1)
    parser.add_argument("--forever", action="store_true", help="keep publishing until killed")
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node("test_publisher")
    best_effort = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
    joint = node.create_publisher(JointState, TOPICS[0][0], best_effort)
    imu = node.create_publisher(Imu, TOPICS[1][0], reliable)
    diag = node.create_publisher(DiagnosticArray, TOPICS[2][0], reliable)
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and min(p.get_subscription_count() for p in (joint, imu, diag)) < (
        args.wait_subscribers
    ):
        time.sleep(0.05)
    time.sleep(0.3)  # let the DDS matching settle after discovery
    counts = {name: 0 for name, _, _ in TOPICS}
    period = 1.0 / args.rate
    start = time.monotonic()
    k = 0
    while args.forever or k < args.count:
        stamp_sec, stamp_ns = divmod(k, 1000)
        js = JointState()
        js.header.stamp.sec, js.header.stamp.nanosec = stamp_sec, stamp_ns * 1_000_000
        js.name = ["leading", "trailing"]
        js.position = [float(k), 0.001 * k]
        js.velocity = [0.0, 0.0]
        js.effort = [1.0, -1.0]
        joint.publish(js)
        counts[TOPICS[0][0]] += 1
        im = Imu()
        im.header.stamp = js.header.stamp
        im.linear_acceleration.z = float(k)
        imu.publish(im)
        counts[TOPICS[1][0]] += 1
        if k % 100 == 0:
            d = DiagnosticArray()
            d.header.stamp = js.header.stamp
            d.status = [DiagnosticStatus(name="test", message=f"step {k}")]
            diag.publish(d)
            counts[TOPICS[2][0]] += 1
        if args.forever and k % 100 == 0:
            sys.stdout.write(json.dumps({"published": counts}) + "\n")
            sys.stdout.flush()
        k += 1
        delay = start + k * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    time.sleep(0.5)  # reliable topics: let the last samples be acknowledged
    sys.stdout.write(json.dumps({"published": counts}) + "\n")
    sys.stdout.flush()
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
