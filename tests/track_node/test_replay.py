"""`track: replay:RUN.mcap`: a new controller driven by exactly the track input of a recorded run."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np

from tests.railmpc_bringup.graph import VENV, load_sim_run, next_domain, railmpc_up, ros_env


def test_a_recorded_runs_track_drives_a_new_run_to_the_bit(tmp_path: Path) -> None:
    old = railmpc_up(
        "--controller", "skyhook", "--duration", "2", "--seed", "11", "--record", str(tmp_path / "log"),
        domain=next_domain(), run_dir=tmp_path / "old",
    )  # fmt: skip
    log = old["record"]["path"]
    new = railmpc_up(
        "--controller", "passive", "--duration", "2", "--track", f"replay:{log}",
        domain=next_domain(), run_dir=tmp_path / "new",
    )  # fmt: skip
    assert new["steps"] == 2000
    # The random seed of the new run (default 1) plays no part: its input is the old run's, bit for bit.
    assert np.array_equal(load_sim_run(tmp_path / "new")["inputs"], load_sim_run(tmp_path / "old")["inputs"])
    assert new["rms"]["acc_pctg"] != old["rms"]["acc_pctg"]  # and the new controller answered it

    # A log shorter than the run asked for is refused, naming the file and what it holds.
    domain = next_domain()
    cmd = [str(VENV / "bin" / "railmpc"), "up", "--duration", "3", "--track", f"replay:{log}", "--json"]
    done = subprocess.run(
        cmd + ["--domain-id", str(domain), "--run-dir", str(tmp_path / "short")],
        env=ros_env(domain), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 1 and json.loads(done.stdout)["exit_codes"]["track"] == 2
    assert f"replay:{log} holds 2000 track samples, 2000 of the 3000 needed" in done.stderr
