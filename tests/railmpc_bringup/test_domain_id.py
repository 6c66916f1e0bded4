"""Which ROS_DOMAIN_ID `railmpc up` and `railmpc demo` run in: --domain-id, else an exported ROS_DOMAIN_ID,
else one picked from the process id; always within Fast DDS's 0-232. No DDS: nothing here starts a node."""

from __future__ import annotations

import argparse
import os
import subprocess
from pathlib import Path

import pytest
from railmpc_core.cli.main import main as railmpc
from railmpc_core.errors import ConfigError

from railmpc_bringup import demo, up
from tests.railmpc_bringup.graph import ROOT


def up_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="railmpc up")
    up.add_arguments(parser)
    return parser.parse_args(list(argv))


def demo_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="railmpc demo")
    demo.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_an_explicit_domain_id_wins_over_the_environment() -> None:
    assert up.select_domain_id(7, {"ROS_DOMAIN_ID": "9"}) == 7


def test_an_exported_domain_id_is_honoured() -> None:
    assert up.select_domain_id(None, {"ROS_DOMAIN_ID": "9"}) == 9
    assert up.select_domain_id(None, {"ROS_DOMAIN_ID": " 0 "}) == 0
    assert up.select_domain_id(None, {"ROS_DOMAIN_ID": "232"}) == 232


def test_without_either_the_domain_comes_from_the_process_id() -> None:
    """So that parallel runs do not cross-talk; an empty ROS_DOMAIN_ID counts as unset."""
    assert up.select_domain_id(None, {}) == 100 + os.getpid() % 100
    assert up.select_domain_id(None, {"ROS_DOMAIN_ID": ""}) == 100 + os.getpid() % 100


@pytest.mark.parametrize(
    ("value", "complaint"),
    [
        ("233", "ROS_DOMAIN_ID=233 (environment): outside [0, 232] (the Fast DDS limit)"),
        ("-1", "ROS_DOMAIN_ID=-1 (environment): outside [0, 232] (the Fast DDS limit)"),
        ("lab", "ROS_DOMAIN_ID='lab' (environment): not a whole number"),
    ],
)
def test_a_bad_exported_domain_id_is_refused_by_name(value: str, complaint: str) -> None:
    with pytest.raises(ConfigError) as refused:
        up.select_domain_id(None, {"ROS_DOMAIN_ID": value})
    assert str(refused.value) == complaint


@pytest.mark.parametrize("value", ["233", "-1", "x"])
def test_a_bad_domain_id_option_is_refused_in_one_line(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("up", "demo"):
        with pytest.raises(SystemExit) as done:
            railmpc([command, "--domain-id", value])
        assert done.value.code == 2
        (line,) = capsys.readouterr().err.splitlines()
        assert line.startswith(f"railmpc {command}: error: argument --domain-id: '{value}' ")


def test_up_refuses_a_bad_exported_domain_id_before_anything_starts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    assert up.main(["--run-dir", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err == (
        "railmpc up: error: ROS_DOMAIN_ID=300 (environment): outside [0, 232] (the Fast DDS limit)\n"
    )
    assert not (tmp_path / "run").exists()


def test_demo_refuses_a_bad_exported_domain_id_before_its_first_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    assert railmpc(["demo", "--out", str(tmp_path / "demo")]) == 2
    assert "ROS_DOMAIN_ID=300 (environment): outside [0, 232]" in capsys.readouterr().err
    assert not (tmp_path / "demo").exists()


def test_demo_runs_every_graph_in_its_domain() -> None:
    """`railmpc demo --domain-id N` runs each `railmpc up` with --domain-id N."""
    command = demo.up_command("mpc", demo_args("--domain-id", "9"), Path("/tmp/run"))
    assert up_args(*command).domain_id == 9
    assert up_args(*demo.up_command("mpc", demo_args(), Path("/tmp/run"))).domain_id is None


def test_make_demo_passes_DOMAIN_ID() -> None:  # noqa: N802 - the make variable's name
    def demo_command(*variables: str) -> str:
        done = subprocess.run(
            ["make", "-n", "demo", *variables], cwd=ROOT, capture_output=True, text=True, timeout=60, check=True
        )
        (line,) = [line for line in done.stdout.splitlines() if "railmpc demo" in line]
        return line

    assert demo_command("DOMAIN_ID=9").endswith(" --domain-id 9")
    assert "--domain-id" not in demo_command()
