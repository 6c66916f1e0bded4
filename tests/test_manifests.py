"""Each ROS package's manifests name exactly what its code imports.

The imports are read from the package's source with `ast` (module-level and inside functions, absolute
imports; the standard library and the package itself left out) and mapped to a dependency with DEPENDENCIES:

- package.xml: its <depend>/<exec_depend> entries are exactly the imports' keys (ROS package names, or
  rosdep keys for Python libraries), plus what the code imports by name at run time (BY_NAME);
- setup.py: install_requires is exactly "setuptools" plus the imports' Python distributions that do not
  come from ROS (what `pip` would install; the ROS packages come through package.xml).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("railmpc_msgs_py", "track_node", "sim_node", "controller_node", "recorder", "railmpc_bringup")

# import name -> (package.xml key, Python distribution on PyPI or None when it is a ROS package).
# rosdep keys: rosdistro's rosdep/python.yaml (python3-numpy, python3-scipy, python3-yaml, python3-matplotlib,
# python3-can); mcap and mcap-ros2-support have no Ubuntu package, so they get pip keys (`-pip`, rosdep's
# convention); railmpc_core is this repository's pure-Python core (installed by `make setup`).
DEPENDENCIES: dict[str, tuple[str, str | None]] = {
    "rclpy": ("rclpy", None),
    "rcl_interfaces": ("rcl_interfaces", None),
    "builtin_interfaces": ("builtin_interfaces", None),
    "std_msgs": ("std_msgs", None),
    "std_srvs": ("std_srvs", None),
    "sensor_msgs": ("sensor_msgs", None),
    "diagnostic_msgs": ("diagnostic_msgs", None),
    "rosgraph_msgs": ("rosgraph_msgs", None),
    "railmpc_msgs_py": ("railmpc_msgs_py", None),
    "track_node": ("track_node", None),
    "sim_node": ("sim_node", None),
    "controller_node": ("controller_node", None),
    "recorder": ("recorder", None),
    "railmpc_core": ("railmpc_core", "railmpc-core"),
    "numpy": ("python3-numpy", "numpy"),
    "scipy": ("python3-scipy", "scipy"),
    "yaml": ("python3-yaml", "pyyaml"),
    "matplotlib": ("python3-matplotlib", "matplotlib"),
    "can": ("python3-can", "python-can"),
    "cantools": ("python3-cantools", "cantools"),
    "mcap": ("python3-mcap-pip", "mcap"),
    "mcap_ros2": ("python3-mcap-ros2-support-pip", "mcap-ros2-support"),
}
# Imported by a name computed at run time (importlib), which `ast` cannot see.
BY_NAME = {
    # record_node.message_class of /diagnostics (diagnostic_msgs/msg/DiagnosticArray), recorded by default
    "recorder": {"diagnostic_msgs"},
}


def imported_names(package: str) -> dict[str, list[str]]:
    """Top-level names of the modules `package`'s code imports -> the files importing them."""
    found: dict[str, list[str]] = {}
    for path in sorted((ROOT / package / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in ("__future__", package):
                    found.setdefault(top, []).append(str(path.relative_to(ROOT)))
    return found


def install_requires(package: str) -> set[str]:
    """The literal install_requires list of `package`'s setup.py."""
    tree = ast.parse((ROOT / package / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            return set(ast.literal_eval(node.value))
    raise AssertionError(f"{package}/setup.py has no install_requires")


@pytest.mark.parametrize("package", PACKAGES)
def test_every_import_is_a_known_dependency(package: str) -> None:
    unknown = {name: files for name, files in imported_names(package).items() if name not in DEPENDENCIES}
    assert not unknown, f"{package} imports modules missing from DEPENDENCIES: {unknown}"


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_exactly_the_imports(package: str) -> None:
    imports = imported_names(package)
    wanted = {DEPENDENCIES[name][0] for name in imports if name in DEPENDENCIES} | BY_NAME.get(package, set())
    declared = {d.name for d in parse_package(str(ROOT / package / "package.xml")).exec_depends}
    assert not wanted - declared, f"{package}/package.xml lacks {sorted(wanted - declared)}"
    assert not declared - wanted, f"{package}/package.xml declares {sorted(declared - wanted)}, which nothing imports"


@pytest.mark.parametrize("package", PACKAGES)
def test_install_requires_names_the_python_distributions(package: str) -> None:
    imports = imported_names(package)
    wanted = {DEPENDENCIES[n][1] for n in imports if n in DEPENDENCIES and DEPENDENCIES[n][1]} | {"setuptools"}
    assert install_requires(package) == wanted
