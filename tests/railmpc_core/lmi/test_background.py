"""BackgroundLmiSolver: the loop call never waits for the SDP; results arrive from the child process."""

from __future__ import annotations

import numpy as np
from railmpc_core.lmi import LmiConfig, LmiMpcSolver
from railmpc_core.lmi.background import BackgroundLmiSolver

from .conftest import draw_states


def test_background_solver_serves_gains_without_waiting(model, w_variance, state_cov):
    cfg = LmiConfig(u_max=60e3, defl_max=0.06)
    x_cert = draw_states(state_cov, 1, seed=1, scale=0.3)[0]
    x_bind = draw_states(state_cov, 1, seed=5, scale=2.0)[0]
    reference = LmiMpcSolver(model, cfg, w_variance=w_variance).solve(x_bind)
    assert reference.path == "sdp"
    with BackgroundLmiSolver(model, cfg, w_variance=w_variance) as bg:
        g = bg.gain(x_cert)
        assert g.path == "certificate" and g.F is bg.local.oracle.F
        g = bg.gain(x_bind)  # hands the state to the child and returns without its answer: it did not wait
        assert g.path == "rest"
        np.testing.assert_array_equal(g.F, bg.rest_gain)
        # The loop keeps running while the child solves: each call answers at once with the safe gain until the
        # SDP result has arrived (no timing asserted here: latency is measured by bench/, not by tests).
        paths = [bg.gain(x_bind).path for _ in range(50)]
        assert set(paths) <= {"rest", "sdp-async"}
        assert paths == sorted(paths, key=lambda p: p != "rest")  # rest ... rest, then sdp-async only
        assert bg.wait_idle(20.0)
        g = bg.gain(x_bind)
        assert g.path == "sdp-async" and g.age >= 1
        np.testing.assert_allclose(g.F, reference.F, rtol=1e-6, atol=1e-6 * np.abs(reference.F).max())
