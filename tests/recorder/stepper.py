"""A stand-in for the lock-step sim: receives /railmpc/track samples and publishes /railmpc/step t_k after
sample k arrived, recording how far ahead of the newest step the track ever was. Prints a JSON line."""

from __future__ import annotations

import json
import sys
import time

import rclpy
from railmpc_core.graph import to_ns
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header


def main() -> int:
    n = int(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node("test_stepper")
    received: list[tuple[int, float]] = []
    ahead = [0]
    step_pub = node.create_publisher(
        Header, "/railmpc/step", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    )
    newest_step = [-1]

    def on_track(msg: JointState) -> None:
        k = to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec) // 1_000_000
        received.append((k, msg.velocity[0]))
        ahead[0] = max(ahead[0], k - newest_step[0])

    node.create_subscription(
        JointState, "/railmpc/track", on_track, QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=64)
    )
    deadline = time.monotonic() + 30
    while len(received) < n and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
        # step k once sample k is here (the sim's need), one step at a time
        if received and newest_step[0] + 1 <= received[-1][0] and len(received) > newest_step[0] + 1:
            newest_step[0] += 1
            h = Header(frame_id="lockstep")
            h.stamp.sec, h.stamp.nanosec = divmod(newest_step[0] * 1_000_000, 1_000_000_000)
            step_pub.publish(h)
    print(json.dumps({"received": [k for k, _ in received], "values": [v for _, v in received], "ahead": ahead[0]}))
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
