"""Docker cannot run here: check that docker/ and the launch file agree with the workspace they package."""

import ast
import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
INSTALL = ROOT / "ros2_ws" / "install"
APT_PROVIDED = re.compile(r"^(ros-|colcon-|catkin-pkg|empy|lark-parser)")


def pins(path: Path) -> dict[str, str]:
    lines = [line.strip() for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    return dict(line.split("==", 1) for line in lines)


def ros_run_targets() -> list[tuple[str, str, list[str]]]:
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    targets = []
    for name, service in compose["services"].items():
        command = service["command"]
        assert command[:2] == ["ros2", "run"], name
        targets.append((command[2], command[3], command[4:]))
    return targets


def test_every_compose_service_runs_a_built_executable():
    targets = ros_run_targets()
    assert {pkg for pkg, _, _ in targets} >= {"track_node", "sim_node", "controller_node", "recorder"}
    for pkg, exe, _ in targets:
        assert (ROOT / pkg / "package.xml").is_file(), pkg
        assert (ROOT / "ros2_ws" / "src" / pkg).resolve() == (ROOT / pkg).resolve(), pkg
        executable = INSTALL / pkg / "lib" / pkg / exe
        assert executable.is_file() and executable.stat().st_mode & 0o111, executable


def test_compose_parameter_file_is_the_shipped_one():
    for _, _, rest in ros_run_targets():
        path = rest[rest.index("--params-file") + 1]
        assert path.startswith("/railmpc/")  # the Dockerfile's WORKDIR holds the repository
        assert (ROOT / path.removeprefix("/railmpc/")).is_file(), path


def test_dockerfile_pip_pins_are_the_lock_without_apt_provided_packages():
    lock, docker = pins(ROOT / "requirements.lock"), pins(ROOT / "docker" / "requirements.txt")
    assert docker == {name: version for name, version in lock.items() if not APT_PROVIDED.match(name)}
    assert "docker/requirements.txt" in (ROOT / "docker" / "Dockerfile").read_text()


def test_dockerfile_installs_every_workspace_package():
    dockerfile = (ROOT / "docker" / "Dockerfile").read_text()
    listed = set(re.search(r"for pkg in ([\w ]+); do", dockerfile).group(1).split())
    workspace = {p.name for p in (ROOT / "ros2_ws" / "src").iterdir()}
    assert listed == workspace
    assert dockerfile.startswith("#") and "FROM ros:jazzy-ros-base" in dockerfile


def test_launch_file_starts_built_executables_with_the_shipped_parameters():
    source = (ROOT / "ros2_ws" / "launch" / "railmpc.launch.py").read_text()
    tree = ast.parse(source)
    nodes = next(
        ast.literal_eval(node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES"
    )
    assert {pkg for pkg, _ in nodes} == {pkg for pkg, _, _ in ros_run_targets()}
    for pkg, exe in nodes:
        assert (INSTALL / pkg / "lib" / pkg / exe).is_file(), (pkg, exe)
    assert '"params" / "railmpc.yaml"' in source
