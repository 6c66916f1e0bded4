"""What the ROS node graph shares with the tools that run without ROS: its run modes and its time base.

Every per-step message of the graph is stamped t_k = k * dt in integer nanoseconds (a
builtin_interfaces Time: `sec` seconds plus `nanosec` nanoseconds). `railmpc_msgs_py.contract` and
`railmpc_msgs_py.convert` re-export these names; the recorder's analyser uses them with no ROS installed.
"""

from __future__ import annotations

MODES = ("lockstep", "realtime")  # how the sim steps: on the controller's answer, or at a wall-clock rate
NS_PER_S = 1_000_000_000


def to_ns(sec: int, nanosec: int) -> int:
    """`sec` s plus `nanosec` ns (a Time or Duration's two fields) in integer nanoseconds."""
    return int(sec) * NS_PER_S + int(nanosec)


def from_ns(ns: int) -> tuple[int, int]:
    """The inverse of `to_ns`: (sec, nanosec) with 0 <= nanosec < 1e9."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec, nanosec
