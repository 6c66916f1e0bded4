"""What a real-time node asks of the operating system (railmpc_msgs_py.runtime.RealtimeTuning)."""

from __future__ import annotations

import os
import struct
import sys
import threading
from pathlib import Path

import pytest
from railmpc_msgs_py.runtime import (
    _NORMAL_THREADS,
    CPU_LATENCY_DEVICE,
    GIL_SWITCH_INTERVAL,
    RealtimeTuning,
    _each_thread,
    parse_cpu_list,
    set_realtime_priority,
)


def current_cpu_latency_request() -> int:
    """The kernel's aggregated PM QoS CPU latency (the smallest request held), us."""
    with open(CPU_LATENCY_DEVICE, "rb") as f:
        return int(struct.unpack("i", f.read(4))[0])


def latency_requests_held_here() -> int:
    """How many PM QoS requests this process holds (its open descriptors on the device)."""
    fds = Path("/proc/self/fd")
    return sum(1 for fd in fds.iterdir() if os.path.realpath(fd) == CPU_LATENCY_DEVICE)


def can_hold_latency() -> bool:
    """Whether this process may hold a PM QoS request (tried, not guessed from the file mode)."""
    try:
        os.close(os.open(CPU_LATENCY_DEVICE, os.O_WRONLY))
    except OSError:
        return False
    return True


def can_use_fifo() -> bool:
    """Whether this process may use SCHED_FIFO (root without CAP_SYS_NICE may not)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except OSError:
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


def test_cpu_lists_are_read_as_taskset_reads_them() -> None:
    cpus = sorted(os.sched_getaffinity(0))
    assert parse_cpu_list("", "x") == frozenset()
    assert parse_cpu_list(str(cpus[0]), "x") == {cpus[0]}
    assert parse_cpu_list(f"{cpus[0]}-{cpus[-1]}", "x") == set(cpus)
    assert parse_cpu_list(f" {cpus[0]} , {cpus[-1]} ", "x") == {cpus[0], cpus[-1]}


@pytest.mark.parametrize(
    ("text", "complaint"),
    [("a", "'a' is not a CPU number"), ("2-1", "'2-1' is not a valid CPU range"), ("-1", "'-1' is not a CPU number")],
)
def test_a_bad_cpu_list_names_the_value_and_its_source(text: str, complaint: str) -> None:
    with pytest.raises(ValueError, match=complaint) as err:
        parse_cpu_list(text, "node 'sim' parameter 'cpu_affinity'")
    assert f"node 'sim' parameter 'cpu_affinity' = '{text}'" in str(err.value)


def test_a_cpu_this_machine_lacks_is_refused() -> None:
    missing = max(os.sched_getaffinity(0)) + 1
    with pytest.raises(ValueError, match=rf"CPU\(s\) \[{missing}\] not available here"):
        parse_cpu_list(str(missing), "node 'sim' parameter 'cpu_affinity'")


@pytest.mark.skipif(not can_hold_latency(), reason=f"{CPU_LATENCY_DEVICE} not writable here")
def test_the_cpu_latency_request_is_held_while_the_node_runs_and_released_after() -> None:
    before = current_cpu_latency_request()
    assert latency_requests_held_here() == 0
    tuning = RealtimeTuning(priority=0, cpu_latency_us=0)
    tuning.apply()
    try:
        assert latency_requests_held_here() == 1 and current_cpu_latency_request() == 0, "the kernel holds it"
        assert tuning.values()["cpu_latency_us_held"] == 0
        tuning.apply()  # applying again (after discovery) opens no second request
        assert latency_requests_held_here() == 1
    finally:
        tuning.release()
    assert latency_requests_held_here() == 0 and tuning.values()["cpu_latency_us_held"] == -1
    assert current_cpu_latency_request() == before, "released: the system's own value again"


def test_no_cpu_latency_request_when_switched_off() -> None:
    tuning = RealtimeTuning(priority=0, cpu_latency_us=-1)
    tuning.apply()
    assert tuning.values()["cpu_latency_us_held"] == -1
    assert sys.getswitchinterval() == pytest.approx(GIL_SWITCH_INTERVAL), "the GIL switch interval is always set"


def test_a_refused_request_is_logged_once_and_the_node_runs_on(monkeypatch: pytest.MonkeyPatch) -> None:
    import railmpc_msgs_py.runtime as runtime

    monkeypatch.setattr(runtime, "CPU_LATENCY_DEVICE", "/nonexistent/cpu_dma_latency")
    warnings: list[str] = []

    class Logger:
        def warning(self, text: str) -> None:
            warnings.append(text)

    tuning = RealtimeTuning(priority=0, cpu_latency_us=0, logger=Logger())
    tuning.apply()
    tuning.apply()
    assert len(warnings) == 1 and "cpu_latency_us 0: cannot hold /nonexistent/cpu_dma_latency" in warnings[0]
    assert tuning.values()["cpu_latency_us_held"] == -1


@pytest.mark.skipif(not can_use_fifo(), reason="SCHED_FIFO refused here")
def test_fifo_for_every_thread_but_the_executors() -> None:
    started, done = threading.Barrier(3), threading.Event()
    tids: dict[str, int] = {}

    def worker(name: str) -> None:
        tids[name] = threading.get_native_id()
        if name == "executor":  # what spin_in_thread registers
            _NORMAL_THREADS.add(tids[name])
        started.wait(10.0)
        done.wait(10.0)

    threads = [threading.Thread(target=worker, args=(name,)) for name in ("executor", "dds")]
    for t in threads:
        t.start()
    started.wait(10.0)
    try:
        assert set_realtime_priority(7)
        assert os.sched_getscheduler(tids["dds"]) == os.SCHED_FIFO
        assert os.sched_getparam(tids["dds"]).sched_priority == 7
        assert os.sched_getscheduler(threading.get_native_id()) == os.SCHED_FIFO
        assert os.sched_getscheduler(tids["executor"]) == os.SCHED_OTHER
    finally:
        done.set()
        for t in threads:
            t.join()
        _NORMAL_THREADS.discard(tids["executor"])
        _each_thread(lambda tid: os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0)))


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="one CPU only")
def test_affinity_applies_to_every_thread_of_the_process() -> None:
    everything = os.sched_getaffinity(0)
    cpu = min(everything)
    started, done = threading.Event(), threading.Event()
    tid: list[int] = []

    def worker() -> None:
        tid.append(threading.get_native_id())
        started.set()
        done.wait(10.0)

    t = threading.Thread(target=worker)
    t.start()
    started.wait(10.0)
    tuning = RealtimeTuning(priority=0, cpu_latency_us=-1, cpus=frozenset({cpu}))
    try:
        tuning.apply()
        assert os.sched_getaffinity(tid[0]) == {cpu}
        assert os.sched_getaffinity(0) == {cpu}
        assert tuning.values()["cpus"] == str(cpu)
    finally:
        done.set()
        t.join()
        os.sched_setaffinity(0, everything)


def test_a_signal_that_shuts_the_context_down_mid_spin_is_a_stop_not_a_fault() -> None:
    """SIGINT shuts rcl down under a spinning executor, which then fails to build its wait set (RCLError):
    the node must exit 0, as on any clean stop. A failure while the context is up still propagates."""
    import rclpy
    from railmpc_msgs_py.runtime import spin_until_stopped

    rclpy.init()
    calls = []

    def spin_once_during_shutdown(timeout: float) -> None:
        calls.append(timeout)
        rclpy.shutdown()  # what rclpy's signal handler does
        raise RuntimeError("failed to initialize wait set: the given context is not valid")

    spin_until_stopped(spin_once_during_shutdown)  # returns, does not raise
    assert calls == [0.1]

    rclpy.init()
    try:

        def spin_once_failing(timeout: float) -> None:
            raise RuntimeError("a real fault")

        with pytest.raises(RuntimeError, match="a real fault"):
            spin_until_stopped(spin_once_failing)
    finally:
        rclpy.shutdown()
