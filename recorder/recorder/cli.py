"""`railmpc analyse` and `railmpc replay`, registered through the entry-point group `railmpc.cli_commands`.

Each `register_*` adds one subparser whose default `func(args) -> int` runs the command. The modules
doing the work are imported only when the command runs, so `railmpc --help` stays fast and
`railmpc analyse` never imports ROS; `replay` is registered with `needs_ros=True` (railmpc_core.cli.common):
without rclpy it is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
from typing import Any


def register_analyse(subparsers: Any) -> None:
    from recorder.analyse import add_arguments

    parser = subparsers.add_parser(
        "analyse",
        help="RMS table (and figures) of recorded runs (.mcap)",
        description="RMS of body accelerations (%%g), secondary deflections (mm) and actuator forces (kN) "
        "of one or more recorded runs, with 95 %% confidence intervals (batch means); needs no ROS.",
    )
    add_arguments(parser)
    parser.set_defaults(func=_run_analyse)


def _run_analyse(args: argparse.Namespace) -> int:
    from recorder.analyse import run_command

    return run_command(args)


def register_replay(subparsers: Any) -> None:
    from recorder.replay import add_arguments

    parser = subparsers.add_parser(
        "replay",
        help="re-publish a recorded run's topics (original timing, a rate factor, or lock-step)",
        description="Re-publish the messages of a recorded run (.mcap) with their original timing.",
        needs_ros=True,
    )
    add_arguments(parser)
    parser.set_defaults(func=_run_replay)


def _run_replay(args: argparse.Namespace) -> int:
    from recorder.replay import run_command

    return run_command(args)
