"""How much of each controller's gain survives real actuators: the robustness table.

Run: .venv/bin/python bench/bench_actuator.py [--duration S] [--graph] [--json]

For passive, skyhook and mpc (unconstrained LMI-MPC; its prediction is the central H-infinity gain it
applies where the certificate holds) behind the ideal actuator and first-order lags of 50, 20 and 10 Hz
(railmpc_core.actuator, CAN resolution 0.1 N):
- predicted: the exact stationary RMS (`railmpc predict --actuator`, the lag as extra states);
- with --graph: measured in the node graph in lock-step, hardware in the loop over CAN across processes
  (`railmpc up --driver can --hil --actuator lag:FC`; the ideal actuator: `railmpc up`, the sim applying
  the commands), random track, seed 1, --duration S (default 60) with the first 5 s skipped; each graph
  run equals `railmpc simulate --actuator ... --engine step` to the bit (tests/railmpc_bringup/test_hil.py).
- the actuator-aware MPC (`--mpc-actuator-aware`: the lag in the design model,
  railmpc_core.controllers.actuator_aware) behind each lag: predicted, and with --graph simulated offline
  (`railmpc simulate --mpc-actuator-aware --engine step`, same track and span: the controller node does
  not offer it).
Figures: the body accelerations leading / centre / trailing, %g.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from railmpc_core.actuator import parse_actuator
from railmpc_core.controllers.factory import make_controller
from railmpc_core.params import load_params
from railmpc_core.predict import predict_rms

CONTROLLERS = ("passive", "skyhook", "mpc")
ACTUATORS = ("ideal", "lag:50", "lag:20", "lag:10")
KEYS = ("leading", "centre", "trailing")
VENV = Path(sys.executable).parent


def predicted(controller: str, actuator: str) -> dict[str, Any]:
    p = load_params()
    linear = make_controller(controller, p).linear_form()
    assert linear is not None
    spec = parse_actuator(actuator)
    return predict_rms(linear, p, None if actuator == "ideal" else spec).to_json()


def graph(controller: str, actuator: str, duration: float, domain: int) -> dict[str, Any]:
    hil = [] if actuator == "ideal" else ["--driver", "can", "--hil", "--actuator", actuator]
    cmd = [str(VENV / "railmpc"), "up", "--controller", controller, *hil, "--duration", repr(duration),
           "--seed", "1", "--skip", "5", "--domain-id", str(domain), "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "ROS_DOMAIN_ID": str(domain)})
    if done.returncode != 0:
        raise SystemExit(f"bench_actuator: {' '.join(cmd)} failed: {done.stderr.strip()}")
    out: dict[str, Any] = json.loads(done.stdout)
    return out


def aware(actuator: str, duration: float, offline: bool) -> dict[str, Any]:
    """The actuator-aware MPC behind `actuator`: predicted, and simulated offline when asked."""
    from railmpc_core.actuated import Actuated
    from railmpc_core.controllers.actuator_aware import actuator_aware_mpc
    from railmpc_core.controllers.mpc import MpcConfig
    from railmpc_core.simulate import simulate
    from railmpc_core.track import make_track
    from railmpc_core.vehicle import discrete_model

    p, spec = load_params(), parse_actuator(actuator)
    controller = actuator_aware_mpc(p, MpcConfig(), spec)
    row: dict[str, Any] = {"controller": "mpc-aware", "actuator": actuator,
                           "predicted": predict_rms(controller, p, spec).to_json()}
    if offline:
        run = simulate(Actuated(controller, spec, p.sample_time), discrete_model(p),
                       make_track("random", p, duration, 1), "step")
        row["simulated"] = run.rms(5.0).to_json()
    return row


def cell(rms: dict[str, Any]) -> str:
    acc = rms["acc_pctg"]
    ci = rms.get("ci95", {}).get("acc_pctg")
    if ci is None:
        return " / ".join(f"{acc[k]:.3f}" for k in KEYS)
    return " / ".join(f"{acc[k]:.2f} ±{ci[k]:.2f}" for k in KEYS)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="graph runs, s (default: 60)")
    parser.add_argument("--graph", action="store_true", help="also run each case in the node graph (lock-step HIL)")
    parser.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "77")))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = []
    for controller in CONTROLLERS:
        for actuator in ACTUATORS:
            row: dict[str, Any] = {"controller": controller, "actuator": actuator,
                                   "predicted": predicted(controller, actuator)}
            if args.graph:
                run = graph(controller, actuator, args.duration, args.domain_id)
                row["graph"] = run["rms"]
                row["graph_steps"] = run["steps"]
            rows.append(row)
            if not args.json:
                measured = f" | {cell(row['graph'])}" if args.graph else ""
                print(f"| {controller} | {actuator} | {cell(row['predicted'])}{measured} |", flush=True)
    for actuator in ACTUATORS[1:]:
        row = aware(actuator, args.duration, args.graph)
        rows.append(row)
        if not args.json:
            measured = f" | {cell(row['simulated'])} (offline)" if args.graph else ""
            print(f"| mpc, actuator-aware | {actuator} | {cell(row['predicted'])}{measured} |", flush=True)
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
