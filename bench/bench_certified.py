"""The real-time LMI-MPC offline: which gain it applies when the constraints bind, and the ride it gives.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_certified.py [--duration 8] [--latency 10 ...]
     [--fallback hinf zero] [--aged] [--max-gain-age N] [--inloop-budget N] [--inloop-phase before|after]
     [--solver-budget N] [--prediction-horizon H] [--optimality-every N] [--json]

The controller is RealtimeMpcController with its SDPs solved inline and each result held back `latency`
samples (DelayedLmiSolver: the solver process's timing made deterministic), on the random track (seed 1)
with u_max = 60 kN, defl_max = 60 mm. Reported per run: the RMS over the run after the first 2 s, the
path counts (the controller's choice; in the --aged runs the gain it would have applied), the largest
gain age, the peak force, how often the newest SDP gain was certified at
the current state (the check of railmpc_core.lmi.certified) and, with --optimality-every N, on every N-th
sample of the certified path the applied gain's guaranteed alpha^2 at x[k] over the optimum of a cold solve
there (percentiles).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from typing import Any

import numpy as np
from railmpc_core.controllers.gain_path import GainPath
from railmpc_core.controllers.mpc import DEFAULT_MAX_GAIN_AGE, INLOOP_PHASES, MpcConfig
from railmpc_core.controllers.mpc_realtime import FALLBACKS, RealtimeMpcController
from railmpc_core.lmi.config import SUGGESTED_DEFL_MAX, SUGGESTED_U_MAX
from railmpc_core.lmi.solver import LmiMpcSolver
from railmpc_core.measurement import STATE
from railmpc_core.params import load_params
from railmpc_core.plant import Plant
from railmpc_core.report import rms_of_run
from railmpc_core.track import random_track, sample_variance
from railmpc_core.vehicle import discrete_model

SKIP_S = 2.0


def run(duration: float, latency: int, fallback: str, seed: int, aged: bool = False,
        max_gain_age: int = DEFAULT_MAX_GAIN_AGE, inloop_budget: int = 0, solver_budget: int = 0,
        horizon: int = 0, optimality_every: int = 0, inloop_phase: str = "before") -> dict[str, Any]:
    """One run; aged: for comparison, where the certificate fails apply the newest SDP gain whether or not it is
    certified at x[k] (F_inf before the first), the force the controller computed is discarded."""
    p = load_params()
    model = discrete_model(p)
    cfg = MpcConfig(u_max=SUGGESTED_U_MAX, defl_max=SUGGESTED_DEFL_MAX)
    cold = (LmiMpcSolver(model, replace(cfg, use_tracking=False), w_variance=sample_variance(p))
            if optimality_every else None)
    ratios: list[float] = []
    ctrl = RealtimeMpcController(p, cfg, max_gain_age, fallback=fallback, latency=latency,
                                 inloop_budget=inloop_budget, solver_budget=solver_budget, prediction_horizon=horizon,
                                 inloop_phase=inloop_phase)
    w = random_track(p, duration, seed).inputs()
    plant = Plant(model)
    ms, us = np.empty((len(w), 15)), np.empty((len(w), 2))
    newest_checked = newest_certified = 0
    for k in range(len(w)):
        m = plant.measure()
        u = ctrl.step(m)
        sdp_gains = [g for g in ctrl.bank.gains if g.k >= 0]
        if ctrl.last_path not in ("certificate", None) and sdp_gains:
            x, g = m[STATE], sdp_gains[-1]
            newest_checked += 1
            newest_certified += int(float(x @ g.P @ x) + ctrl.solver.g2w2 <= g.cap)
            if aged:
                u = g.F @ x
        if cold is not None and ctrl.last_path == GainPath.CERTIFIED and k % optimality_every == 0:
            best, opt = ctrl.bank.best(m[STATE]), cold.solve(m[STATE]).alpha2
            if best is not None and opt:
                ratios.append(best[1] / opt)
        ms[k], us[k] = m, u
        ctrl.prepare()  # after the command, as the control loop does
        plant.advance(u, w[k])
    ctrl.close()
    rms = rms_of_run("mpc", ms, us, int(round(SKIP_S / model.dt))).to_json()
    paths = {str(k): v for k, v in ctrl.path_counts.items()}
    optimality = ({"samples": len(ratios), "p50": float(np.median(ratios)), "p99": float(np.percentile(ratios, 99)),
                   "max": max(ratios)} if ratios else None)
    return {"latency": latency, "max_gain_age": max_gain_age, "prediction_horizon": horizon,
            "inloop_budget": inloop_budget, "inloop_phase": inloop_phase,
            "solver_budget": solver_budget, "alpha2_over_optimum": optimality,
            "fallback": "aged (uncertified)" if aged else fallback, "rms": rms, "paths": paths,
            "gain_age_max": ctrl.gain_age_max, "peak_force_kN": float(np.abs(us).max()) / 1e3,
            "newest_sdp_gain_certified": newest_certified / max(newest_checked, 1), "samples": len(w)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--latency", type=int, nargs="+", default=[10])
    ap.add_argument("--fallback", nargs="*", choices=FALLBACKS, default=list(FALLBACKS))
    ap.add_argument("--aged", action="store_true", help="also: the newest SDP gain applied uncertified")
    ap.add_argument("--max-gain-age", type=int, default=DEFAULT_MAX_GAIN_AGE, help="samples (default: %(default)s)")
    ap.add_argument("--inloop-budget", type=int, default=0,
                    help="IPM iterations per sample in the loop (RealtimeMpcController inloop_budget; 0: off)")
    ap.add_argument("--inloop-phase", choices=INLOOP_PHASES, default="before",
                    help="the in-loop iterations before the command, at x[k], or after it, applied from the next "
                    "sample (RealtimeMpcController inloop_phase; default: %(default)s)")
    ap.add_argument("--solver-budget", type=int, default=0,
                    help="IPM iterations per state in the solver process (RealtimeMpcController solver_budget; "
                    "0: full solves)")
    ap.add_argument("--prediction-horizon", type=int, default=0,
                    help="samples: the solver solves for the state predicted this far ahead "
                    "(RealtimeMpcController prediction_horizon)")
    ap.add_argument("--optimality-every", type=int, default=0,
                    help="compare the certified path's alpha^2 with a cold solve on every N-th sample (0: off)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    age, budget = args.max_gain_age, args.inloop_budget
    rows = [run(args.duration, lat, fb, args.seed, max_gain_age=age, inloop_budget=budget,
                solver_budget=args.solver_budget, horizon=args.prediction_horizon,
                optimality_every=args.optimality_every, inloop_phase=args.inloop_phase)
            for lat in args.latency for fb in args.fallback]
    rows += [run(args.duration, lat, "hinf", args.seed, True, age) for lat in args.latency if args.aged]
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    for r in rows:
        acc, force = r["rms"]["acc_pctg"], r["rms"]["force_kN"]
        print(f"latency {r['latency']:3d} max age {r['max_gain_age']} {r['fallback']:5s}: "
              f"acc {acc['leading']:.2f} / {acc['centre']:.2f} / "
              f"{acc['trailing']:.2f} %g, force {force['leading']:.2f} / {force['trailing']:.2f} kN, peak "
              f"{r['peak_force_kN']:.1f} kN, paths {r['paths']}, gain_age_max {r['gain_age_max']}, newest SDP gain "
              f"certified {100 * r['newest_sdp_gain_certified']:.0f} %, guaranteed alpha^2 / optimum "
              f"{r['alpha2_over_optimum']}")


if __name__ == "__main__":
    main()
