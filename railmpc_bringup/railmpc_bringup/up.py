"""`railmpc up`: run the node graph on this machine as separate processes and summarise the run.

    railmpc up --controller passive|skyhook|mpc --mode lockstep|realtime --duration S --seed N
               [--track SPEC] [--params FILE] [--ros-params YAML] [--domain-id ID] [--json]

Starts the colcon-built executables ``ros2_ws/install/<pkg>/lib/<pkg>/<exe>`` (what ``ros2 run``
resolves) for the controller, the track and the sim, each with ``--ros-args --params-file
ros2_ws/params/railmpc.yaml`` plus the run's overrides. Every process gets the run's own ROS_DOMAIN_ID
(default: picked from this process id, so parallel runs do not cross-talk) and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (``--discovery-range SUBNET`` is the explicit opt-in to other
hosts). The sim runs the whole duration and exits by itself, after writing ``sim_run.npz`` and
``sim_summary.json`` into the run directory (its ``output_dir`` parameter); that is where the results
come from. The other nodes are then stopped cleanly: SIGINT, then SIGTERM after a grace period (SIGKILL
only as a last resort). Meanwhile this process listens to /diagnostics for each node's counters.

The JSON summary: ``steps``, ``steps_per_s`` (sim steps over the sim's stepping wall time),
``late_commands``, ``rms`` (the layout of `railmpc simulate`, from the measurements and forces the sim
published and applied), ``diagnostics`` (the last counters of each node), ``sim`` (the sim's whole
summary: resends, latency percentiles in real time, ...), ``exit_codes``, ``run_dir``, ``domain_id``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from railmpc_bringup.params_yaml import node_specs

NODES = (("controller_node", "controller"), ("track_node", "track"), ("sim_node", "sim"))
CONTROLLERS = ("passive", "skyhook", "mpc")
MODES = ("lockstep", "realtime")
STOP_GRACE = 5.0  # s after SIGINT before SIGTERM


def workspace() -> Path:
    """ros2_ws of this source tree (or $RAILMPC_WS)."""
    env = os.environ.get("RAILMPC_WS")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "ros2_ws"


def executable(ws: Path, package: str, name: str) -> Path:
    path = ws / "install" / package / "lib" / package / name
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"{path}: not built (run `make setup`, which colcon-builds ros2_ws)")
    return path


def default_domain_id() -> int:
    return 100 + os.getpid() % 100


def node_env(domain_id: int, discovery_range: str, ws: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    prefixes = [str(ws / "install" / p) for p, _ in NODES] + [sys.prefix]
    old = env.get("AMENT_PREFIX_PATH", "")
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(prefixes + ([old] if old else []))
    env["PYTHONUNBUFFERED"] = "1"
    return env


def node_args(args: argparse.Namespace, node: str, run_dir: Path, ros_params: Path) -> list[str]:
    """--ros-args for one node: the parameter file, then this run's overrides."""
    common = {"vehicle_params": args.params or "", "duration": float(args.duration), "diagnostics_period": 0.25}
    per_node: dict[str, dict[str, Any]] = {
        "track": {"track": args.track, "seed": int(args.seed)},
        "sim": {"mode": args.mode, "output_dir": str(run_dir)},
        "controller": {"controller": args.controller, "mode": args.mode, "driver": args.driver},
    }
    if args.record:  # step 0 waits until the recorder is matched (vehicle: controller + recorder)
        per_node["sim"].update(min_vehicle_subscribers=2, min_suspension_subscribers=1)
        per_node["track"]["min_track_subscribers"] = 2
    for name in ("sim", "controller"):
        per_node[name]["cpu_latency_us"] = args.cpu_latency_us
    if args.mode == "realtime":
        for name in ("sim", "controller", "track"):
            per_node[name]["realtime_priority"] = args.realtime_priority
    values = {**common, **per_node[node]}
    specs = {s.name: s for s in dict(node_specs())[node]}
    for item in args.param or []:
        target, _, assignment = item.partition(":")
        if target == node:
            key, _, text = assignment.partition("=")
            spec = specs.get(key)  # a text parameter stays text (cpu_affinity=1 is the CPU list "1")
            values[key] = text if spec is not None and isinstance(spec.default, str) else _yaml_scalar(text)
    if node == "track":
        values.pop("mode", None)
    out = ["--ros-args", "--params-file", str(ros_params)]
    for key, value in values.items():
        out += ["-p", f"{key}:={_ros_value(value)}"]
    return out + ["--log-level", args.log_level]


def _yaml_scalar(text: str) -> Any:
    import yaml

    value = yaml.safe_load(text) if text else ""
    if isinstance(value, str):
        try:
            return float(value)  # YAML 1.1 reads 1e-8 as text
        except ValueError:
            return value
    return value


def _param(text: str) -> str:
    node, sep, assignment = text.partition(":")
    if not sep or node not in {n for _, n in NODES} or "=" not in assignment or not assignment.split("=")[0]:
        raise argparse.ArgumentTypeError(f"'{text}': expected NODE:NAME=VALUE with NODE one of controller, track, sim")
    return text


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"'{value}'" if value else "''"
    return repr(value)


class DiagnosticsListener:
    """Collects the newest DiagnosticStatus of each railmpc node on /diagnostics (own rclpy context)."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from railmpc_msgs_py.convert import decode_diagnostics
        from rclpy.executors import SingleThreadedExecutor

        from railmpc_msgs_py import contract as c

        self._decode = decode_diagnostics
        self.context = rclpy.Context()  # type: ignore[attr-defined]
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("railmpc_up", context=self.context)
        self.latest: dict[str, dict[str, str]] = {}
        self.received: dict[str, float] = {}
        self.node.create_subscription(c.DiagnosticArray, c.DIAGNOSTICS_TOPIC, self._on, c.DIAGNOSTICS_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on(self, msg: Any) -> None:
        for name, values in self._decode(msg).items():
            key = name.removeprefix("railmpc/")
            self.latest[key] = values
            self.received[key] = time.monotonic()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - context shut down under us
                return

    def wait_fresh(self, names: list[str], since: float, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(self.received.get(n, 0.0) < since for n in names):
            time.sleep(0.05)

    def close(self) -> None:
        """Stop the spin thread first, then tear down: destroying the node under a spinning executor can
        abort the process at exit ("terminate called without an active exception")."""
        self._stop.set()
        self.thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def counters(values: dict[str, str]) -> dict[str, Any]:
    """The numeric (and boolean) entries of a node's diagnostics."""
    out: dict[str, Any] = {}
    for key, text in values.items():
        if key in ("level", "message"):
            continue
        try:
            out[key] = int(text)
        except ValueError:
            try:
                out[key] = float(text)
            except ValueError:
                out[key] = {"True": True, "False": False}.get(text, text)
    return out


def stop(proc: subprocess.Popen[bytes]) -> int:
    """SIGINT, then SIGTERM after STOP_GRACE, then SIGKILL; the exit status."""
    for sig, wait in ((signal.SIGINT, STOP_GRACE), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    return int(proc.wait())


def rms_json(controller: str, measurements: np.ndarray, forces: np.ndarray) -> dict[str, Any] | None:
    from railmpc_core.report import rms_of_run

    try:
        out: dict[str, Any] = rms_of_run(controller, measurements, forces).to_json()
        return out
    except ValueError:
        return None  # too few samples for the confidence intervals


def absolute_paths(args: argparse.Namespace) -> None:
    """The nodes run in the run directory: make every file argument absolute first."""
    for key in ("params", "ros_params", "workspace", "record"):
        value = getattr(args, key)
        if value:
            setattr(args, key, str(Path(value).resolve()))
    for prefix in ("csv:", "replay:"):
        if args.track.startswith(prefix) and len(args.track) > len(prefix):
            args.track = prefix + str(Path(args.track[len(prefix) :]).resolve())


def run_up(args: argparse.Namespace) -> dict[str, Any]:
    absolute_paths(args)
    ws = Path(args.workspace) if args.workspace else workspace()
    ros_params = Path(args.ros_params) if args.ros_params else ws / "params" / "railmpc.yaml"
    domain_id = args.domain_id if args.domain_id is not None else default_domain_id()
    run_dir = Path(args.run_dir) if args.run_dir else Path(tempfile.mkdtemp(prefix="railmpc-up-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("sim_summary.json", "sim_run.npz"):  # a reused --run-dir must not report an older run
        (run_dir / stale).unlink(missing_ok=True)
    exes = {node: executable(ws, pkg, node) for pkg, node in NODES}
    env = node_env(domain_id, args.discovery_range, ws)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = args.discovery_range  # for our own listener
    t_start = time.monotonic()
    recorder = start_recording(args, env, ws) if args.record else None  # first: it must see step 0
    listener: DiagnosticsListener | None = None
    procs: dict[str, subprocess.Popen[bytes]] = {}
    recording: dict[str, Any] | None = None
    try:
        listener = DiagnosticsListener(domain_id)
        for _, node in NODES:
            with open(run_dir / f"{node}.log", "wb") as log:  # the child keeps its own descriptor
                procs[node] = subprocess.Popen(
                    [str(exes[node]), *node_args(args, node, run_dir, ros_params)],
                    env=env,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    cwd=run_dir,
                )
        timeout = args.timeout if args.timeout is not None else 60.0 + 20.0 * args.duration
        deadline = time.monotonic() + timeout
        while procs["sim"].poll() is None and time.monotonic() < deadline:
            dead = [n for n, p in procs.items() if n != "sim" and p.poll() is not None]
            if dead:  # a node died before the run ended: no point waiting for the sim
                print(f"railmpc up: {', '.join(dead)} exited early; see {run_dir}", file=sys.stderr)
                for node in dead:  # its own last words: usually the one-line error naming the bad value
                    lines = (run_dir / f"{node}.log").read_text(errors="replace").strip().splitlines()
                    if lines:
                        print(f"railmpc up: {node}: {lines[-1]}", file=sys.stderr)
                break
            time.sleep(0.05)
        t_done = time.monotonic()
        others = [n for n in procs if n != "sim" and procs[n].poll() is None]
        listener.wait_fresh(others, t_done, timeout=3.0)
    finally:
        codes = {node: stop(proc) for node, proc in reversed(list(procs.items()))}
        try:
            if recorder is not None:  # last: after every node has stopped publishing
                recording = recorder.stop().to_json()
        finally:
            if listener is not None:
                listener.close()
    summary_path = run_dir / "sim_summary.json"
    sim = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    diag = {node: counters(values) for node, values in sorted(listener.latest.items())}
    if sim:  # the sim's own end-of-run counters are authoritative (its last /diagnostics may be missed)
        diag["sim"] = {**diag.get("sim", {}), **{k: v for k, v in sim.items() if isinstance(v, int | float)}}
        diag["sim"].update(sim.get("rejections", {}))
    controller_name = str(diag.get("controller", {}).get("controller", args.controller))
    rms = None
    run_file = run_dir / "sim_run.npz"
    if run_file.exists():
        with np.load(run_file) as data:
            rms = rms_json(controller_name, data["measurements"], data["forces"])
    from railmpc_core.params import load_params
    from railmpc_core.track import n_samples

    expected = n_samples(args.duration, load_params(args.params).sample_time)
    return {
        "controller": args.controller,
        "mode": args.mode,
        "duration_s": args.duration,
        "seed": args.seed,
        "track": args.track,
        "steps": sim.get("steps", 0),
        "steps_expected": expected,
        "steps_per_s": sim.get("steps_per_s", 0.0),
        "late_commands": sim.get("late_commands"),
        "rms": rms,
        "diagnostics": diag,
        "sim": sim,
        "exit_codes": codes,
        "wall_time_s": time.monotonic() - t_start,
        "run_dir": str(run_dir),
        "domain_id": domain_id,
        "record": recording,
    }


def start_recording(args: argparse.Namespace, env: dict[str, str], ws: Path) -> Any:
    """--record DIR: the built recorder (`ros2 run recorder record`), the run's configuration in its metadata."""
    from recorder.control import start_recorder

    config = {key: getattr(args, key) for key in ("controller", "mode", "duration", "seed", "track", "params")}
    config["node_params"] = [str(p) for p in args.param or []]
    return start_recorder(args.record, env=env, run_config=config, executable=executable(ws, "recorder", "record"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--controller", choices=CONTROLLERS, default="skyhook", help="controller (default: %(default)s)"
    )
    parser.add_argument("--mode", choices=MODES, default="lockstep", help="run mode (default: %(default)s)")
    parser.add_argument("--duration", type=_positive, default=2.0, metavar="S", help="run length in s (default: 2)")
    parser.add_argument("--seed", type=int, default=1, metavar="N", help="random track seed (default: 1)")
    parser.add_argument(
        "--track",
        default="random",
        help="random | gradient | dip | crest | csv:FILE | replay:RUN.mcap (the track input of a recorded run) "
        "(default: random)",
    )
    parser.add_argument("--params", metavar="FILE", help="vehicle parameter YAML (default: the shipped set)")
    parser.add_argument(
        "--ros-params", metavar="YAML", help="node parameter file (default: ros2_ws/params/railmpc.yaml)"
    )
    parser.add_argument("--driver", default="topic", help="actuator driver of the controller (default: topic)")
    parser.add_argument("--domain-id", type=int, metavar="ID", help="ROS_DOMAIN_ID of the run (default: from the pid)")
    parser.add_argument(
        "--discovery-range",
        choices=("LOCALHOST", "SUBNET"),
        default="LOCALHOST",
        help="ROS_AUTOMATIC_DISCOVERY_RANGE (default: LOCALHOST; SUBNET is the opt-in to other hosts)",
    )
    parser.add_argument(
        "--realtime-priority",
        type=_int_in(0, 99),
        default=0,
        metavar="P",
        help="realtime mode: SCHED_FIFO priority 1-99 of the node processes (default: 0, normal scheduling)",
    )
    parser.add_argument(
        "--cpu-latency-us",
        type=_int_in(-1, 1_000_000),
        default=0,
        metavar="US",
        help="CPU wake-up latency the sim and the controller request from the kernel while they run (PM QoS, "
        "needs root; -1: leave the idle policy alone) (default: %(default)s)",
    )
    parser.add_argument(
        "--param",
        action="append",
        type=_param,
        metavar="NODE:NAME=VALUE",
        help="set a node parameter, e.g. controller:mpc_u_max=60000 (repeatable; see docs/ros.md)",
    )
    parser.add_argument(
        "--record", metavar="DIR", help="record every topic to an MCAP file in DIR (recorder first in, last out)"
    )
    parser.add_argument("--run-dir", metavar="DIR", help="where logs and the sim's results go (default: a temp dir)")
    parser.add_argument("--workspace", metavar="DIR", help="colcon workspace (default: this tree's ros2_ws)")
    parser.add_argument("--timeout", type=_positive, metavar="S", help="give up after S s (default: 60 + 20*duration)")
    parser.add_argument(
        "--log-level", default="warn", choices=("debug", "info", "warn", "error"), help="node log level"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _int_in(low: int, high: int) -> Any:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"'{text}' is outside [{low}, {high}]")
        return value

    return parse


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"'{text}' must be a positive number")
    return value


def cmd_up(args: argparse.Namespace) -> int:
    from recorder.control import RecorderFailed

    try:
        result = run_up(args)
    except FileNotFoundError as exc:
        print(f"railmpc up: error: {exc}", file=sys.stderr)
        return 2
    except RecorderFailed as exc:  # e.g. an unwritable --record directory
        print(f"railmpc up: error: --record {args.record}: {exc}", file=sys.stderr)
        return 2
    ok = result["steps"] > 0 and result["steps_expected"] == result["steps"]
    ok = ok and all(code == 0 for code in result["exit_codes"].values())
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(
            f"{result['controller']} {result['mode']}: {result['steps']} steps, {result['steps_per_s']:.0f} steps/s, "
            f"late commands {result['late_commands']}, run dir {result['run_dir']}"
        )
        if result["rms"] is not None:
            from railmpc_core.report import format_table

            print(format_table([(result["rms"]["controller"], result["rms"])]))
        if result["record"] is not None:
            print(f"recorded {result['record']['messages']} messages to {result['record']['path']}")
    if not ok:
        print(
            f"railmpc up: run incomplete (exit codes {result['exit_codes']}); logs in {result['run_dir']}",
            file=sys.stderr,
        )
    return 0 if ok else 1


def register(subparsers: Any) -> None:
    """Entry point of the group railmpc.cli_commands: adds `railmpc up` (needs ROS 2 only to run)."""
    parser = subparsers.add_parser(
        "up",
        help="run the ROS 2 node graph (separate processes) and summarise it",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
        needs_ros=True,
    )
    add_arguments(parser)
    parser.set_defaults(func=cmd_up)


def main(argv: list[str] | None = None) -> int:
    """`ros2 run railmpc_bringup up ...` (same options as `railmpc up`)."""
    parser = argparse.ArgumentParser(prog="railmpc up")
    add_arguments(parser)
    args, _ros = parser.parse_known_args(argv)
    return cmd_up(args)


if __name__ == "__main__":
    raise SystemExit(main())
