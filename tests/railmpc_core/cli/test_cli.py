"""The `railmpc` command line as a user runs it: JSON layout, tables, help, and exit status 2 on errors."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

RAILMPC = [str(Path(sys.executable).parent / "railmpc")]


def run(*args, check=True):
    proc = subprocess.run(RAILMPC + list(args), capture_output=True, text=True, timeout=120)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_predict_json_layout():
    data = json.loads(run("predict", "--controller", "passive", "--json").stdout)
    assert data["controller"] == "passive"
    assert set(data["acc_pctg"]) == {"leading", "centre", "trailing"}
    assert set(data["defl_mm"]) == {"leading", "trailing"} and set(data["force_kN"]) == {"leading", "trailing"}


def test_simulate_json_has_confidence_intervals_and_run_facts():
    data = json.loads(run("simulate", "--controller", "skyhook", "--duration", "20", "--seed", "3", "--json").stdout)
    assert data["steps"] == 20000 and data["seed"] == 3 and data["engine"] == "batch"
    assert data["ci95"]["acc_pctg"]["centre"] > 0


def test_human_table_by_default():
    out = run("predict", "--controller", "skyhook").stdout
    assert "acc centre %g" in out and "skyhook (predicted)" in out


def test_every_subcommand_has_help():
    top = run("--help").stdout
    for command in ("predict", "simulate", "compare"):
        assert command in top
        assert "--json" in run(command, "--help").stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["predict", "--params", "/no/such.yaml"], "/no/such.yaml: cannot read parameter file"),
        (["predict", "--speed", "-5"], "--speed: parameter 'speed' = -5.0 must be positive"),
        (["predict", "--speed", "fast"], "argument --speed: 'fast' is not a number"),
        (["simulate", "--track", "bumpy"], "--track: unknown track 'bumpy'"),
        (["simulate", "--duration", "4"], "--duration 4 s must exceed twice --skip 5 s"),
        (["simulate", "--skip", "-5"], "--skip -5 s must not be negative"),
        (["simulate", "--duration", "0.03", "--skip", "0"], "leaves too few samples for 20 batches"),
        (["paper", "--skip", "-1"], "--skip -1 s must not be negative"),
        (["simulate", "--controller", "lqr"], "invalid choice: 'lqr'"),
        (["predict", "--skyhook-gain", "-1", "--controller", "skyhook"], "skyhook gain = -1.0 must be non-negative"),
        (["nonsense"], "invalid choice"),
    ],
)
def test_errors_are_one_line_on_stderr_with_status_2(args, message):
    proc = run(*args, check=False)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_params_file_via_cli(tmp_path):
    bad = tmp_path / "v.yaml"
    bad.write_text("body_mass: 38000\n")
    proc = run("predict", "--params", str(bad), check=False)
    assert proc.returncode == 2 and f"{bad}: missing parameter(s)" in proc.stderr


def test_predict_with_estimated_state_reports_the_estimation_error_per_state():
    data = json.loads(run("predict", "--controller", "skyhook", "--state-source", "estimated", "--delay-model",
                          "white", "--speed", "200", "--json").stdout)
    assert data["controller"] == "skyhook-ideal-estimated"
    assert set(data["estimation_error"]) >= {"body_vertical_velocity", "trailing_primary_deflection"}
    assert all(v > 0 for v in data["estimation_error"].values())


def test_a_bad_sensor_option_is_one_line_naming_it():
    proc = run("simulate", "--controller", "mpc", "--state-source", "estimated", "--sensors", "/nonexistent.yaml",
               check=False)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "/nonexistent.yaml: cannot read sensor file" in proc.stderr
