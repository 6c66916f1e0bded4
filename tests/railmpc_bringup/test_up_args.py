"""How `railmpc up` turns its options into each node's --ros-args (railmpc_bringup.up.node_args), and which
options it refuses before anything starts. No DDS: nothing here starts a node."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from railmpc_bringup.params_yaml import check_params_file, spec_table
from railmpc_bringup.up import add_arguments, main, node_args
from railmpc_core.errors import ConfigError

from tests.railmpc_bringup.graph import PARAMS_YAML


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


def test_each_param_takes_the_type_its_node_declares() -> None:
    """A float parameter gets a float from "60000" (the example of `up --help`) or "1e-8", an integer one an
    integer, a boolean one true/false, and a text one the text as it is: cpu_affinity=1 is the CPU list "1"."""
    args = parse(
        "--param", "controller:mpc_u_max=60000", "--param", "controller:mpc_r1=1e-8", "--param", "track:seed=3",
        "--param", "sim:publish_suspension=False", "--param", "sim:cpu_affinity=1",
    )  # fmt: skip
    assert ros_params(args, "controller")["mpc_u_max"] == "60000.0"
    assert ros_params(args, "controller")["mpc_r1"] == "1e-08"
    assert ros_params(args, "track")["seed"] == "3"
    assert ros_params(args, "sim")["publish_suspension"] == "false"
    assert ros_params(args, "sim")["cpu_affinity"] == "'1'"
    assert "mpc_u_max" not in ros_params(args, "sim"), "a parameter goes to its own node only"


@pytest.mark.parametrize(
    ("item", "complaint"),
    [
        ("controller:max_forc=1000.0", "node 'controller' has no parameter 'max_forc' (did you mean 'max_force'?)"),
        ("track:mode=lockstep", "node 'track' has no parameter 'mode'"),
        ("controller:mpc_u_max=fast", "parameter 'mpc_u_max' takes a number, not 'fast'"),
        ("track:seed=1.5", "parameter 'seed' takes a whole number, not '1.5'"),
        ("sim:publish_suspension=yes", "parameter 'publish_suspension' takes true or false, not 'yes'"),
        ("controller:mpc_u_max=-5", "parameter 'mpc_u_max' = -5.0 is outside [0.0, 10000000.0]"),
        ("controller:max_force=inf", "parameter 'max_force' = inf is not finite"),
        ("sim:mode=fast", "parameter 'mode' = 'fast' is not one of: lockstep, realtime"),
    ],
)
def test_a_bad_param_is_refused_in_one_line_before_anything_starts(
    item: str, complaint: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Unknown names, values that do not convert, and values the parameter's own check refuses: exit status 2,
    one line naming the node, the name and the value, and no run directory (so no node) made."""
    run_dir = tmp_path / "run"
    assert main(["--param", item, "--run-dir", str(run_dir)]) == 2
    assert capsys.readouterr().err == f"railmpc up: error: --param {item}: {complaint}\n"
    assert not run_dir.exists()


def test_a_ros_params_file_may_set_only_what_the_nodes_declare(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A name under a railmpc node's ros__parameters that the node does not declare is refused in one line (a
    node would ignore it); other nodes' sections, `/**` names some node declares, rclpy's own use_sim_time
    and qos_overrides are accepted, and so is the shipped file."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  ros__parameters:\n    max_forc: 1000.0\n")
    run_dir = tmp_path / "run"
    assert main(["--ros-params", str(bad), "--run-dir", str(run_dir)]) == 2
    expected = f"--ros-params {bad}: node 'controller' has no parameter 'max_forc' (did you mean 'max_force'?)"
    assert capsys.readouterr().err == f"railmpc up: error: {expected}\n"
    assert not run_dir.exists()
    good = tmp_path / "good.yaml"
    good.write_text(
        "/**:\n  ros__parameters:\n    use_sim_time: false\n    seed: 3\n"
        "someone_else:\n  ros__parameters:\n    anything: 1\n"
        "controller:\n  ros__parameters:\n    mpc_u_max: 60000.0\n"
        "    qos_overrides:\n      /railmpc/actuator:\n        publisher:\n          depth: 1\n"
    )
    table = spec_table()
    check_params_file(good, table)
    check_params_file(PARAMS_YAML, table)
    (tmp_path / "star.yaml").write_text("/**:\n  ros__parameters:\n    sed: 3\n")
    with pytest.raises(ConfigError, match="no railmpc node has a parameter 'sed' \\(did you mean 'seed'\\?\\)"):
        check_params_file(tmp_path / "star.yaml", table)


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
