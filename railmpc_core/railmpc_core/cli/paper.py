"""`railmpc paper`: the paper's Table 2 configurations (gamma^2 = 1000), predicted and simulated,
beside passive and skyhook (Tables 1 and 3), on the random track."""

from __future__ import annotations

import argparse
import time
from typing import Any

from railmpc_core.cli.common import add_vehicle_options, emit, finite_float, seed, vehicle_params
from railmpc_core.cli.rms_commands import check_run_span
from railmpc_core.controllers.base import Controller
from railmpc_core.controllers.factory import ControllerOptions, make_controller
from railmpc_core.controllers.mpc import MpcConfig, MpcController
from railmpc_core.predict import predict_rms
from railmpc_core.report import DEFAULT_SKIP, format_table, rms_span
from railmpc_core.simulate import simulate
from railmpc_core.track import random_track
from railmpc_core.vehicle import discrete_model

# Table 2 of Orukpe et al. (2008): (r1, q2), gamma^2 = 1000, q1 = 1/0.15^2
TABLE2 = ((1e-9, 1 / 0.01**2), (1e-8, 1 / 0.01**2), (1e-8, 1 / 0.02**2))


def table2_configs(gamma2: float = 1000.0) -> list[tuple[str, MpcConfig]]:
    return [(f"mpc r1={r1:g} q2=1/{(1 / q2) ** 0.5:g}^2", MpcConfig(gamma2=gamma2, r1=r1, q2=q2)) for r1, q2 in TABLE2]


def cmd_paper(args: argparse.Namespace) -> int:
    p = vehicle_params(args)
    check_run_span(args.duration, args.skip, p.sample_time)
    model = discrete_model(p)
    track = random_track(p, args.duration, args.seed)
    controllers: list[tuple[str, Controller]] = [
        ("passive", make_controller("passive", p)),
        ("skyhook", make_controller("skyhook", p, ControllerOptions())),
    ]
    controllers += [(label, MpcController(p, cfg)) for label, cfg in table2_configs(args.gamma2)]
    rows: list[tuple[str, dict[str, Any]]] = []
    out: dict[str, Any] = {"duration_s": args.duration, "seed": args.seed, "skip_s": args.skip, "runs": []}
    for label, ctrl in controllers:
        lin = ctrl.linear_form()
        pred = predict_rms(lin, p).to_json() if lin is not None else None
        start = time.perf_counter()
        # batch: the MPC's unconstrained LTI limit (its exact optimum without constraints), simulated modally
        simulated = lin if args.engine == "batch" and isinstance(ctrl, MpcController) and lin is not None else ctrl
        run = simulate(simulated, model, track, args.engine)
        seconds = time.perf_counter() - start
        sim = run.rms(args.skip).to_json()
        entry: dict[str, Any] = {"label": label, "predicted": pred, "simulated": sim, "engine": run.engine,
                                 "seconds": seconds}
        if isinstance(ctrl, MpcController):
            entry["config"] = {"gamma2": ctrl.config.gamma2, "q1": ctrl.config.q1, "q2": ctrl.config.q2,
                               "r1": ctrl.config.r1}
            entry["lmi_paths"] = ctrl.stats()["paths"]
        out["runs"].append(entry)
        if pred is not None:
            rows.append((f"{label} predicted", pred))
        rows.append((f"{label} simulated", sim))
    header = (f"Paper Table 2 configurations (gamma^2 = {args.gamma2:g}, q1 = 1/0.15^2), random track, "
              f"seed {args.seed}, {args.engine} engine; simulated {rms_span(args.skip, args.duration)}; ± = 95 % CI")
    emit(args, out, f"{header}\n{format_table(rows)}")
    return 0


def register(subparsers: Any) -> None:
    s = subparsers.add_parser("paper", help="the paper's Table 2 MPC rows beside passive and skyhook")
    s.add_argument("--duration", type=finite_float, default=60.0, metavar="S", help="seconds (default: %(default)g)")
    s.add_argument("--seed", type=seed, default=1, metavar="N", help="track random seed (default: %(default)s)")
    s.add_argument("--skip", type=finite_float, default=DEFAULT_SKIP, metavar="S",
                   help="initial transient left out of the RMS, s (default: %(default)g)")
    s.add_argument("--gamma2", type=finite_float, default=1000.0, metavar="G2", help="(default: %(default)g)")
    s.add_argument("--engine", choices=("step", "batch", "auto"), default="step",
                   help="step: the MPC solves its LMI every sample (default); batch: its unconstrained LTI limit")
    add_vehicle_options(s)
    s.set_defaults(func=cmd_paper)
