"""The installed layout `ros2 run` resolves, the package manifests, and the shipped parameter file."""

from __future__ import annotations

import os
import warnings

import pytest
import yaml
from catkin_pkg.package import parse_package

from tests.railmpc_bringup.graph import PARAMS_YAML, ROOT, WS

EXECUTABLES = {
    "railmpc_msgs_py": [],
    "track_node": ["track"],
    "sim_node": ["sim"],
    "controller_node": ["controller", "can_actuator_sim"],
    "railmpc_bringup": ["up"],
}


@pytest.mark.parametrize("package", sorted(EXECUTABLES))
def test_manifest_parses_without_warnings(package: str) -> None:
    found: list[str] = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pkg = parse_package(str(ROOT / package / "package.xml"), warnings=found)
    assert found == []
    assert pkg.name == package and pkg.package_format == 3
    assert pkg.get_build_type() == "ament_python"
    assert (ROOT / package / "resource" / package).is_file()
    assert (WS / "src" / package).resolve() == (ROOT / package).resolve()


@pytest.mark.parametrize("package", sorted(EXECUTABLES))
def test_installed_layout(package: str) -> None:
    prefix = WS / "install" / package
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).is_file()
    assert (prefix / "share" / package / "package.xml").is_file()
    for exe in EXECUTABLES[package]:
        path = prefix / "lib" / package / exe
        assert path.is_file() and os.access(path, os.X_OK), f"{path} is not an executable"


def test_ament_index_finds_the_packages() -> None:
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefixes = [str(WS / "install" / p) for p in EXECUTABLES]
    old = os.environ.get("AMENT_PREFIX_PATH", "")
    os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join(prefixes + [old])
    try:
        for package in EXECUTABLES:
            assert get_package_prefix(package) == str(WS / "install" / package)
            assert get_package_share_directory(package).endswith(f"share/{package}")
    finally:
        os.environ["AMENT_PREFIX_PATH"] = old


def test_parameter_file_matches_the_declared_parameters() -> None:
    from railmpc_bringup.params_yaml import node_specs, render

    data = yaml.safe_load(PARAMS_YAML.read_text())
    for node, specs in node_specs():
        shipped = data[node]["ros__parameters"]
        declared = {s.name: s.default for s in specs}
        assert set(shipped) == set(declared), f"{node}: {set(shipped) ^ set(declared)}"
        for name, value in shipped.items():
            assert value == declared[name] and type(value) is type(declared[name]), (node, name, value)
            spec = next(s for s in specs if s.name == name)
            assert spec.description and spec.check(value, "test") is None
    assert PARAMS_YAML.read_text() == render(), "regenerate: python -m railmpc_bringup.params_yaml"


def test_drivers_are_registered_entry_points() -> None:
    from controller_node.drivers.base import available_drivers, load_driver

    assert {"topic", "null", "can"} <= set(available_drivers())
    assert load_driver("null").name == "null"
    with pytest.raises(Exception, match="no actuator driver 'nope'"):
        load_driver("nope")


def test_up_is_a_railmpc_subcommand() -> None:
    from importlib.metadata import entry_points

    names = {e.name: e.value for e in entry_points(group="railmpc.cli_commands")}
    assert names.get("up") == "railmpc_bringup.up:register"
