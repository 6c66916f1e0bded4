"""What every railmpc node process shares: start-up, a clean stop on SIGINT/SIGTERM, exit status.

`run_node(factory)` initialises rclpy with the process arguments (so ``--ros-args --params-file ...``
works as with ``ros2 run``), builds the node, spins it on a persistent executor, and turns a
configuration error at start into one log line and exit status 2. A node that finishes its job by
itself (the sim at the end of a run) calls `request_stop()`.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from railmpc_msgs_py.convert import MessageError

CONFIG_EXIT = 2
_stop = threading.Event()


def request_stop() -> None:
    """Ask `run_node` to return (from any thread)."""
    _stop.set()


def stop_requested() -> bool:
    return _stop.is_set()


def set_realtime_priority(priority: int, logger: Any = None) -> bool:
    """SCHED_FIFO at `priority` for every thread of this process (the DDS threads too); False if refused."""
    try:
        for tid in os.listdir("/proc/self/task"):
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        if logger is not None:
            logger.warning(f"realtime_priority {priority}: not allowed here ({exc}); normal scheduling")
        return False
    return True


def run_node(factory: Callable[[], Node], argv: list[str] | None = None) -> int:
    """Run one node until SIGINT/SIGTERM or `request_stop()`; 0 on a clean stop, 2 on a config error."""
    from railmpc_core.errors import ConfigError

    try:
        rclpy.init(args=sys.argv if argv is None else argv)
    except Exception as exc:  # noqa: BLE001 - rcl's own error (bad --ros-args, unreadable parameter file)
        print(f"error: cannot start: {exc}", file=sys.stderr, flush=True)
        return CONFIG_EXIT
    node: Node | None = None
    try:
        try:
            node = factory()
        except (ConfigError, MessageError, ValueError) as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return CONFIG_EXIT
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        run = getattr(node, "run", None)
        if callable(run):
            run(executor)
        else:
            while rclpy.ok() and not _stop.is_set():
                executor.spin_once(timeout_sec=0.1)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        close = getattr(node, "close", None)
        if callable(close):
            close()
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
