"""How `railmpc up` turns its options into each node's --ros-args (railmpc_bringup.up.node_args)."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from railmpc_bringup.up import add_arguments, node_args


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="railmpc up")
    add_arguments(parser)
    return parser.parse_args(list(argv))


def ros_params(args: argparse.Namespace, node: str) -> dict[str, str]:
    out = node_args(args, node, Path("/tmp/run"), Path("/tmp/params.yaml"))
    return dict(out[i + 1].split(":=", 1) for i, a in enumerate(out) if a == "-p")


def test_the_sim_and_the_controller_ask_for_fast_cpu_wake_up() -> None:
    args = parse("--mode", "realtime", "--realtime-priority", "20")
    for node in ("sim", "controller"):
        assert ros_params(args, node)["cpu_latency_us"] == "0"
        assert ros_params(args, node)["realtime_priority"] == "20"
    assert "cpu_latency_us" not in ros_params(args, "track")
    assert ros_params(parse("--mode", "realtime", "--cpu-latency-us", "-1"), "sim")["cpu_latency_us"] == "-1"
    assert ros_params(parse("--mode", "lockstep"), "sim")["cpu_latency_us"] == "0", "lock-step runs faster with it"
    assert "realtime_priority" not in ros_params(parse("--mode", "lockstep"), "sim"), "no FIFO in lock-step"


def test_a_text_parameter_stays_text() -> None:
    """cpu_affinity=1 is the CPU list "1" (a string parameter), not the integer 1 the node would refuse."""
    args = parse("--mode", "realtime", "--param", "sim:cpu_affinity=1", "--param", "controller:mpc_u_max=60000")
    assert ros_params(args, "sim")["cpu_affinity"] == "'1'"
    assert ros_params(args, "controller")["mpc_u_max"] == "60000"


@pytest.mark.parametrize(
    ("option", "value", "complaint"),
    [
        ("--cpu-latency-us", "2000000", "'2000000' is outside [-1, 1000000]"),
        ("--cpu-latency-us", "fast", "'fast' is not a whole number"),
        ("--realtime-priority", "100", "'100' is outside [0, 99]"),
    ],
)
def test_out_of_range_options_are_refused_by_name(
    option: str, value: str, complaint: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as done:
        parse(option, value)
    assert done.value.code == 2
    assert f"argument {option}: {complaint}" in capsys.readouterr().err
