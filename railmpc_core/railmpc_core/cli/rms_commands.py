"""`railmpc predict`, `railmpc simulate` and `railmpc compare`: RMS of the ride, analytical and simulated."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from railmpc_core.arrays import Vector
from railmpc_core.cli.common import (
    add_controller_options,
    add_vehicle_options,
    controller_from_args,
    emit,
    finite_float,
    sensor_config,
    vehicle_params,
)
from railmpc_core.controllers.estimated import ScreenedEstimator
from railmpc_core.errors import ConfigError
from railmpc_core.predict import predict_estimated, predict_rms
from railmpc_core.report import DEFAULT_BATCHES, DEFAULT_SKIP, RmsResult, format_table, rms_span
from railmpc_core.sensors import SensorModel
from railmpc_core.simulate import ENGINES, simulate
from railmpc_core.track import TRACK_KINDS, make_track
from railmpc_core.vehicle import STATE_NAMES, discrete_model


def predicted(name: str, args: argparse.Namespace) -> RmsResult:
    return predicted_with_error(name, args)[0]


def predicted_with_error(name: str, args: argparse.Namespace) -> tuple[RmsResult, dict[str, float] | None]:
    """The exact RMS, and with --state-source estimated the estimation-error RMS per state (SI)."""
    p = vehicle_params(args)
    controller = controller_from_args(name, args, p)
    if isinstance(controller, ScreenedEstimator):
        pred = predict_estimated(controller.inner, p, sensor_config(args).sigma(p.sample_time))
        return pred.rms, error_json(pred.estimation_error)
    linear = controller.linear_form()
    if linear is None:
        raise ConfigError(f"--controller {name}: no linear form to analyse")
    return predict_rms(linear, p), None


def error_json(rms: Vector) -> dict[str, float]:
    """The estimation-error RMS per state, keyed by state name (units of vehicle.STATE_UNITS)."""
    return {name: float(value) for name, value in zip(STATE_NAMES, rms, strict=True)}


class ProgressBar:
    """A one-line progress bar on stderr, drawn once a run has taken longer than `after_s` seconds."""

    def __init__(self, label: str, after_s: float = 2.0) -> None:
        self.label, self.after_s, self.last = label, after_s, -1.0
        self.start = time.perf_counter()

    def __call__(self, k: int, n: int) -> None:
        if time.perf_counter() - self.start < self.after_s and (k < n or self.last < 0):
            return
        fraction = k / n
        if fraction - self.last >= 0.02 or k == n:
            self.last = fraction
            bar = "#" * int(30 * fraction)
            sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * fraction:5.1f} %")
            if k == n:
                sys.stderr.write("\n")
            sys.stderr.flush()


def simulated(name: str, args: argparse.Namespace) -> tuple[RmsResult, dict[str, Any]]:
    p = vehicle_params(args)
    check_run_span(args.duration, args.skip, p.sample_time)
    track = make_track(args.track, p, args.duration, args.seed)
    controller = controller_from_args(name, args, p)
    sensors = SensorModel(p, sensor_config(args)) if isinstance(controller, ScreenedEstimator) else None
    start = time.perf_counter()
    run = simulate(controller, discrete_model(p), track, args.engine, ProgressBar(f"simulate {name}"), sensors)
    elapsed = time.perf_counter() - start
    info: dict[str, Any] = {"engine": run.engine, "steps": len(track), "seconds": elapsed, "track": track.description}
    if run.estimates is not None:
        err, half = run.estimation_error(args.skip)
        info["estimation_error"], info["estimation_error_ci95"] = error_json(err), error_json(half)
    stats = getattr(controller, "stats", None)
    if callable(stats):  # the LMI-MPC: which path produced each sample's gain
        info["controller_stats"] = stats()
    return run.rms(args.skip), info


def check_run_span(duration: float, skip: float, dt: float) -> None:
    """--duration and --skip leave enough samples for the batch-means confidence intervals."""
    if skip < 0:
        raise ConfigError(f"--skip {skip:g} s must not be negative")
    if not duration > 2 * skip:
        raise ConfigError(f"--duration {duration:g} s must exceed twice --skip {skip:g} s")
    if round((duration - skip) / dt) < 2 * DEFAULT_BATCHES:
        raise ConfigError(
            f"--duration {duration:g} s after --skip {skip:g} s leaves too few samples for {DEFAULT_BATCHES} batches"
        )


def cmd_predict(args: argparse.Namespace) -> int:
    rms, error = predicted_with_error(args.controller, args)
    result = rms.to_json()
    table = format_table([(f"{args.controller} (predicted)", result)])
    if error is not None:
        result["estimation_error"] = error
        table += "\nestimation error RMS: " + ", ".join(f"{k} {v:.3g}" for k, v in error.items())
    emit(args, result, table)
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    rms, info = simulated(args.controller, args)
    result = {**rms.to_json(), **info, "duration_s": args.duration, "seed": args.seed, "skip_s": args.skip}
    table = format_table([(f"{args.controller} (simulated)", result)])
    footer = f"({info['steps']} steps, {info['engine']} engine, {info['seconds']:.2f} s)"
    emit(args, result, f"{rms_span(args.skip, args.duration)}\n{table}\n{footer}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    rows: list[tuple[str, dict[str, Any]]] = []
    out: dict[str, Any] = {"duration_s": args.duration, "seed": args.seed, "skip_s": args.skip, "runs": []}
    for name in names:
        pred = predicted(name, args).to_json()
        sim, info = simulated(name, args)
        rows += [(f"{name} predicted", pred), (f"{name} simulated", sim.to_json())]
        out["runs"].append({"controller": name, "predicted": pred, "simulated": {**sim.to_json(), **info}})
    header = f"Random track, seed {args.seed}; simulated {rms_span(args.skip, args.duration)}; ± = 95 % CI"
    emit(args, out, f"{header}\n{format_table(rows)}")
    return 0


def add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--duration", type=finite_float, default=60.0, metavar="S", help="seconds (default: %(default)g)"
    )
    parser.add_argument("--seed", type=int, default=1, metavar="N", help="track random seed (default: %(default)s)")
    parser.add_argument(
        "--track",
        default="random",
        metavar="KIND",
        help=f"track: {' | '.join(TRACK_KINDS)} (gradient: 1 %% at 1 s; dip/crest: 20 mm over 20 m at 1 s; "
        "CSV: rows 'distance_m, vertical_position_m') (default: %(default)s)",
    )
    parser.add_argument(
        "--skip",
        type=finite_float,
        default=DEFAULT_SKIP,
        metavar="S",
        help="initial transient left out of the RMS, seconds (default: %(default)g)",
    )
    parser.add_argument(
        "--engine",
        choices=ENGINES,
        default="auto",
        help="step: sample by sample as the ROS nodes do; batch: modal, for linear controllers (default: auto)",
    )


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("predict", help="exact RMS from the discrete Lyapunov equation (random track)")
    add_controller_options(p)
    add_vehicle_options(p)
    p.set_defaults(func=cmd_predict)

    s = subparsers.add_parser("simulate", help="time-domain simulation, RMS with 95 %% confidence intervals")
    add_controller_options(s)
    add_vehicle_options(s)
    add_run_options(s)
    s.set_defaults(func=cmd_simulate)

    d = subparsers.add_parser("compare", help="controllers side by side, predicted and simulated (no ROS)")
    d.add_argument("--controllers", default="passive,skyhook", help="comma-separated list (default: %(default)s)")
    add_controller_options(d, default=None)
    add_vehicle_options(d)
    add_run_options(d)
    d.set_defaults(func=cmd_compare)
