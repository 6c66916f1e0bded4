"""`railmpc up --record`: the log of a lock-step run holds the sim's own samples to the bit, from step 0."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from recorder.analyse import analyse_run, load_run

REPO = Path(__file__).resolve().parents[2]
SIM_EXE = REPO / "ros2_ws/install/sim_node/lib/sim_node/sim"
RECORD_EXE = REPO / "ros2_ws/install/recorder/lib/recorder/record"


@pytest.mark.skipif(not (SIM_EXE.exists() and RECORD_EXE.exists()), reason="ros2_ws is not built (make setup)")
def test_lockstep_up_run_is_recorded_whole_and_analysed_as_up_summarises_it(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    run_dir = tmp_path / "up"
    up = subprocess.run(
        [sys.executable, "-m", "railmpc_core.cli.main", "up", "--controller", "skyhook", "--duration", "2",
         "--seed", "3", "--domain-id", ros_env["ROS_DOMAIN_ID"], "--run-dir", str(run_dir), "--timeout", "60",
         "--record", str(tmp_path / "rec"), "--json"],
        env=ros_env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert up.returncode == 0, up.stderr[-2000:]
    summary = json.loads(up.stdout)
    record = summary["record"]
    assert record["error"] is None and Path(record["path"]).parent == tmp_path / "rec"
    sim = np.load(run_dir / "sim_run.npz")
    run = load_run(record["path"])
    # The recorder was started first and the sim held step 0 for it: every sample is there, the sim's to the bit.
    assert run.first_step == 0 and run.missing_samples == 0 and run.time.size == summary["steps"] == 2000
    np.testing.assert_array_equal(run.measurements, sim["measurements"])
    np.testing.assert_array_equal(run.forces, sim["forces"])
    assert record["counts"]["/railmpc/vehicle"] >= 2000  # lock-step re-sends count too
    ours = analyse_run(run, 0.0).to_json()
    for group in ("acc_pctg", "defl_mm", "force_kN"):
        assert ours[group] == pytest.approx(summary["rms"][group], rel=1e-12)
        assert ours["ci95"][group] == pytest.approx(summary["rms"]["ci95"][group], rel=1e-9)
