"""Every RMS table of a run says which part of the run it covers: `railmpc up`, `demo`, `analyse`, `simulate`
(and `compare`, `paper`) print one sentence, railmpc_core.report.rms_span, with it. `up` skips what `analyse`
skips by default, so the two tables of one run agree. No DDS: nothing here starts a node."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from railmpc_core.cli.main import main as railmpc
from railmpc_core.errors import ConfigError
from railmpc_core.measurement import N_MEASUREMENTS
from railmpc_core.report import rms_span
from recorder.analyse import add_arguments as analyse_arguments

from railmpc_bringup import demo, up
from tests.recorder.synthetic import write_run

DT = 0.001


def parser_default(add_arguments: Any, option: str, *required: str) -> Any:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return getattr(parser.parse_args(list(required)), option)


def test_the_sentence() -> None:
    assert rms_span(5.0, 60.0) == "RMS over t = 5 .. 60 s (first 5 s skipped)"
    assert rms_span(0.0, 2.0) == "RMS over t = 0 .. 2 s (nothing skipped)"
    assert rms_span(2.5, None) == "RMS from t = 2.5 s to the end of each run (first 2.5 s skipped)"


def test_up_skips_what_analyse_skips_unless_the_run_is_too_short_for_it() -> None:
    analyse_default = parser_default(analyse_arguments, "skip", "run.mcap")
    assert parser_default(up.add_arguments, "skip") is None, "unset: chosen from the run's length"
    assert up.select_skip(None, 60.0, DT) == analyse_default == 5.0
    assert up.select_skip(None, 10.5, DT) == analyse_default
    assert up.select_skip(None, 2.0, DT) == 0.0, "the default 2 s run: nothing to skip, and its table says so"
    assert up.select_skip(0.5, 2.0, DT) == 0.5


@pytest.mark.parametrize(
    ("skip", "duration", "complaint"),
    [
        (-1.0, 20.0, "--skip -1 s must not be negative"),
        (1.5, 2.0, "--duration 2 s must exceed twice --skip 1.5 s"),
        (0.99, 2.0, "--duration 2 s after --skip 0.99 s leaves too few samples for 20 batches"),
    ],
)
def test_an_explicit_skip_is_checked_as_simulate_checks_it(skip: float, duration: float, complaint: str) -> None:
    with pytest.raises(ConfigError) as refused:
        up.select_skip(skip, duration, 0.05)
    assert str(refused.value) == complaint


def test_up_refuses_a_bad_skip_before_anything_starts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert up.main(["--duration", "2", "--skip", "1.5", "--run-dir", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err == "railmpc up: error: --duration 2 s must exceed twice --skip 1.5 s\n"
    assert not (tmp_path / "run").exists()


def test_the_table_of_up_says_what_it_skipped(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rms = {"controller": "skyhook", **{g: dict.fromkeys(("leading", "centre", "trailing"), 1.0) for g in
                                        ("acc_pctg", "defl_mm", "force_kN")}}  # fmt: skip
    result = {"controller": "skyhook", "mode": "lockstep", "steps": 2000, "steps_expected": 2000, "steps_per_s": 1e3,
              "late_commands": 0, "rms": rms, "skip_s": 0.5, "dt_s": DT, "exit_codes": {"sim": 0},
              "run_dir": "/tmp/run", "record": None, "failures": []}  # fmt: skip
    monkeypatch.setattr(up, "run_up", lambda args, signals: result)
    parser = argparse.ArgumentParser()
    up.add_arguments(parser)
    assert up.cmd_up(parser.parse_args(["--skip", "0.5"])) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1] == "RMS over t = 0.5 .. 2 s (first 0.5 s skipped)" and lines[2].startswith("run ")


def test_demo_runs_up_with_its_skip_and_its_table_says_so() -> None:
    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    args = parser.parse_args(["--duration", "30", "--skip", "2.5"])
    up_parser = argparse.ArgumentParser()
    up.add_arguments(up_parser)
    assert up_parser.parse_args(demo.up_command("mpc", args, Path("/tmp/run"))).skip == 2.5
    assert "measured RMS over t = 2.5 .. 30 s (first 2.5 s skipped)" in demo.table_header(args)
    assert parser_default(demo.add_arguments, "skip") == parser_default(analyse_arguments, "skip", "run.mcap")


def test_the_tables_of_simulate_and_compare_say_what_they_skipped(capsys: pytest.CaptureFixture[str]) -> None:
    assert railmpc(["simulate", "--controller", "passive", "--duration", "12", "--skip", "5"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "RMS over t = 5 .. 12 s (first 5 s skipped)"
    assert railmpc(["compare", "--controllers", "passive", "--duration", "12", "--skip", "0"]) == 0
    assert "simulated RMS over t = 0 .. 12 s (nothing skipped)" in capsys.readouterr().out.splitlines()[0]


def test_the_table_of_analyse_says_what_it_skipped(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(1)

    def log(name: str, seconds: float) -> str:
        n = int(round(seconds / DT))
        return str(write_run(tmp_path / name, rng.normal(size=(n, N_MEASUREMENTS)), rng.normal(size=(n, 2)), DT))

    short, long = log("short.mcap", 3.0), log("long.mcap", 4.0)
    assert railmpc(["analyse", short, "--skip", "1"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "RMS over t = 1 .. 3 s (first 1 s skipped)"
    assert railmpc(["analyse", short, long, "--skip", "1"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "RMS from t = 1 s to the end of each run (first 1 s skipped)"
