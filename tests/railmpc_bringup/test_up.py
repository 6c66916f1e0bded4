"""`railmpc up` in lock-step equals the core's step simulation to the bit, for every controller; a node that
fails ends the run; node parameters arrive with their declared types, and an unknown one starts nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from railmpc_core.report import rms_of_run

from tests.railmpc_bringup.graph import core_run, load_sim_run, next_domain, railmpc_up

DURATION, SEED = 2.0, 7


@pytest.mark.parametrize("controller", ["passive", "skyhook", "mpc"])
def test_lockstep_run_equals_core_simulation(controller: str, tmp_path: Path) -> None:
    out = railmpc_up(
        "--controller",
        controller,
        "--mode",
        "lockstep",
        "--duration",
        str(DURATION),
        "--seed",
        str(SEED),
        domain=next_domain(),
        run_dir=tmp_path,
    )
    core = core_run(controller, DURATION, SEED)
    run = load_sim_run(tmp_path)
    n = len(core.inputs)
    assert out["steps"] == n == 2000 and out["steps_expected"] == n
    assert np.array_equal(run["inputs"], core.inputs)
    assert np.array_equal(run["measurements"], core.measurements), "sim data differ from railmpc simulate"
    assert np.array_equal(run["forces"], core.forces), "applied forces differ from railmpc simulate"
    assert out["late_commands"] == 0
    assert out["rms"] == rms_of_run(core.controller, core.measurements, core.forces).to_json()
    assert out["steps_per_s"] > 100
    assert all(code == 0 for code in out["exit_codes"].values()), out["exit_codes"]
    diag = out["diagnostics"]
    assert diag["controller"]["steps"] == n and diag["controller"]["rejected_total"] == 0
    assert diag["sim"]["rejected_total"] == 0 and diag["track"]["rejected_total"] == 0
    assert diag["controller"]["clamped"] == 0 and diag["controller"]["slew_limited"] == 0


def test_a_node_that_fails_ends_the_run_at_once(tmp_path: Path) -> None:
    import json
    import subprocess
    import time

    from tests.railmpc_bringup.graph import VENV, ros_env

    domain = next_domain()
    t0 = time.monotonic()
    done = subprocess.run(
        [str(VENV / "bin" / "railmpc"), "up", "--driver", "can", "--param", "controller:can_interface=socketcan",
         "--duration", "60", "--domain-id", str(domain), "--run-dir", str(tmp_path), "--json"],
        env=ros_env(domain), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 1 and time.monotonic() - t0 < 45.0
    out = json.loads(done.stdout)
    assert out["exit_codes"]["controller"] == 2 and out["steps"] < 60000
    assert "can driver: cannot open" in (tmp_path / "controller.log").read_text()  # this machine has no SocketCAN
    assert "controller exited with status 2" in done.stderr


def test_a_param_gets_its_declared_type_and_skip_leaves_out_the_transient(tmp_path: Path) -> None:
    """`--param controller:mpc_u_max=60000`, the example of `up --help`: the controller declares a float and
    starts with it. `--skip 0.5` leaves the first 500 samples out of the RMS, and the JSON says so."""
    out = railmpc_up(
        "--controller", "skyhook", "--duration", str(DURATION), "--seed", str(SEED),
        "--param", "controller:mpc_u_max=60000", "--skip", "0.5", domain=next_domain(), run_dir=tmp_path,
    )  # fmt: skip
    assert all(code == 0 for code in out["exit_codes"].values()), out["exit_codes"]
    assert out["steps"] == out["steps_expected"] == 2000
    assert out["skip_s"] == 0.5 and out["dt_s"] == 0.001
    run = load_sim_run(tmp_path)
    assert out["rms"] == rms_of_run(out["rms"]["controller"], run["measurements"], run["forces"], 500).to_json()


def test_an_unknown_param_is_refused_before_any_node_starts(tmp_path: Path) -> None:
    import subprocess

    from tests.railmpc_bringup.graph import VENV, ros_env

    domain = next_domain()
    done = subprocess.run(
        [str(VENV / "bin" / "railmpc"), "up", "--param", "controller:max_forc=1000.0", "--domain-id", str(domain),
         "--run-dir", str(tmp_path / "run"), "--json"],
        env=ros_env(domain), capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr == (
        "railmpc up: error: --param controller:max_forc=1000.0: "
        "node 'controller' has no parameter 'max_forc' (did you mean 'max_force'?)\n"
    )
    assert not (tmp_path / "run").exists(), "no run directory, so no node log: nothing was started"
