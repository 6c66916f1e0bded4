"""`railmpc bench lmi`: latency and success of each LMI path and backend, with the plain cvxpy baseline.

States: a fixed set (seeded) drawn from the stationary state distribution of the oracle closed loop on
white track velocity (the leading/trailing delay ignored), each scaled by one of SCALES so that the
certificate holds on part of them and the constraints (19)-(20) bind on the rest. Constraints: the
documented values u_max = 60 kN, defl_max = 60 mm. A solve is a success when it returns an SDP gain whose
(19)-(20) margins (check_constraints, in the paper's variables) are >= -1e-6 and alpha^2 is not below the
unconstrained optimum; for the reference backends also alpha^2 within 1e-4 of the default backend's.
States outside every admissible ellipsoid are reported as "certified_infeasible" (phase-1 problem,
min t s.t. F(v) + t I >= 0, with a dual bound t > 0) and left out of success_rate_feasible and of the
*_feasible_ms latencies (p50/p99/max_ms are over all binding states, these included); *_cpu_ms: the same
solves in thread CPU time (wall time minus the time the shared machine ran other processes).
Baseline: (17)-(20) exactly as printed, cvxpy + Clarabel, on the same states.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from railmpc_core.cli.common import add_vehicle_options, vehicle_params
from railmpc_core.lmi.config import (
    DEFAULT_BACKEND,
    DEFAULT_INLOOP_BUDGET,
    REFERENCE_BACKENDS,
    SUGGESTED_DEFL_MAX,
    SUGGESTED_U_MAX,
    LmiConfig,
)
from railmpc_core.track import white_noise_intensity
from railmpc_core.vehicle import discrete_model

if TYPE_CHECKING:  # the solvers are imported where they run: `railmpc` starts without them
    from railmpc_core.lmi.solver import LmiMpcSolver

SCALES = (0.5, 1.0, 1.5, 2.0)
TARGETS = {"certificate_p99_us": 50.0, "sdp_p50_ms": 10.0, "sdp_p99_ms": 25.0, "sdp_success": 1.0,
           "baseline_ratio": 10.0, "cold_certified_p50_ms": 3.0, "in_loop_p50_ms": 0.3,
           "in_loop_p99_ms": 1.0, "in_loop_alpha2_rel_err": 1e-3}


def bench_states(solver: LmiMpcSolver, w_variance: float, n: int, seed: int) -> list[np.ndarray]:
    import scipy.linalg

    m = solver.model
    acl = m.A + m.B2 @ solver.oracle.F
    cov = scipy.linalg.solve_discrete_lyapunov(acl, w_variance * m.B1 @ m.B1.T)
    chol = np.linalg.cholesky(cov)
    rng = np.random.default_rng(seed)
    return [SCALES[i % len(SCALES)] * chol @ rng.standard_normal(cov.shape[0]) for i in range(n)]


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def summary(lat: list[float], ok: int, n: int, unit: str) -> dict[str, Any]:
    return {f"p50_{unit}": pct(lat, 50), f"p99_{unit}": pct(lat, 99), f"max_{unit}": max(lat) if lat else math.nan,
            "n": n, "success": ok, "success_rate": ok / n if n else math.nan}


def verified(solver: LmiMpcSolver, x0: np.ndarray, r: Any, paths: tuple[str, ...] = ("sdp",)) -> bool:
    """An SDP gain (on one of `paths`) whose (19)-(20) margins are >= -1e-6 and whose alpha^2 is not below the
    unconstrained optimum x0'Xx0 + gamma^2 wbar^2."""
    from railmpc_core.lmi.solver import check_constraints

    if r.path not in paths or r.Q is None or r.alpha2 is None:
        return False
    margins = check_constraints(solver.model, solver.config, r.F, r.Q)
    floor = float(x0 @ solver.oracle.X @ x0) + solver.g2w2
    return min(margins.values(), default=0.0) >= -1e-6 and r.alpha2 >= floor * (1 - 1e-6)


def bench_certificate(solver: LmiMpcSolver, states: list[np.ndarray], repeat: int) -> dict[str, Any]:
    """The certificate path on `states` (its oracle point passes (19)-(20)), each timed `repeat` times from
    outside (us); a success when the gain came from the certificate."""
    lat_us: list[float] = []
    ok = 0
    for x in states:
        for _ in range(repeat):
            t = time.perf_counter()
            r = solver.solve(x)
            lat_us.append((time.perf_counter() - t) * 1e6)
        ok += r.path == "certificate"
    return summary(lat_us, ok, len(states), "us")


def bench_sdp(solver: LmiMpcSolver,
              binding: list[np.ndarray]) -> tuple[dict[str, Any], list[float], list[float | None]]:
    """The SDP path of the default backend on every binding state: its summary, the wall latencies (ms) and
    alpha^2 of each verified solve (None where it was not), the reference of the other backends."""
    lat, ok = [], 0
    lat_feasible: list[float] = []
    cpu: list[float] = []  # thread CPU time: the same solves without the waits for the other processes' CPU
    ref_alpha: list[float | None] = []
    iters: list[int] = []
    statuses: dict[str, int] = {}
    for x in binding:
        solver.reset()
        t, tc = time.perf_counter(), time.thread_time()
        r = solver.solve(x)
        lat.append((time.perf_counter() - t) * 1e3)
        cpu.append((time.thread_time() - tc) * 1e3)
        good = verified(solver, x, r)
        ok += good
        ref_alpha.append(r.alpha2 if good else None)
        iters.append(r.iterations)
        statuses[r.status] = statuses.get(r.status, 0) + 1
        if r.status != "infeasible":
            lat_feasible.append(lat[-1])
    infeasible = statuses.get("infeasible", 0)  # certified by the phase-1 problem (dual bound of t > 0)
    feasible = len(binding) - infeasible
    out = {**summary(lat, ok, len(binding), "ms"),
           "iterations_p50": pct([float(i) for i in iters], 50), "statuses": statuses,
           "certified_infeasible": infeasible,
           "p50_feasible_ms": pct(lat_feasible, 50), "p99_feasible_ms": pct(lat_feasible, 99),
           "max_feasible_ms": max(lat_feasible) if lat_feasible else math.nan,
           "p50_cpu_ms": pct(cpu, 50), "p99_cpu_ms": pct(cpu, 99),
           "success_rate_feasible": ok / feasible if feasible else math.nan}
    return out, lat, ref_alpha


def bench_cold(model: Any, cfg: LmiConfig, w_variance: float, binding: list[np.ndarray],
               ref_alpha: list[float | None]) -> dict[str, Any]:
    """The solve at a state with no earlier iterate as the product runs it (LmiMpcSolver with tracking, reset
    before each state): IPM iterations from the fixed start until an iterate scaled to x0 is feasible for
    (17)-(20) there and within GAP = 1e-3 of the dual bound (path tracked), else the full SDP (path sdp). A
    success when verified and alpha^2 is within 1e-3 of the full solve to tol 1e-6 (`sdp.ipm`, ref_alpha);
    alpha2_rel_err_max against that."""
    from railmpc_core.lmi.solver import LmiMpcSolver

    solver = LmiMpcSolver(model, replace(cfg, use_tracking=True), w_variance=w_variance)
    lat, cpu, iters, errs, ok = [], [], [], [], 0
    paths: dict[str, int] = {}
    for x, ref in zip(binding, ref_alpha, strict=True):
        solver.reset()
        t, tc = time.perf_counter(), time.thread_time()
        r = solver.solve(x)
        lat.append((time.perf_counter() - t) * 1e3)
        cpu.append((time.thread_time() - tc) * 1e3)
        iters.append(float(r.iterations))
        paths[r.path.value] = paths.get(r.path.value, 0) + 1
        if ref is None or r.alpha2 is None or not verified(solver, x, r, ("tracked", "sdp")):
            continue
        errs.append(abs(r.alpha2 / ref - 1))
        ok += errs[-1] <= 1e-3
    return {**summary(lat, ok, len(binding), "ms"), "p50_cpu_ms": pct(cpu, 50), "p99_cpu_ms": pct(cpu, 99),
            "iterations_p50": pct(iters, 50), "iterations_max": max(iters, default=math.nan), "paths": paths,
            "alpha2_rel_err_max": max(errs, default=math.nan),
            "method": "ipm from the fixed start, stopped at the first iterate certified at x0 within 1e-3 of the "
                      "dual bound (else the full SDP)"}


def bench_reference(solver: LmiMpcSolver, w_variance: float, backend: str, states: list[np.ndarray],
                    ref_alpha: list[float | None]) -> dict[str, Any]:
    """A reference backend on `states` (ms); a success when it is verified and its alpha^2 is within 1e-4
    of the default backend's (`ref_alpha`, one per state)."""
    from railmpc_core.lmi.solver import LmiMpcSolver

    cfg = solver.config
    ref = LmiMpcSolver(solver.model, LmiConfig(u_max=cfg.u_max, defl_max=cfg.defl_max, backend=backend),
                       w_variance=w_variance)
    lat_b, ok_b = [], 0
    for x, a_ref in zip(states, ref_alpha, strict=True):
        ref.reset()
        t = time.perf_counter()
        r = ref.solve(x)
        lat_b.append((time.perf_counter() - t) * 1e3)
        if verified(ref, x, r) and a_ref is not None and r.alpha2 is not None:
            ok_b += abs(r.alpha2 / a_ref - 1) <= 1e-4
    return summary(lat_b, ok_b, len(states), "ms")


def bench_baseline(solver: LmiMpcSolver, states: list[np.ndarray]) -> dict[str, Any]:
    """(17)-(20) exactly as printed, cvxpy + Clarabel, on `states` (ms); a success when it is optimal."""
    from railmpc_core.lmi.backends import CvxpyPaperBaseline

    cfg = solver.config
    base = CvxpyPaperBaseline(solver.model, solver.perf, cfg.gamma2, cfg.wbar, solver.inputs, solver.states)
    lat_b, ok_b = [], 0
    for x in states:
        rb = base.solve(x)
        lat_b.append(rb.solve_ms)
        ok_b += rb.status == "optimal"
    return {**summary(lat_b, ok_b, len(states), "ms"), "note": "(17)-(20) as printed, cvxpy+Clarabel"}


def closed_loop_binding_states(p: Any, n: int, seed: int) -> list[tuple[np.ndarray, float | None, float]]:
    """n consecutive samples from t = 2 s of the real-time MPC's constrained closed loop on the random track
    (seed), SDP results 10 samples late (DelayedLmiSolver): for each on which the certificate fails, the state,
    the alpha^2 guaranteed there by the gain the controller applied (None on the fallback) and the thread CPU
    time of that choice (us)."""
    from railmpc_core.controllers.mpc_realtime import RealtimeMpcController
    from railmpc_core.measurement import STATE
    from railmpc_core.plant import Plant
    from railmpc_core.track import random_track

    ctrl = RealtimeMpcController(p, LmiConfig(u_max=SUGGESTED_U_MAX, defl_max=SUGGESTED_DEFL_MAX), latency=10)
    w = random_track(p, 2.0 + n * p.sample_time, seed).inputs()
    plant, out = Plant(discrete_model(p)), []
    for k in range(len(w)):
        m = plant.measure()
        plant.advance(ctrl.step(m), w[k])
        x = m[STATE].copy()
        if k >= len(w) - n and ctrl.solver.certified_alpha2(x) is None:
            tc = time.thread_time()
            best = ctrl.bank.best(x)
            us = (time.thread_time() - tc) * 1e6
            out.append((x, None if best is None else best[1], us))
    ctrl.close()
    return out


def bench_in_loop(solver: LmiMpcSolver, samples: list[tuple[np.ndarray, float | None, float]],
                  budget: int) -> dict[str, Any]:
    """The in-loop solve (InLoopSolver: `budget` IPM iterations from the previous sample's iterate, certified
    at x[k] by scaling) at consecutive closed-loop states, as a real-time iteration: p50_ms / p99_ms, the
    thread CPU time from x[k] to its gain (the feedback phase: `step`, with the factors of its first
    iteration prepared after the previous sample); prepare_*: that preparation (`prepare`, after the gain);
    cycle_*: both, the CPU one sample costs. A success when it is certified, (19)-(20) hold at its (F, Q) by
    the solver-independent check (check_constraints >= -1e-6) and its alpha^2 is within 1e-3 of a cold solve
    (the default path) of the same state; alpha2_rel_err_max over the certified samples. "certified": the
    real-time controller's bank choice on the same samples (GainBank.best: its time, how often a gain was
    certified, and its guaranteed alpha^2 over the cold optimum)."""
    from railmpc_core.lmi.inloop import InLoopSolver
    from railmpc_core.lmi.solver import check_constraints

    tracker = InLoopSolver(solver.backend(), budget, source="--in-loop-budget")  # type: ignore[arg-type]
    cpu, prep, errs, iters, ratios, gaps, ok = [], [], [], [], [], [], 0
    for x, a2_bank, _ in samples:
        cold = solver.solve(x)
        tc = time.thread_time()
        g = tracker.step(x)
        tp = time.thread_time()
        tracker.prepare()
        cpu.append((tp - tc) * 1e3)
        prep.append((time.thread_time() - tp) * 1e3)
        if cold.alpha2 is not None and a2_bank is not None:
            ratios.append(a2_bank / cold.alpha2)
        if g is None or cold.alpha2 is None:
            continue
        iters.append(float(g.iterations))
        err = abs(g.alpha2 / cold.alpha2 - 1)
        errs.append(err)
        gaps.append(g.gap)
        ok += err <= 1e-3 and min(check_constraints(solver.model, solver.config, g.F, g.Q).values()) >= -1e-6
    choice_us = [t for _, _, t in samples]
    cycle = [a + b for a, b in zip(cpu, prep, strict=True)]
    certified = {"p50_us": pct(choice_us, 50), "p99_us": pct(choice_us, 99),
                 "certified_fraction": len(ratios) / len(samples) if samples else math.nan,
                 "alpha2_ratio_p50": pct(ratios, 50), "alpha2_ratio_p99": pct(ratios, 99)}
    return {"p50_ms": pct(cpu, 50), "p99_ms": pct(cpu, 99), "success": ok, "samples": len(samples),
            "alpha2_rel_err_max": max(errs) if errs else math.nan, "alpha2_rel_err_p50": pct(errs, 50),
            "prepare_p50_ms": pct(prep, 50), "prepare_p99_ms": pct(prep, 99),
            "cycle_p50_ms": pct(cycle, 50), "cycle_p99_ms": pct(cycle, 99),
            "certified_fraction": len(errs) / len(samples) if samples else math.nan, "budget": budget,
            "gap_p50": pct(gaps, 50), "gap_max": max(gaps) if gaps else math.nan, "iterations_p50": pct(iters, 50),
            "method": f"ipm, at most {budget} iterations from the previous sample's last iterate, certified at "
                      "x[k] by scaling; the first iteration's factors prepared after the previous sample",
            "certified": certified}


def run_bench(args: argparse.Namespace) -> dict[str, Any]:
    from railmpc_core.lmi.solver import LmiMpcSolver

    p = vehicle_params(args)
    model = discrete_model(p)
    wvar = white_noise_intensity(p) / p.sample_time
    cfg = LmiConfig(u_max=SUGGESTED_U_MAX, defl_max=SUGGESTED_DEFL_MAX, use_tracking=False)  # cold solves
    solver = LmiMpcSolver(model, cfg, w_variance=wvar)
    states = bench_states(solver, wvar, args.states, args.seed)
    out: dict[str, Any] = {"states": len(states), "seed": args.seed, "scales": list(SCALES),
                           "constraints": {"u_max_N": cfg.u_max, "defl_max_m": cfg.defl_max, "wbar": cfg.wbar,
                                           "gamma2": cfg.gamma2}}
    # certificate path: every state whose oracle point passes (19)-(20), timed from outside, repeated
    cert_states = [x for x in states if float(x @ solver.oracle.X @ x) + solver.g2w2 <= solver.alpha2_bound]
    binding = [x for x in states if float(x @ solver.oracle.X @ x) + solver.g2w2 > solver.alpha2_bound]
    out["binding_fraction"] = len(binding) / len(states)
    out["certificate"] = bench_certificate(solver, cert_states, args.repeat)
    # SDP path, default backend, every binding state; the reference backends on the first k of them
    default, lat, ref_alpha = bench_sdp(solver, binding)
    k = min(args.reference_states, len(binding))
    sdp = {DEFAULT_BACKEND: default,
           DEFAULT_BACKEND + "_cold_certified": bench_cold(model, cfg, wvar, binding, ref_alpha),
           DEFAULT_BACKEND + "_first_k": summary(lat[:k], sum(a is not None for a in ref_alpha[:k]), k, "ms")}
    for name in args.backends:
        kk = min(k, args.scs_states) if name == "scs" else k
        sdp[name] = bench_reference(solver, wvar, name, binding[:kk], ref_alpha[:kk])
    out["sdp"] = sdp
    if not args.no_baseline:
        out["baseline_cvxpy_paper"] = bench_baseline(solver, binding[:k])
        first = sdp[DEFAULT_BACKEND + "_first_k"]["p50_ms"]
        out["baseline_ratio_p50"] = out["baseline_cvxpy_paper"]["p50_ms"] / first if first else math.nan
        if "cvxpy" in sdp:
            out["cvxpy_scaled_ratio_p50"] = sdp["cvxpy"]["p50_ms"] / first if first else math.nan
    if args.in_loop_samples > 0:
        out["in_loop"] = bench_in_loop(solver, closed_loop_binding_states(p, args.in_loop_samples, 1),
                                       args.in_loop_budget)
    out["targets"] = TARGETS
    return out


def cmd_bench_lmi(args: argparse.Namespace) -> int:
    out = run_bench(args)
    if args.json:
        print(json.dumps(out))
        return 0
    c = out["certificate"]
    lines = [f"{out['states']} states (seed {out['seed']}), constraints bind on {100 * out['binding_fraction']:.0f} %",
             f"certificate: p50 {c['p50_us']:.1f} us, p99 {c['p99_us']:.1f} us, success {c['success']}/{c['n']}"]
    for name, s in out["sdp"].items():
        extra = ""
        if "certified_infeasible" in s:
            extra = (f" ({s['certified_infeasible']} certified infeasible; feasible states: p50 "
                     f"{s['p50_feasible_ms']:.1f} ms, p99 {s['p99_feasible_ms']:.1f} ms)")
        lines.append(f"sdp {name:14s}: p50 {s['p50_ms']:8.1f} ms, p99 {s['p99_ms']:8.1f} ms, "
                     f"success {s['success']}/{s['n']}{extra}")
    if "baseline_cvxpy_paper" in out:
        b = out["baseline_cvxpy_paper"]
        lines.append(f"baseline (paper form, cvxpy+Clarabel): p50 {b['p50_ms']:.1f} ms, "
                     f"success {b['success']}/{b['n']}; ratio {out['baseline_ratio_p50']:.1f}x")
    if "cvxpy_scaled_ratio_p50" in out:
        lines.append(f"cvxpy+Clarabel on the scaled form / {DEFAULT_BACKEND}: {out['cvxpy_scaled_ratio_p50']:.1f}x")
    if "in_loop" in out:
        il = out["in_loop"]
        lines.append(f"in loop ({il['budget']} iterations, thread CPU): x[k] to gain p50 {il['p50_ms']:.2f} ms, p99 "
                     f"{il['p99_ms']:.2f} ms (+ preparation p50 {il['prepare_p50_ms']:.2f} ms, p99 "
                     f"{il['prepare_p99_ms']:.2f} ms after the gain), success {il['success']}/{il['samples']}, "
                     "certified on "
                     f"{100 * il['certified_fraction']:.0f} %, alpha2 rel err p50 {il['alpha2_rel_err_p50']:.1e}, "
                     f"max {il['alpha2_rel_err_max']:.1e}")
        ce = il["certified"]
        lines.append(f"in loop, certified gain (GainBank.best): p50 {ce['p50_us']:.1f} us, p99 {ce['p99_us']:.1f} us, "
                     f"certified on {100 * ce['certified_fraction']:.0f} %, alpha2 / optimum p50 "
                     f"{ce['alpha2_ratio_p50']:.3f}, p99 {ce['alpha2_ratio_p99']:.3f}")
    print("\n".join(lines))
    return 0


def register_lmi(bench_subparsers: Any) -> None:
    b = bench_subparsers.add_parser("lmi", help="LMI-MPC latency/success per path and backend, cvxpy baseline")
    b.add_argument("--states", type=int, default=200, help="number of states (default: %(default)s)")
    b.add_argument("--seed", type=int, default=0, help="(default: %(default)s)")
    b.add_argument("--repeat", type=int, default=20, help="timings per certificate state (default: %(default)s)")
    b.add_argument("--reference-states", type=int, default=10,
                   help="binding states given to the reference backends and the baseline (default: %(default)s)")
    b.add_argument("--scs-states", type=int, default=3, help="at most this many for SCS (slow) (default: %(default)s)")
    b.add_argument("--backends", type=lambda t: [x for x in t.split(",") if x], default=list(REFERENCE_BACKENDS),
                   help="reference backends, comma-separated (default: %(default)s)")
    b.add_argument("--no-baseline", action="store_true", help="skip the cvxpy baseline")
    b.add_argument("--in-loop-samples", type=int, default=300,
                   help="consecutive closed-loop samples for the in-loop (tracked) solve, 0: skip "
                   "(default: %(default)s)")
    b.add_argument("--in-loop-budget", type=int, default=DEFAULT_INLOOP_BUDGET, metavar="N",
                   help="IPM iterations per sample of the in-loop solve (default: %(default)s)")
    add_vehicle_options(b)
    b.set_defaults(func=cmd_bench_lmi)


def register(subparsers: Any) -> None:
    """`railmpc bench lmi`; if a `bench` parser already exists, `lmi` is added to it."""
    existing = subparsers.choices.get("bench")
    if existing is not None:
        sub = next(a for a in existing._actions if isinstance(a, argparse._SubParsersAction))
    else:
        bench = subparsers.add_parser("bench", help="benchmarks")
        sub = bench.add_subparsers(dest="bench", required=True, metavar="BENCH", parser_class=type(bench))
    register_lmi(sub)
