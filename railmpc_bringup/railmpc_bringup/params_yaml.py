"""Write ros2_ws/params/railmpc.yaml from the parameters the nodes declare (one source of truth).

python -m railmpc_bringup.params_yaml [OUT]      # default: this tree's ros2_ws/params/railmpc.yaml
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from railmpc_msgs_py.params import ParamSpec, Value

HEADER = """\
# railmpc node parameters (ros__parameters), read by every way of starting the graph:
#   ros2 run <pkg> <exe> --ros-args --params-file ros2_ws/params/railmpc.yaml   (ROS 2 install)
#   ros2 launch ros2_ws/launch/railmpc.launch.py                              (ROS 2 install)
#   railmpc up ...                  (this machine; it overrides mode/duration/seed/controller/... per run)
# Generated from the nodes' declarations by `python -m railmpc_bringup.params_yaml`; a test checks that
# they match. SI units. read-only = fixed at start; the others may be changed at run time within their
# ranges (ros2 param set); a change out of range is refused with a reason and the old value kept.
"""


def node_specs() -> list[tuple[str, Sequence[ParamSpec]]]:
    from controller_node.drivers.can import PARAMS as CAN
    from controller_node.params import PARAMS as CONTROLLER
    from sim_node.params import PARAMS as SIM
    from track_node.params import PARAMS as TRACK

    return [("track", TRACK), ("sim", SIM), ("controller", tuple(CONTROLLER) + tuple(CAN))]


def _fmt(v: Value) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    text = repr(v)
    if isinstance(v, float) and "e" in text and "." not in text:  # YAML 1.1 reads 1e-08 as a string
        text = text.replace("e", ".0e")
    return text


def render() -> str:
    lines = [HEADER]
    for node, specs in node_specs():
        lines += [f"{node}:", "  ros__parameters:"]
        for s in specs:
            rng = f" [{s.low}, {s.high}]" if s.low is not None else ""
            ro = " read-only." if s.read_only else ""
            lines.append(f"    {s.name}: {_fmt(s.default)}  # {s.description}{rng}.{ro}")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m railmpc_bringup.params_yaml", description=__doc__.splitlines()[0])
    default = Path(__file__).resolve().parents[2] / "ros2_ws" / "params" / "railmpc.yaml"
    parser.add_argument("out", nargs="?", type=Path, default=default, help="where to write (default: %(default)s)")
    out: Path = parser.parse_args(argv).out
    out.write_text(render())
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
