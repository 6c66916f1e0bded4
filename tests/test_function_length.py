"""No function of the product is longer than MAX_LINES lines (from its `def` to its last line, docstring,
comments and blank lines included): a longer one is split into named steps.

The product: every .py file of this tree outside tests/, hidden folders (.venv, .git, caches) and the colcon
output (ros2_ws/build, ros2_ws/install, ros2_ws/log).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 80
EXCLUDED = (ROOT / "tests", ROOT / "ros2_ws" / "build", ROOT / "ros2_ws" / "install", ROOT / "ros2_ws" / "log")


def product_files() -> list[Path]:
    return sorted(
        path
        for path in ROOT.rglob("*.py")
        if not any(part.startswith(".") for part in path.relative_to(ROOT).parts)
        and not any(path.is_relative_to(folder) for folder in EXCLUDED)
    )


def long_functions(path: Path) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            assert node.end_lineno is not None
            lines = node.end_lineno - node.lineno + 1
            if lines > MAX_LINES:
                out.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines} lines)")
    return out


def test_the_walk_sees_the_product() -> None:
    names = {str(p.relative_to(ROOT)) for p in product_files()}
    assert "railmpc_core/railmpc_core/lmi/ipm.py" in names and "bench/bench_graph.py" in names
    assert not any(n.startswith(("tests/", ".venv/", "ros2_ws/install/")) for n in names)


def test_no_function_is_longer_than_80_lines() -> None:
    offenders = [entry for path in product_files() for entry in long_functions(path)]
    assert not offenders, f"functions over {MAX_LINES} lines: " + "; ".join(offenders)
