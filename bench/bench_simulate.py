"""Benchmark of `railmpc simulate`: steps per second on 100 s at 1 kHz, passive and skyhook, both engines.

Run: .venv/bin/python bench/bench_simulate.py [--json]. Target: >= 200 000 steps/s.
Each figure is the best of REPEATS runs (the machine is shared); the step engine is the per-sample loop
the ROS nodes run, shown for comparison.
"""

from __future__ import annotations

import argparse
import json
import time

from railmpc_core.controllers.factory import make_controller
from railmpc_core.params import load_params
from railmpc_core.simulate import simulate
from railmpc_core.track import random_track
from railmpc_core.vehicle import discrete_model

DURATION = 100.0
REPEATS = 3


def steps_per_second(name: str, engine: str) -> float:
    p = load_params()
    model, track = discrete_model(p), random_track(p, DURATION, seed=1)
    best = float("inf")
    for _ in range(REPEATS if engine != "step" else 1):
        start = time.perf_counter()
        simulate(make_controller(name, p), model, track, engine)
        best = min(best, time.perf_counter() - start)
    return len(track) / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {
        f"{name}/{engine}": steps_per_second(name, engine)
        for name in ("passive", "skyhook")
        for engine in ("batch", "step")
    }
    if args.json:
        print(json.dumps({"steps_per_s": results, "duration_s": DURATION}))
    else:
        for key, value in results.items():
            print(f"{key:18s} {value:12,.0f} steps/s")


if __name__ == "__main__":
    main()
