"""The README's "Running the nodes one by one": its commands, one process each, give the run `railmpc up`
gives for the same configuration; a track node given another duration refuses the run in one line."""

from __future__ import annotations

import json
import re
import shlex
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
from railmpc_core.report import rms_of_run

from tests.railmpc_bringup.graph import ROOT, VENV, WS, next_domain, railmpc_up, ros_env

DURATION = 3.0  # s: the README's 60 s shortened


def readme_commands() -> list[list[str]]:
    """The `ros2 run PKG EXE ...` lines of the README's one-by-one block, as this machine runs them (the
    built executable; `ros2 run` resolves the same file), with the run shortened to DURATION."""
    text = (ROOT / "README.md").read_text()
    block = text.split("### Running the nodes one by one", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    commands = []
    for line in block.strip().splitlines():
        words = shlex.split(line.replace("duration:=60.0", f"duration:={DURATION}"))
        assert words[:2] == ["ros2", "run"], line
        pkg, exe = words[2:4]
        exe_path = WS / "install" / pkg / "lib" / pkg / exe
        commands.append([str(exe_path)] + [str(ROOT / w) if w.startswith("ros2_ws/") else w for w in words[4:]])
    return commands


def start(commands: list[list[str]], cwd: Path, domain: int) -> dict[str, subprocess.Popen[bytes]]:
    procs = {}
    for cmd in commands:
        name = Path(cmd[0]).name
        log = open(cwd / f"{name}.log", "wb")  # noqa: SIM115 - lives as long as the process
        procs[name] = subprocess.Popen(cmd, cwd=cwd, env=ros_env(domain), stdout=log, stderr=subprocess.STDOUT)
        time.sleep(0.5)
    return procs


def stop(procs: dict[str, subprocess.Popen[bytes]]) -> None:
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs.values():
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()


def test_the_readmes_commands_give_the_run_railmpc_up_gives(tmp_path: Path) -> None:
    commands = readme_commands()
    assert [Path(c[0]).name for c in commands] == ["record", "track", "sim", "controller"]
    domain = next_domain()
    procs = start(commands, tmp_path, domain)
    try:
        assert procs["sim"].wait(120) == 0, (tmp_path / "sim.log").read_text()
    finally:
        stop(procs)
    sim_log = (tmp_path / "sim.log").read_text()
    assert re.search(rf"done: {int(DURATION * 1000)} of {int(DURATION * 1000)} steps", sim_log), sim_log
    (out_dir,) = tmp_path.glob("sim-*")  # the sim's default output_dir
    summary = json.loads((out_dir / "sim_summary.json").read_text())
    assert summary["fault"] is None and summary["late_commands"] == 0
    with np.load(out_dir / "sim_run.npz") as data:
        by_hand = rms_of_run("mpc", data["measurements"], data["forces"]).to_json()

    up = railmpc_up("--controller", "mpc", "--duration", str(DURATION), "--seed", "1",
                    domain=next_domain(), run_dir=tmp_path / "up")  # fmt: skip
    assert up["skip_s"] == 0.0
    assert by_hand == up["rms"], "the same run, started by hand or by railmpc up"

    (log,) = (tmp_path / "runs").glob("*.mcap")
    analysed = subprocess.run(
        [str(VENV / "bin" / "railmpc"), "analyse", str(log), "--skip", "0", "--json"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert analysed.returncode == 0, analysed.stderr
    measured = json.loads(analysed.stdout)["runs"][0]
    for group in ("acc_pctg", "defl_mm", "force_kN"):
        assert measured[group] == up["rms"][group], f"{group}: the log holds the whole run"


def test_a_track_node_with_another_duration_refuses_the_run_in_one_line(tmp_path: Path) -> None:
    commands = readme_commands()[1:3]  # track and sim: the track told 2 s, the sim 3 s
    commands[0] += ["-p", "duration:=2.0", "-p", "min_track_subscribers:=1"]
    commands[1] += ["-p", "min_vehicle_subscribers:=0", "-p", "min_suspension_subscribers:=0"]
    procs = start(commands, tmp_path, next_domain())
    try:
        assert procs["track"].wait(60) == 2
        time.sleep(2.5)
        assert procs["sim"].poll() is None, "the sim waits for a track node for its run"
    finally:
        stop(procs)
    errors = [line for line in (tmp_path / "track.log").read_text().splitlines() if "ERROR" in line]
    assert len(errors) == 1 and "this node's duration gives 2000 steps, the sim's 3000" in errors[0], errors
    assert "lock-step: step 0 waits for command and track" in (tmp_path / "sim.log").read_text()
