"""The controller node's parameters reach the controller they configure (controller_node.params)."""

from __future__ import annotations

import os

import pytest
from controller_node.params import PARAMS, build_controller
from railmpc_core.controllers.mpc_realtime import RealtimeMpcController
from railmpc_core.errors import ConfigError
from railmpc_core.params import load_params


def test_the_solver_budget_and_the_prediction_horizon_reach_the_real_time_mpc() -> None:
    p = {spec.name: spec.default for spec in PARAMS}
    p.update(controller="mpc", mode="realtime", mpc_u_max=60e3, mpc_defl_max=0.06, mpc_solver_budget=2,
             mpc_max_gain_age=1, mpc_prediction_horizon=3)
    ctrl = build_controller(load_params(), p)
    try:
        assert isinstance(ctrl, RealtimeMpcController)
        assert ctrl.background is not None and ctrl.background.budget == 2
        assert ctrl.max_gain_age == 1 and ctrl.prediction_horizon == 3
    finally:
        ctrl.close()


def realtime_mpc_params(**values: object) -> dict[str, object]:
    p = {spec.name: spec.default for spec in PARAMS}
    p.update({"controller": "mpc", "mode": "realtime", "mpc_u_max": 60e3, "mpc_defl_max": 0.06, **values})
    return p


def test_the_solver_process_runs_at_the_fifo_priority_asked_below_the_loop() -> None:
    ctrl = build_controller(load_params(), realtime_mpc_params(mpc_solver_budget=1, mpc_solver_priority=10,
                                                                realtime_priority=20))
    try:
        assert isinstance(ctrl, RealtimeMpcController) and ctrl.background is not None
        pid = ctrl.background._proc.pid  # type: ignore[attr-defined]
        if ctrl.solver_priority == -1:
            pytest.skip("SCHED_FIFO is not permitted here (no CAP_SYS_NICE or rtprio limit): reported as -1")
        assert ctrl.solver_priority == 10
        assert os.sched_getscheduler(pid) == os.SCHED_FIFO and os.sched_getparam(pid).sched_priority == 10
    finally:
        ctrl.close()


@pytest.mark.parametrize(("solver", "loop"), [(20, 20), (30, 20), (5, 0)])
def test_a_solver_priority_not_below_the_loop_s_is_refused_naming_both(solver: int, loop: int) -> None:
    with pytest.raises(ConfigError, match=rf"mpc_solver_priority = {solver} must be below realtime_priority = {loop}"):
        build_controller(load_params(), realtime_mpc_params(mpc_solver_priority=solver, realtime_priority=loop))


def test_a_fifo_solver_process_goes_back_to_normal_scheduling_when_the_loop_is_not_fifo() -> None:
    """What the node does when its own SCHED_FIFO is refused (ControllerNode.keep_solver_below_the_loop)."""
    ctrl = build_controller(load_params(), realtime_mpc_params(mpc_solver_budget=1, mpc_solver_priority=10,
                                                                realtime_priority=20))
    try:
        assert isinstance(ctrl, RealtimeMpcController) and ctrl.background is not None
        if ctrl.solver_priority == -1:
            pytest.skip("SCHED_FIFO is not permitted here (no CAP_SYS_NICE or rtprio limit): reported as -1")
        ctrl.solver_normal_scheduling()
        pid = ctrl.background._proc.pid  # type: ignore[attr-defined]
        assert ctrl.solver_priority == 0 and os.sched_getscheduler(pid) == os.SCHED_OTHER
    finally:
        ctrl.close()


def test_the_solver_priority_check_applies_only_where_a_solver_process_runs() -> None:
    ctrl = build_controller(load_params(), realtime_mpc_params(mode="lockstep", controller="skyhook",
                                                                mpc_solver_priority=10, realtime_priority=0))
    assert ctrl.name.startswith("skyhook"), ctrl.name  # built, not refused
