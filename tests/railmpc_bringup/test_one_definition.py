"""Each constant is defined once and imported where it is used, and the orchestrator stays small enough to
read: `railmpc up` offers the core's controllers and the contract's modes, replay steps by the contract's
look-ahead and topics, every stamp is converted to nanoseconds by one function, and no function of up.py
or demo.py is longer than 80 lines. No DDS: nothing here starts a node."""

from __future__ import annotations

import argparse
import ast
import subprocess
import sys
from pathlib import Path
from types import ModuleType, SimpleNamespace

import pytest
from builtin_interfaces.msg import Time
from railmpc_core.controllers.factory import CONTROLLER_NAMES
from railmpc_core.graph import MODES, NS_PER_S, from_ns, to_ns
from railmpc_msgs_py.convert import ns_to_time, time_to_ns

from railmpc_bringup import demo, up
from railmpc_msgs_py import contract
from recorder import analyse, replay


def choices(option: str) -> object:
    parser = argparse.ArgumentParser()
    up.add_arguments(parser)
    (action,) = [a for a in parser._actions if option in a.option_strings]
    return action.choices


def test_up_offers_the_cores_controllers_and_the_contracts_modes() -> None:
    assert choices("--controller") is CONTROLLER_NAMES
    assert choices("--mode") is MODES is contract.MODES


def test_replay_uses_the_contracts_names_and_time_base() -> None:
    assert replay.NS_PER_S is NS_PER_S
    copies = {"DEFAULT_LOOKAHEAD", "DEFAULT_STEP_TOPIC", "DEFAULT_TRACK_TOPIC", "LOOKAHEAD", "STEP_TOPIC"}
    assert not copies & set(vars(replay)), "replay's defaults come from railmpc_msgs_py.contract"


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 1_500_000_001, 86_400 * NS_PER_S + 7])
def test_one_conversion_between_stamps_and_nanoseconds(ns: int) -> None:
    sec, nanosec = from_ns(ns)
    assert 0 <= nanosec < NS_PER_S and to_ns(sec, nanosec) == ns
    assert time_to_ns(ns_to_time(ns)) == ns and ns_to_time(ns) == Time(sec=sec, nanosec=nanosec)
    decoded = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec)))
    assert analyse.stamp_ns(decoded) == ns


def test_up_and_demo_import_no_ros() -> None:
    """The `railmpc` command line registers `up` and `demo` without rclpy; they import it when they run."""
    code = (
        "import sys\n"
        "import railmpc_bringup.up, railmpc_bringup.demo, railmpc_bringup.params_yaml\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'railmpc_msgs_py'))\n"
        "assert not bad, bad\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("module", [up, demo], ids=["up", "demo"])
def test_no_function_is_longer_than_80_lines(module: ModuleType) -> None:
    path = Path(str(module.__file__))
    tree = ast.parse(path.read_text())
    functions = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]
    long = {f.name: f.end_lineno - f.lineno + 1 for f in functions if f.end_lineno and f.end_lineno - f.lineno >= 80}
    assert not long, f"{path.name}: functions over 80 lines: {long}"
