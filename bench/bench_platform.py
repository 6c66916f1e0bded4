"""How well this machine keeps a 1 kHz deadline at all: a cyclictest-like probe, no ROS, no DDS.

    .venv/bin/python bench/bench_platform.py                 # 30 s, every CPU, SCHED_FIFO 20, PM QoS 0
    .venv/bin/python bench/bench_platform.py --duration 60 --priority 0 --cpu-latency-us -1 --json

One process per CPU, pinned to it, with the same operating-system requests as the real-time nodes
(railmpc_msgs_py.runtime.RealtimeTuning: SCHED_FIFO priority, PM QoS wake-up latency). Each sleeps to
absolute 1 ms deadlines t_k = t_0 + k * 1 ms, as the sim's real-time loop does (a late tick is taken at
once, then the schedule is caught up), and records its wake-up lateness (wake time - t_k). Nothing else
is done, so what it shows is the floor the platform sets: a tick woken more than ~0.75 ms late leaves no
time for a command round trip (p50 ~0.25 ms here), whatever the graph does. bench/bench_graph.py runs
this probe just before its real-time run and prints the two side by side.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time
from typing import Any

import numpy as np

PERIOD = 1e-3  # s
THRESHOLDS_MS = (0.5, 1.0)


def steal_s(cpu: int) -> float:
    """Time the hypervisor ran something else while this vCPU wanted to run (/proc/stat "steal"), s."""
    with open("/proc/stat") as f:
        for line in f:
            if line.startswith(f"cpu{cpu} "):
                return int(line.split()[8]) / os.sysconf("SC_CLK_TCK")
    return float("nan")


def probe(cpu: int, duration: float, priority: int, cpu_latency_us: int) -> dict[str, Any]:
    """The wake-up lateness of a 1 kHz task on `cpu` (see the module docstring)."""
    from railmpc_msgs_py.runtime import RealtimeTuning

    tuning = RealtimeTuning(priority, cpu_latency_us, frozenset({cpu}))
    tuning.apply()
    held = tuning.values()
    steal0 = steal_s(cpu)
    n = int(round(duration / PERIOD))
    late = np.empty(n)
    t0 = time.monotonic() + 0.01
    for k in range(n):
        deadline = t0 + k * PERIOD
        if (left := deadline - time.monotonic()) > 0:
            time.sleep(left)
        late[k] = time.monotonic() - deadline
    stolen = steal_s(cpu) - steal0
    tuning.release()
    ms = 1e3 * late
    return {
        "cpu": cpu,
        "ticks": n,
        **held,
        "steal_ms": 1e3 * stolen,
        "lateness_ms": {q: float(np.percentile(ms, v)) for q, v in (("p50", 50), ("p99", 99), ("p99.9", 99.9))}
        | {"max": float(ms.max())},
        **{f"share_late_over_{t:g}ms": float(np.mean(ms > t)) for t in THRESHOLDS_MS},
    }


def _run(args: tuple[int, float, int, int], out: Any) -> None:
    out.put(probe(*args))


def measure(duration: float, priority: int, cpu_latency_us: int, cpus: list[int] | None = None) -> dict[str, Any]:
    """Run the probe on every CPU (or `cpus`) at once; per-CPU results and the worst share per threshold."""
    cpus = sorted(os.sched_getaffinity(0)) if cpus is None else cpus
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_run, args=((c, duration, priority, cpu_latency_us), queue)) for c in cpus]
    for p in procs:
        p.start()
    results = sorted((queue.get(timeout=duration + 60) for _ in procs), key=lambda r: r["cpu"])
    for p in procs:
        p.join()
    out: dict[str, Any] = {"duration_s": duration, "priority": priority, "cpu_latency_us": cpu_latency_us}
    out["per_cpu"] = results
    for t in THRESHOLDS_MS:
        key = f"share_late_over_{t:g}ms"
        out[f"{key}_any_cpu"] = float(sum(r[key] for r in results))  # both CPUs carry the round trip
    return out


def describe(result: dict[str, Any]) -> str:
    lines = [
        f"platform probe, {result['duration_s']:g} s at 1 kHz per CPU, SCHED_FIFO {result['priority']}, "
        f"cpu_latency_us {result['cpu_latency_us']}:"
    ]
    for r in result["per_cpu"]:
        lat = r["lateness_ms"]
        lines.append(
            f"  cpu{r['cpu']}: wake-up lateness p50 {lat['p50']:.3f} p99 {lat['p99']:.3f} p99.9 {lat['p99.9']:.3f} "
            f"max {lat['max']:.2f} ms; ticks > 0.5 ms late {100 * r['share_late_over_0.5ms']:.3f} %, "
            f"> 1 ms {100 * r['share_late_over_1ms']:.3f} %; stolen by the host {r['steal_ms']:.0f} ms "
            f"(fifo {r['sched_fifo']}, PM QoS held {r['cpu_latency_us_held']})"
        )
    lines.append(
        f"  summed over CPUs: > 0.5 ms {100 * result['share_late_over_0.5ms_any_cpu']:.3f} %, "
        f"> 1 ms {100 * result['share_late_over_1ms_any_cpu']:.3f} %"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--duration", type=float, default=30.0, help="s per CPU (default 30)")
    parser.add_argument("--priority", type=int, default=20, help="SCHED_FIFO priority (0: normal; default 20)")
    parser.add_argument("--cpu-latency-us", type=int, default=0, help="PM QoS request (-1: none; default 0)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args(argv)
    result = measure(args.duration, args.priority, args.cpu_latency_us)
    print(json.dumps(result, indent=1) if args.json else describe(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
