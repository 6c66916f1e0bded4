"""`railmpc gain`, `railmpc paper`, `railmpc bench lmi`: output contract and errors (in-process main())."""

from __future__ import annotations

import json

import numpy as np
import pytest
from railmpc_core.cli.main import main


def run(capsys, argv):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_gain_json_contract(capsys):
    code, out, _ = run(capsys, ["gain", "--json"])
    data = json.loads(out)
    assert code == 0
    assert np.array(data["F"]).shape == (2, 10)
    assert data["path"] == "certificate" and data["alpha2"] == pytest.approx(1000 * 0.5**2)
    assert data["solve_ms"] >= 0


def test_gain_with_binding_constraints_uses_the_sdp(capsys):
    state = "0.02,0.002,0.2,0.2,0.015,0.015,0.015,0.015,0.003,0.003"
    code, out, _ = run(capsys, ["gain", "--json", "--state", state, "--constraints", "--r1", "1e-8"])
    data = json.loads(out)
    assert code == 0 and data["path"] == "sdp" and data["backend"] == "ipm"
    assert data["status"] in ("optimal", "inaccurate")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["gain", "--state", "1,2,3"], "--state"),
        (["gain", "--gamma2", "300"], "smallest feasible gamma2"),
        (["gain", "--u-max", "-5"], "u_max"),
    ],
)
def test_gain_errors_are_one_line_exit_2(capsys, argv, message):
    code, _, err = run(capsys, argv)
    assert code == 2 and message in err and err.count("\n") == 1


def test_paper_lists_the_table2_rows(capsys):
    code, out, _ = run(capsys, ["paper", "--json", "--duration", "11", "--skip", "1", "--engine", "batch"])
    data = json.loads(out)
    labels = [r["label"] for r in data["runs"]]
    assert code == 0 and labels[:2] == ["passive", "skyhook"] and len(labels) == 5
    assert [r["config"]["r1"] for r in data["runs"][2:]] == [1e-9, 1e-8, 1e-8]
    assert all(r["predicted"] is not None and "ci95" in r["simulated"] for r in data["runs"])


def test_bench_lmi_json_contract(capsys):
    code, out, _ = run(
        capsys,
        [
            "bench",
            "lmi",
            "--json",
            "--states",
            "8",
            "--repeat",
            "2",
            "--reference-states",
            "1",
            "--backends",
            "",
            "--no-baseline",
            "--in-loop-samples",
            "20",
            "--in-loop-budget",
            "50",
        ],
    )
    data = json.loads(out)
    assert code == 0 and data["states"] == 8
    # the in-loop solve on consecutive binding samples against a cold solve of the same state: with iterations
    # enough to reach the gap, every certified gain is within 1e-3 of the cold optimum (the dual bound holds)
    il = data["in_loop"]
    assert {"p50_ms", "p99_ms", "success", "samples", "alpha2_rel_err_max", "gap_max"} <= set(il)
    assert 0 < il["samples"] <= 20 and il["budget"] == 50
    assert il["success"] >= 0.8 * il["samples"] and il["alpha2_rel_err_max"] <= il["gap_max"] <= 1e-3
    assert 0 < data["binding_fraction"] < 1
    assert {"p50_us", "p99_us", "success_rate"} <= set(data["certificate"])
    assert data["sdp"]["ipm"]["success_rate"] == 1.0
    # a solve with no earlier iterate, stopped at the 1e-3 dual gap: within 1e-3 of the full solve to 1e-6
    cold = data["sdp"]["ipm_cold_certified"]
    assert cold["n"] == data["sdp"]["ipm"]["n"] and cold["success"] == cold["n"]
    assert cold["alpha2_rel_err_max"] <= 1e-3 and cold["iterations_p50"] < data["sdp"]["ipm"]["iterations_p50"]
