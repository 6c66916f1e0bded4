"""The LMI-MPC in real time: the SDP runs in a process of its own, the 1 kHz loop always has a gain."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.railmpc_bringup.graph import next_domain, railmpc_up

pytestmark = pytest.mark.realtime  # judges wall-clock behaviour: run alone (tests/conftest.py)


def run_constrained(tmp_path: Path, *params: str) -> tuple[dict[str, Any], dict[str, Any], dict[str, int]]:
    """A 4 s real-time run with both constraints on: (summary, controller diagnostics, counts per path).

    These runs check the paths and gain ages the controller reports, not the graph's timing (bench/ and
    tests/sim_node measure that). With the solver process busy beside the SCHED_FIFO nodes the track node has
    been held off for more than the sim's default 100 samples (1 run in ~6 of the realtime pass, "no track sample
    for step 357"), so the sim holds the last track sample for up to 1 s here."""
    out = railmpc_up(
        "--controller", "mpc", "--mode", "realtime", "--duration", "4", "--realtime-priority", "20",
        "--param", "controller:mpc_u_max=60000.0", "--param", "controller:mpc_defl_max=0.06",
        "--param", "sim:track_hold=1000", *params,
        domain=next_domain(), run_dir=tmp_path, timeout=180.0,
    )  # fmt: skip
    assert out["steps"] == 4000
    c = out["diagnostics"]["controller"]
    paths = {k.removeprefix("path_"): v for k, v in c.items() if k.startswith("path_")}
    assert paths.get("zero", 0) == 0 and sum(paths.values()) == c["steps"]
    return out, c, paths


def test_realtime_mpc_with_binding_constraints(tmp_path: Path) -> None:
    out, c, paths = run_constrained(tmp_path)
    assert paths.get("certificate", 0) > 0, paths
    assert paths.get("certified", 0) + paths.get("hinf", 0) > 0, f"the constraints never bound: {paths}"
    # No SDP runs inside the loop: by construction the loop's gains are the certificate (checked in the loop,
    # microseconds), a background SDP gain certified at x[k] ("certified") or F_inf ("hinf"). Wall-clock callback
    # times are not asserted here (an SDP now takes ~10 ms, within scheduling jitter; latency is bench/'s job).
    assert "tracked" not in paths
    assert out["rms"]["force_kN"]["leading"] > 0.1
    assert c["gain_age_max"] >= 0 and 0 < c["solve_ms_p50"] <= c["solve_ms_p99"]


def test_realtime_mpc_solves_at_the_state_inside_the_cycle_when_asked(tmp_path: Path) -> None:
    """mpc_inloop_budget = 1: one IPM iteration at x[k] in the loop, applied where it is certified at x[k]
    ("tracked"); every other step takes the same certified paths as without it."""
    _, _, paths = run_constrained(tmp_path, "--param", "controller:mpc_inloop_budget=1")
    assert paths.get("tracked", 0) > 0, paths


def test_with_a_gain_age_of_one_no_applied_gain_is_older_than_a_sample(tmp_path: Path) -> None:
    """mpc_max_gain_age = 1: the bank holds no gain solved for a sample more than one before now, so what is
    applied is the certificate, a certified gain at most one sample old, or F_inf clipped; here with the solver
    process on one IPM iteration per state (mpc_solver_budget = 1, which reaches it:
    tests/controller_node/test_params.py) for the state predicted 4 samples ahead (mpc_prediction_horizon, which
    /diagnostics reports with the ages it qualifies). How often its gains arrive in time is measured, not
    asserted (docs/lmi.md, section 6)."""
    _, c, paths = run_constrained(tmp_path, "--param", "controller:mpc_solver_budget=1", "--param",
                                  "controller:mpc_max_gain_age=1", "--param", "controller:mpc_prediction_horizon=4")
    assert c["gain_age_max"] <= 1 and c["prediction_horizon"] == 4
    assert set(paths) <= {"certificate", "certified", "hinf"}, paths
    assert paths.get("certified", 0) + paths.get("hinf", 0) > 0, f"the constraints never bound: {paths}"
    assert c["solve_ms_p50"] > 0


def test_in_loop_iterations_after_the_command_without_a_solver_process(tmp_path: Path) -> None:
    """mpc_inloop_phase = after, mpc_solver_process = false: no SDP process (no solve times), the iteration runs
    after each binding sample's command, and its gain serves the next sample where certified there: path
    certified at gain age 1, never tracked (the command waits for no iteration)."""
    _, c, paths = run_constrained(tmp_path, "--param", "controller:mpc_inloop_budget=1", "--param",
                                  "controller:mpc_inloop_phase=after", "--param", "controller:mpc_solver_process=false",
                                  "--param", "controller:mpc_max_gain_age=1")
    assert set(paths) <= {"certificate", "certified", "hinf"}, paths
    assert paths.get("certified", 0) > 0 and c["gain_age_max"] == 1, paths
    assert "solve_ms_p50" not in c and c["prepare_time_mean_ms"] > 0
