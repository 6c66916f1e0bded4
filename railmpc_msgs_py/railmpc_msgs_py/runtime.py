"""What every railmpc node process shares: start-up, a clean stop on SIGINT/SIGTERM, exit status, and
the hot loop that takes the per-step messages without the executor's overhead.

`run_node(factory)` initialises rclpy with the process arguments (so ``--ros-args --params-file ...``
works as with ``ros2 run``), builds the node, spins it on a persistent executor, and turns a
configuration error at start into one log line and exit status 2. A node that finishes its job by
itself (the sim at the end of a run) calls `request_stop()`.
"""

from __future__ import annotations

import gc
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription
from rclpy.utilities import ok as ros_ok

from railmpc_msgs_py.contract import START_SETTLE
from railmpc_msgs_py.convert import MessageError

CONFIG_EXIT = 2
_stop = threading.Event()


def request_stop() -> None:
    """Ask `run_node` to return (from any thread)."""
    _stop.set()


def stop_requested() -> bool:
    return _stop.is_set()


def quiet_gc() -> None:
    """For a real-time loop: move everything allocated so far (modules, the model, rclpy) out of the
    cyclic collector's reach, so that its full collections stay short (they otherwise scan the whole heap,
    milliseconds with numpy/scipy/rclpy loaded)."""
    gc.collect()
    gc.freeze()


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
            while ros_ok() and not _stop.is_set():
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
        if ros_ok():
            rclpy.try_shutdown()  # type: ignore[attr-defined]


def stop_thread(executor: Executor, thread: threading.Thread) -> None:
    """Stop a `spin_in_thread` thread and wait for it (before any node is destroyed under it)."""
    _stop.set()
    try:
        executor.wake()
    except Exception:  # noqa: BLE001 - already shut down
        pass
    thread.join(2.0)


def spin_in_thread(executor: Executor, name: str = "railmpc-executor") -> threading.Thread:
    """Spin `executor` (parameters, services, timers, slow topics) in a daemon thread until stop."""

    def spin() -> None:
        try:
            while ros_ok() and not _stop.is_set():
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass

    thread = threading.Thread(target=spin, name=name, daemon=True)
    thread.start()
    return thread


class HotLoop:
    """The per-step subscriptions of a node, waited on with one rcl wait set and taken directly.

    rclpy's executors rebuild their wait set from every entity of their nodes at each wake-up (about
    0.1-0.2 ms of Python per message here); the 1 kHz path cannot afford it. The hot subscriptions live on
    a node of their own (``<name>_io``, not in any executor), and `spin_once` waits on just them plus the
    SIGINT guard condition, then takes every queued message and calls its callback. Everything else of the
    node (parameters, services, timers, /diagnostics) stays on the normal executor, in another thread.
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        self.entries: list[tuple[Subscription, Callable[[Any], None]]] = []
        self.guard = SignalHandlerGuardCondition(context=node.context)
        self._wait_set: Any = None

    def subscribe(
        self, msg_type: type, topic: str, callback: Callable[[Any], None], qos: Any, **kw: Any
    ) -> Subscription:
        sub = self.node.create_subscription(msg_type, topic, _never_called, qos, **kw)
        self.entries.append((sub, callback))
        self._wait_set = None
        return sub

    def spin_once(self, timeout_sec: float) -> int:
        """Wait up to `timeout_sec` for messages; run the callbacks of all that came; their number."""
        if self._wait_set is None:
            self._wait_set = _rclpy.WaitSet(len(self.entries), 1, 0, 0, 0, 0, self.node.context.handle)
        ws = self._wait_set
        ws.clear_entities()
        for sub, _ in self.entries:
            ws.add_subscription(sub.handle)
        ws.add_guard_condition(self.guard.handle)
        ws.wait(max(int(timeout_sec * 1e9), 0))
        ready = ws.get_ready_entities("subscription")
        count = 0
        if not ready:
            return 0
        for sub, callback in self.entries:
            if sub.handle.pointer not in ready:
                continue
            while True:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is None:
                    break
                callback(taken[0])
                count += 1
        return count

    def spin(self) -> None:
        """Until SIGINT/SIGTERM or `request_stop()`."""
        while ros_ok() and not _stop.is_set():
            try:
                self.spin_once(0.1)
            except Exception:
                if ros_ok() and not _stop.is_set():
                    raise
                return  # the context went down while waiting (SIGINT/SIGTERM)

    def destroy(self) -> None:
        self.guard.destroy()
        self.node.destroy_node()


def _never_called(msg: Any) -> None:  # pragma: no cover - the hot loop takes the messages itself
    raise AssertionError("a hot subscription was spun by an executor")


class SubscriberGate:
    """Holds a node's first sample until each of its publishers has its awaited matched subscribers.

    The counts are the writers' side of the match; a best-effort reader drops what arrives before it has
    matched the writer in turn, so with `settle` (subscribers awaited beyond the graph's own, e.g. a
    recorder) the gate opens START_SETTLE s after the counts are first all reached."""

    def __init__(self, awaited: Sequence[tuple[Any, int]], settle: bool) -> None:
        self.awaited, self.settle = list(awaited), settle
        self.since: float | None = None

    def ready(self) -> bool:
        if any(publisher.get_subscription_count() < n for publisher, n in self.awaited):
            self.since = None
            return False
        if not self.settle:
            return True
        if self.since is None:
            self.since = time.monotonic()
        return time.monotonic() - self.since >= START_SETTLE
