"""`railmpc demo`: passive, skyhook and MPC end to end -- the graph, recorded, analysed, beside the prediction.

For each controller (default passive, skyhook, mpc: the paper's best row, r1 = 1e-8, q2 = 1/0.02^2,
gamma^2 = 1000) it runs, on the same random track (same seed)::

    railmpc up --controller C --mode lockstep --duration S --seed N --skip K --record RUN/C --run-dir RUN/C
               [--domain-id ID]

then analyses the three logs as ``railmpc analyse RUN/*/*.mcap --skip K --plot RUN/figures`` does, and
prints one table: measured RMS with 95 % confidence intervals (the span they cover and what was skipped
on the line above it), the analytical (Lyapunov) prediction beside each, and the change relative to
passive. MCAP files, figures and a `demo.json` with every number stay in the run folder, whose path is
printed. Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

from railmpc_core.cli.common import ArgumentParser, controller_list, finite_float, json_text, seed
from railmpc_core.cli.rms_commands import check_run_span
from railmpc_core.controllers.factory import make_controller
from railmpc_core.errors import EXIT_FAILED
from railmpc_core.params import load_params
from railmpc_core.predict import predict_rms
from railmpc_core.report import ACC_KEYS, DEFAULT_SKIP, END_KEYS, format_table, rms_span

from railmpc_bringup import up
from railmpc_bringup.supervise import StopSignals

DEFAULT_CONTROLLERS = "passive,skyhook,mpc"
DEFAULT_DURATION = 40.0
GROUPS = (("acc_pctg", ACC_KEYS), ("defl_mm", END_KEYS))


def progress(text: str) -> None:
    sys.stderr.write(f"railmpc demo: {text}\n")
    sys.stderr.flush()


def _number(value: float) -> str:
    """`value` as short text that reads back as the same float (5 rather than 5.0)."""
    text = f"{value:g}"
    return text if float(text) == value else repr(value)


def up_command(name: str, args: argparse.Namespace, run_dir: Path) -> list[str]:
    """The `railmpc up` arguments of one run (printed, then run in this process)."""
    command = ["--controller", name, "--mode", "lockstep", "--duration", _number(args.duration)]
    command += ["--seed", str(args.seed), "--skip", _number(args.skip)]
    command += ["--record", str(run_dir), "--run-dir", str(run_dir)]
    command += ["--domain-id", str(args.domain_id)] if args.domain_id is not None else []
    return command + (["--params", args.params] if args.params else [])


class Stopped(Exception):
    """SIGINT or SIGTERM stopped the demo during a run (the graph is down, the log finished)."""


def run_graph(name: str, args: argparse.Namespace, run_dir: Path, signals: StopSignals) -> dict[str, Any]:
    parser = ArgumentParser(prog="railmpc up")
    up.add_arguments(parser)
    command = up_command(name, args, run_dir)
    progress(f"railmpc up {' '.join(command)}")
    start = time.monotonic()
    result = up.run_up(parser.parse_args(command), signals)
    if signals.requested:
        raise Stopped(f"stopped by {signals.name} during the {name} run; its logs in {run_dir}")
    failures = up.run_failures(result)
    record = result.get("record") or {}
    if failures or not record.get("path"):
        raise RuntimeError(f"the {name} run failed: {'; '.join(failures) or 'nothing recorded'}; logs in {run_dir}")
    progress(
        f"  {name}: {result['steps']} steps in {time.monotonic() - start:.0f} s "
        f"({result['steps_per_s']:.0f} steps/s), {record['messages']} messages in {record['path']}"
    )
    return result


def relative_change(value: dict[str, Any], reference: dict[str, Any]) -> dict[str, dict[str, float]]:
    """100 (value/reference - 1) per RMS entry, % (negative = less than passive)."""
    return {
        group: {k: 100.0 * (value[group][k] / reference[group][k] - 1.0) for k in keys if reference[group][k]}
        for group, keys in GROUPS
    }


def table_header(args: argparse.Namespace) -> str:
    """What the table shows: the runs, the span the measured RMS cover (what was skipped), the columns."""
    return (
        f"Lock-step ROS 2 graph, random track seed {args.seed}; measured {rms_span(args.skip, args.duration)};\n"
        "measured = from the recorded MCAP, ± = 95 % CI; predicted = Lyapunov (mpc: its unconstrained limit)"
    )


def summary_table(runs: list[dict[str, Any]]) -> str:
    rows: list[tuple[str, dict[str, Any]]] = []
    for run in runs:
        rows += [
            (f"{run['controller']} measured", run["measured"]),
            (f"{run['controller']} predicted", run["predicted"]),
        ]
    lines = [format_table(rows)]
    passive = next((r for r in runs if r["controller"] == "passive"), None)
    if passive is not None:
        lines.append("\nchange relative to passive (measured):")
        for run in runs:
            if run is passive:
                continue
            change = relative_change(run["measured"], passive["measured"])
            acc = ", ".join(f"{k} {change['acc_pctg'][k]:+.0f} %" for k in ACC_KEYS)
            defl = ", ".join(f"{k} {change['defl_mm'][k]:+.0f} %" for k in END_KEYS)
            lines.append(f"  {run['controller']:8s} acceleration {acc}; deflection {defl}")
    return "\n".join(lines)


def cmd_demo(args: argparse.Namespace) -> int:
    """The demo; a run that fails (a node, the recorder, a log) is one line on stderr and exit status 1;
    SIGINT/SIGTERM stop the current run's graph (nodes first, recorder last) and exit 130/143."""
    from recorder.analyse import LogError

    with StopSignals() as signals:
        try:
            return run_demo(args, signals)
        except Stopped as exc:
            sys.stderr.write(f"railmpc demo: {exc}\n")
            return signals.exit_status
        except (RuntimeError, FileNotFoundError, LogError) as exc:
            sys.stderr.write(f"railmpc demo: error: {exc}\n")
            return EXIT_FAILED


def run_demo(args: argparse.Namespace, signals: StopSignals) -> int:
    from recorder.analyse import analyse_run, load_run, run_json
    from recorder.figures import write_figures

    names = args.controllers
    p = load_params(args.params)
    check_run_span(args.duration, args.skip, p.sample_time)
    up.select_domain_id(args.domain_id, os.environ)  # a bad $ROS_DOMAIN_ID: refused before the first run
    folder = Path(args.out or Path("runs") / time.strftime("demo-%Y%m%d-%H%M%S")).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    progress(f"{len(names)} lock-step runs of {args.duration:g} s, seed {args.seed}, into {folder}")
    runs, series = [], []
    for i, name in enumerate(names, start=1):
        progress(f"[{i}/{len(names)}] {name}")
        result = run_graph(name, args, folder / name, signals)
        log = load_run(result["record"]["path"])
        measured = run_json(log, analyse_run(log, args.skip), args.skip)
        linear = make_controller(name, p).linear_form()
        predicted = predict_rms(linear, p).to_json() if linear is not None else None
        runs.append({"controller": name, "measured": measured, "predicted": predicted, "up": result})
        series.append(log)
    progress(f"analysing {len(series)} logs, figures into {folder / 'figures'}")
    figures = [str(f) for f in write_figures(series, folder / "figures", args.skip)]
    out = {"folder": str(folder), "seed": args.seed, "duration_s": args.duration, "skip_s": args.skip}
    out.update(runs=runs, figures=figures)
    (folder / "demo.json").write_text(json_text(out, strict=False, indent=1, default=str))
    if args.json:
        print(json_text(out, default=str))
    else:
        print(table_header(args))
        print(summary_table(runs))
        print(f"\nrun folder: {folder}  (MCAP logs, figures/, demo.json)")
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--controllers",
        type=controller_list,
        default=DEFAULT_CONTROLLERS,
        help="comma-separated (default: %(default)s)",
    )
    parser.add_argument(
        "--duration", type=finite_float, default=DEFAULT_DURATION, metavar="S", help="s per run (default: %(default)g)"
    )
    parser.add_argument("--seed", type=seed, default=1, metavar="N", help="random track seed (default: %(default)s)")
    parser.add_argument(
        "--skip",
        type=finite_float,
        default=DEFAULT_SKIP,
        metavar="S",
        help="transient left out, s (default: %(default)g)",
    )
    parser.add_argument("--params", metavar="FILE", help="vehicle parameter YAML (default: the shipped set)")
    parser.add_argument(
        "--domain-id",
        type=up.int_in(0, up.DOMAIN_ID_MAX),
        metavar="ID",
        help=f"ROS_DOMAIN_ID of the runs, 0-{up.DOMAIN_ID_MAX} (default: $ROS_DOMAIN_ID when set, else from the pid)",
    )
    parser.add_argument("--out", metavar="DIR", help="run folder (default: runs/demo-<date>-<time>)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def register(subparsers: Any) -> None:
    """Entry point of the group railmpc.cli_commands: adds `railmpc demo` (needs ROS 2 only to run)."""
    parser = subparsers.add_parser(
        "demo", help="passive, skyhook and MPC on the ROS graph, recorded and analysed", needs_ros=True
    )
    add_arguments(parser)
    parser.set_defaults(func=cmd_demo)
