"""Benchmark of the ROS 2 node graph (three processes, real DDS on localhost), through `railmpc up`.

    .venv/bin/python bench/bench_graph.py                    # lock-step 3 x 10 s per controller, real time 60 s
    .venv/bin/python bench/bench_graph.py --quick            # lock-step 1 x 5 s, real time 10 s
    .venv/bin/python bench/bench_graph.py --json

Targets: lock-step steps per second with the MPC controller >= 1000 (at least real time);
real time at 1 kHz for 60 s: share of steps whose command came late <= 0.1 %, sensor-to-command
latency p99 <= 1 ms. Real time runs with SCHED_FIFO priority --priority (0: normal scheduling) and the
PM QoS request --cpu-latency-us (railmpc_msgs_py.runtime.RealtimeTuning). Each run uses its own ROS
domain id and LOCALHOST discovery. Just before the real-time run, the platform probe of
bench/bench_platform.py (a bare 1 kHz task per CPU, same requests, no ROS) measures how often this
machine itself wakes a 1 kHz task too late; the two are printed side by side, since no graph can have
fewer late commands than the platform has late ticks. The machine's load average is printed with the
results: the numbers depend on what else runs on it.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

import bench_platform as platform  # this directory

ROOT = Path(__file__).resolve().parents[1]
LOCKSTEP_TARGET = 1000.0
LATE_TARGET = 0.001
P99_TARGET_MS = 1.0


def up(*args: str, domain: int) -> dict[str, Any]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
    cmd = [sys.executable, "-m", "railmpc_bringup.up", *args, "--domain-id", str(domain), "--json"]  # = railmpc up
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")
    result: dict[str, Any] = json.loads(done.stdout)
    return result


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true", help="short runs (lock-step 1 x 5 s, real time 10 s)")
    parser.add_argument("--lockstep-duration", type=float, default=10.0, help="s per lock-step run (default 10)")
    parser.add_argument("--repeats", type=int, default=3, help="lock-step runs per controller (default 3)")
    parser.add_argument("--realtime-duration", type=float, default=60.0, help="s of the real-time run (default 60)")
    parser.add_argument("--controllers", default="passive,skyhook,mpc", help="lock-step controllers")
    parser.add_argument("--realtime-controller", default="mpc", help="controller of the real-time run")
    parser.add_argument("--priority", type=int, default=20, help="real time: SCHED_FIFO priority (0: normal)")
    parser.add_argument(
        "--cpu-latency-us", type=int, default=0, help="real time: PM QoS wake-up latency request (-1: none)"
    )
    parser.add_argument(
        "--platform-duration", type=float, default=30.0, help="s of the platform probe before real time (0: none)"
    )
    parser.add_argument("--domain-id", type=int, default=150, help="first ROS domain id used")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args(argv)
    if args.quick:
        args.lockstep_duration, args.repeats, args.realtime_duration, args.platform_duration = 5.0, 1, 10.0, 10.0
    return args


def lockstep_runs(args: argparse.Namespace, domain: int) -> tuple[dict[str, Any], int]:
    """--repeats lock-step runs per controller, on domains domain, domain + 1, ...: steps/s of each, and the
    next unused domain."""
    out: dict[str, Any] = {}
    for controller in args.controllers.split(","):
        rates = []
        for _ in range(args.repeats):
            r = up(
                "--controller",
                controller,
                "--mode",
                "lockstep",
                "--duration",
                str(args.lockstep_duration),
                domain=domain,
            )
            domain += 1
            rates.append(r["steps_per_s"])
        out[controller] = {
            "steps_per_s_median": statistics.median(rates),
            "steps_per_s": rates,
            "duration_s": args.lockstep_duration,
        }
    return out, domain


def realtime_run(args: argparse.Namespace, domain: int) -> dict[str, Any]:
    """One real-time run (SCHED_FIFO --priority, PM QoS --cpu-latency-us): late commands and latencies."""
    r = up(
        "--controller",
        args.realtime_controller,
        "--mode",
        "realtime",
        "--duration",
        str(args.realtime_duration),
        "--realtime-priority",
        str(args.priority),
        "--cpu-latency-us",
        str(args.cpu_latency_us),
        domain=domain,
    )
    sim = r["sim"]
    return {
        "controller": args.realtime_controller,
        "duration_s": args.realtime_duration,
        "priority": args.priority,
        "cpu_latency_us": args.cpu_latency_us,
        "cpu_latency_us_held": sim.get("cpu_latency_us_held"),
        "sched_fifo": sim.get("sched_fifo"),
        "steps": r["steps"],
        "steps_per_s": r["steps_per_s"],
        "late_commands": sim["late_commands"],
        "late_commands_sim_behind": sim["late_commands_sim_behind"],
        "late_share": sim["late_share"],
        "latency_ms": sim["latency_ms"],
        "late_track": sim["late_track"],
        "sim_overruns": sim["sim_overruns"],
        "controller_paths": {k: v for k, v in r["diagnostics"].get("controller", {}).items() if k.startswith("path_")},
    }


def print_report(out: dict[str, Any]) -> None:
    print(f"load average before {out['load_average_before']}, after {out['load_average_after']} (2 cores)")
    print("lock-step (steps/s, median of runs; target >= 1000 with mpc):")
    for controller, v in out["lockstep"].items():
        runs = ", ".join(f"{x:.0f}" for x in v["steps_per_s"])
        print(f"  {controller:8s} {v['steps_per_s_median']:7.0f}   runs: {runs}")
    if out["platform"] is not None:
        print(platform.describe(out["platform"]))
    rt = out["realtime"]
    if rt is not None:
        lat = rt["latency_ms"] or {}
        print(
            f"real time {rt['duration_s']:g} s, {rt['controller']}, SCHED_FIFO {rt['priority']} "
            f"(held: {rt['sched_fifo']}), cpu_latency_us {rt['cpu_latency_us']} (held: {rt['cpu_latency_us_held']}): "
            f"{rt['steps']} steps at {rt['steps_per_s']:.1f}/s, late {rt['late_commands']} "
            f"({100 * rt['late_share']:.3f} %, target <= 0.1 %), latency p50 {lat.get('p50', float('nan')):.3f} ms, "
            f"p99 {lat.get('p99', float('nan')):.3f} ms (target <= 1 ms), max {lat.get('max', float('nan')):.3f} ms"
        )
        print(
            f"  of the late commands, {rt['late_commands_sim_behind']} answer a measurement the sim itself sent "
            f"late; late track samples {rt['late_track']}, sim overruns {rt['sim_overruns']}, "
            f"controller paths {rt['controller_paths']}"
        )


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out: dict[str, Any] = {"load_average_before": os.getloadavg(), "lockstep": {}, "platform": None, "realtime": None}
    out["lockstep"], domain = lockstep_runs(args, args.domain_id)
    if args.realtime_duration > 0 and args.platform_duration > 0:
        out["platform"] = platform.measure(args.platform_duration, args.priority, args.cpu_latency_us)
    if args.realtime_duration > 0:
        out["realtime"] = realtime_run(args, domain)
    out["load_average_after"] = os.getloadavg()
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print_report(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
