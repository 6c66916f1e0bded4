"""A lock-step `railmpc up` run recorded by the recorder: the log holds the sim's own samples to the bit.

Samples the recorder did not receive (the start race and stalls of a loaded machine, docs/recorder.md) are
printed, not failed on: the 1 kHz loss-free claim is made by test_record_node.py and the benchmark."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from recorder.analyse import LogError, analyse_run, load_run
from recorder.control import start_recorder

REPO = Path(__file__).resolve().parents[2]
SIM_EXE = REPO / "ros2_ws/install/sim_node/lib/sim_node/sim"
RECORD_EXE = REPO / "ros2_ws/install/recorder/lib/recorder/record"


@pytest.mark.skipif(not (SIM_EXE.exists() and RECORD_EXE.exists()), reason="ros2_ws is not built (make setup)")
def test_lockstep_up_run_is_recorded_to_the_bit(tmp_path: Path, ros_env: dict[str, str]) -> None:
    rec = start_recorder(  # the colcon-built executable, as `ros2 run recorder record` starts it
        tmp_path / "rec", env=ros_env, run_config={"controller": "skyhook", "seed": 3}, executable=RECORD_EXE
    )
    run_dir = tmp_path / "up"
    up = subprocess.run(
        [sys.executable, "-m", "railmpc_core.cli.main", "up", "--controller", "skyhook", "--duration", "3",
         "--seed", "3", "--domain-id", ros_env["ROS_DOMAIN_ID"], "--run-dir", str(run_dir), "--timeout", "30",
         "--json"],
        env=ros_env, capture_output=True, text=True, timeout=90,
    )  # fmt: skip
    result = rec.stop()
    assert result.returncode == 0 and result.error is None
    if up.returncode != 0:  # the graph itself failed (tests/railmpc_bringup cover it); nothing to compare
        pytest.skip(f"railmpc up failed, not the recorder: {up.stderr.strip()[-300:]}")
    summary = json.loads(up.stdout)
    sim = np.load(run_dir / "sim_run.npz")
    try:
        run = load_run(result.path)
    except LogError as exc:  # the start race of docs/recorder.md in full: matched after the run ended
        if "no messages on the vehicle topic" not in str(exc):
            raise
        pytest.skip(f"the recorder matched the sim's publishers only after the run (known start race): {exc}")
    k = np.round(run.time / run.dt).astype(int)  # the step index of every recorded sample
    print(f"railmpc up + recorder: first recorded k = {k[0]}, {k.size} of {summary['steps']} samples recorded")
    assert summary["steps"] == 3000 and k[-1] < 3000
    # Every recorded sample is the one the sim computed for its stamp, to the bit.
    np.testing.assert_array_equal(run.measurements, sim["measurements"][k])
    np.testing.assert_array_equal(run.forces, sim["forces"][k])
    if k.size == 3000:  # the whole run: the analyser's RMS is `railmpc up`'s own summary
        ours = analyse_run(run, 0.0).to_json()
        for group in ("acc_pctg", "defl_mm", "force_kN"):
            assert ours[group] == pytest.approx(summary["rms"][group], rel=1e-12)
