"""`railmpc` where ROS 2 is not installed: the analysis and design commands run and give the same answers;
the commands that run the ROS graph say, in one line on stderr with exit status 2, what is missing.

"No ROS" is made in a child process by a `sitecustomize` (on PYTHONPATH) whose meta-path finder refuses
every ROS 2 Python package, as an interpreter without them would (ModuleNotFoundError).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from railmpc_core.cli.main import main
from railmpc_core.measurement import N_MEASUREMENTS
from railmpc_core.report import GRAVITY

from tests.recorder.synthetic import write_run

RAILMPC = str(Path(sys.executable).parent / "railmpc")
ROS_PACKAGES = (
    "rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "std_srvs", "sensor_msgs", "diagnostic_msgs",
    "rosgraph_msgs", "rosidl_runtime_py", "rosidl_parser", "rpyutils", "ament_index_python", "launch", "launch_ros",
)  # fmt: skip
BLOCKER = f"""\
import sys


class NoRos:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {ROS_PACKAGES!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None


sys.meta_path.insert(0, NoRos())
"""
ROS_COMMANDS = ("up", "demo", "replay")
DT = 1e-3  # s, the sample time of the log


@pytest.fixture(scope="module")
def no_ros(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The environment of a child process in which no ROS 2 package can be imported."""
    folder = tmp_path_factory.mktemp("no_ros")
    (folder / "sitecustomize.py").write_text(BLOCKER)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(folder), *filter(None, [env.get("PYTHONPATH")])])
    return env


def run(env: dict[str, str], *argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([RAILMPC, *argv], env=env, capture_output=True, text=True, timeout=120)


def test_the_child_really_has_no_ros(no_ros: dict[str, str]) -> None:
    done = subprocess.run([sys.executable, "-c", "import rclpy"], env=no_ros, capture_output=True, text=True)
    assert done.returncode == 1 and "No module named 'rclpy'" in done.stderr


def test_help_lists_every_command(no_ros: dict[str, str]) -> None:
    done = run(no_ros, "--help")
    assert done.returncode == 0 and done.stderr == ""
    for name in ("predict", "simulate", "compare", "gain", "paper", "bench", "analyse", *ROS_COMMANDS):
        assert f"    {name} " in done.stdout


def test_predict_gives_the_same_numbers(no_ros: dict[str, str], capsys: pytest.CaptureFixture[str]) -> None:
    # Reference: the same command in this process, where ROS 2 is installed (equal to rounding: the
    # Lyapunov solve's BLAS may sum in another order in another process).
    assert main(["predict", "--json"]) == 0
    expected = json.loads(capsys.readouterr().out)
    done = run(no_ros, "predict", "--json")
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)
    assert got.keys() == expected.keys() and got["controller"] == expected["controller"] == "passive"
    for group in ("acc_pctg", "defl_mm", "force_kN"):
        assert got[group] == pytest.approx(expected[group], rel=1e-9, abs=1e-12), group


def test_analyse_reads_a_log(no_ros: dict[str, str], tmp_path: Path) -> None:
    # Reference: the RMS of A sin(2 pi f t) sampled over a whole number of periods is exactly A / sqrt(2);
    # of a constant c it is |c|. 6 s at 1 kHz, the first 1 s skipped: 10 periods at 2 Hz remain.
    t = np.arange(6000) * DT
    m = np.zeros((t.size, N_MEASUREMENTS))
    m[:, 10] = 0.5 * np.sin(2 * np.pi * 2.0 * t)  # centre body acceleration, m/s^2
    m[:, 13], m[:, 14] = 0.010, -0.005  # secondary deflections, m
    u = np.full((t.size, 2), 1000.0)  # actuator forces, N
    path = write_run(tmp_path / "run.mcap", m, u, DT)
    done = run(no_ros, "analyse", str(path), "--skip", "1", "--json")
    assert done.returncode == 0, done.stderr
    (result,) = json.loads(done.stdout)["runs"]
    assert result["acc_pctg"]["centre"] == pytest.approx(100 * 0.5 / np.sqrt(2) / GRAVITY, rel=1e-9)
    assert result["defl_mm"] == pytest.approx({"leading": 10.0, "trailing": 5.0}, rel=1e-9)
    assert result["force_kN"] == pytest.approx({"leading": 1.0, "trailing": 1.0}, rel=1e-9)


@pytest.mark.parametrize("argv", [[c, "--help"] for c in ROS_COMMANDS] + [["up"], ["replay", "run.mcap"]])
def test_ros_commands_say_what_is_missing(no_ros: dict[str, str], argv: list[str]) -> None:
    done = run(no_ros, *argv)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith(f"railmpc {argv[0]}: error: needs ROS 2, but rclpy cannot be imported")
    assert "make setup" in done.stderr
