"""The controller node's parameters reach the controller they configure (controller_node.params)."""

from __future__ import annotations

from controller_node.params import PARAMS, build_controller
from railmpc_core.controllers.mpc_realtime import RealtimeMpcController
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
