"""The controller node's parameters reach the controller they configure (controller_node.params)."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from controller_node.params import PARAMS, build_controller
from railmpc_core.controllers.mpc_realtime import RealtimeMpcController
from railmpc_core.errors import ConfigError
from railmpc_core.params import load_params


def realtime_mpc_params(**values: object) -> dict[str, object]:
    p = {spec.name: spec.default for spec in PARAMS}
    p.update({"controller": "mpc", "mode": "realtime", "mpc_u_max": 60e3, "mpc_defl_max": 0.06, **values})
    return p


def test_the_solver_budget_and_the_prediction_horizon_reach_the_real_time_mpc() -> None:
    ctrl = build_controller(load_params(), realtime_mpc_params(mpc_solver_budget=2, mpc_max_gain_age=1,
                                                                mpc_prediction_horizon=3))
    try:
        assert isinstance(ctrl, RealtimeMpcController)
        assert ctrl.background is not None and ctrl.background.budget == 2
        assert ctrl.max_gain_age == 1 and ctrl.prediction_horizon == 3
    finally:
        ctrl.close()


@pytest.fixture
def fifo_solver() -> Iterator[tuple[RealtimeMpcController, int]]:
    """The real-time MPC with its solver process asked for SCHED_FIFO 10 below a loop at 20: (it, the child's pid);
    skipped where the OS refuses SCHED_FIFO (reported as -1)."""
    ctrl = build_controller(load_params(), realtime_mpc_params(mpc_solver_budget=1, mpc_solver_priority=10,
                                                                realtime_priority=20))
    try:
        assert isinstance(ctrl, RealtimeMpcController) and ctrl.background is not None
        if ctrl.solver_priority == -1:
            pytest.skip("SCHED_FIFO is not permitted here (no CAP_SYS_NICE or rtprio limit): reported as -1")
        yield ctrl, ctrl.background._proc.pid  # type: ignore[attr-defined]
    finally:
        ctrl.close()


def test_the_solver_process_runs_at_the_fifo_priority_asked_below_the_loop(
    fifo_solver: tuple[RealtimeMpcController, int],
) -> None:
    ctrl, pid = fifo_solver
    assert ctrl.solver_priority == 10
    assert os.sched_getscheduler(pid) == os.SCHED_FIFO and os.sched_getparam(pid).sched_priority == 10


@pytest.mark.parametrize(("solver", "loop"), [(20, 20), (30, 20), (5, 0)])
def test_a_solver_priority_not_below_the_loop_s_is_refused_naming_both(solver: int, loop: int) -> None:
    with pytest.raises(ConfigError, match=rf"mpc_solver_priority = {solver} must be below realtime_priority = {loop}"):
        build_controller(load_params(), realtime_mpc_params(mpc_solver_priority=solver, realtime_priority=loop))


def test_a_fifo_solver_process_goes_back_to_normal_scheduling_when_the_loop_is_not_fifo(
    fifo_solver: tuple[RealtimeMpcController, int],
) -> None:
    """What the node does when its own SCHED_FIFO is refused (ControllerNode.keep_solver_below_the_loop)."""
    ctrl, pid = fifo_solver
    ctrl.solver_normal_scheduling()
    assert ctrl.solver_priority == 0 and os.sched_getscheduler(pid) == os.SCHED_OTHER


def test_the_solver_priority_check_applies_only_where_a_solver_process_runs() -> None:
    ctrl = build_controller(load_params(), realtime_mpc_params(mode="lockstep", controller="skyhook",
                                                                mpc_solver_priority=10, realtime_priority=0))
    assert ctrl.name.startswith("skyhook"), ctrl.name  # built, not refused
