"""BackgroundLmiSolver: the loop's calls never wait for the SDP; results arrive from the child process."""

from __future__ import annotations

import numpy as np
import pytest
from railmpc_core.errors import ConfigError
from railmpc_core.lmi.background import SOLVE_TIMES_KEPT, BackgroundLmiSolver, OfferSolver
from railmpc_core.lmi.config import LmiConfig
from railmpc_core.lmi.solver import LmiMpcSolver

from .conftest import draw_states


def test_background_solver_serves_gains_without_waiting(model, w_variance, state_cov):
    cfg = LmiConfig(u_max=60e3, defl_max=0.06)
    x_bind = draw_states(state_cov, 1, seed=5, scale=2.0)[0]
    reference = LmiMpcSolver(model, cfg, w_variance=w_variance).solve(x_bind)
    assert reference.path in ("sdp", "tracked")
    with BackgroundLmiSolver(model, cfg, w_variance) as bg:
        bg.offer(7, x_bind)  # hands the state to the child and returns without its answer
        assert bg.received() == []
        # while the child solves, further offers are dropped (it is busy) and nothing blocks (no timing
        # asserted here: latency is measured by bench/, not by tests)
        for k in range(8, 58):
            bg.offer(k, x_bind)
        assert bg.wait_idle(20.0)
        got = bg.received()
        assert len(got) == 1 and got[0].k == 7, "the gain is tagged with the sample whose state it solved"
        solved = got[0]
        assert bg.received() == [], "each gain is handed over once"
        np.testing.assert_allclose(solved.F, reference.F, rtol=1e-6, atol=1e-6 * np.abs(reference.F).max())
        assert len(bg.solve_ms) == 1 and bg.solve_ms.maxlen == SOLVE_TIMES_KEPT


def test_with_a_budget_the_solver_process_returns_certified_iterates_of_consecutive_states(model, w_variance,
                                                                                          binding_trajectory):
    """budget = 1: one IPM iteration per offered state from the last state's iterate; what comes back is certified
    at its own state (CertifiedGain: x'Px + gamma^2 wbar^2 <= cap), and its alpha^2 there is at least the
    optimum. The child prepares the next offer's first iteration after each answer: its gains are those of the
    same iterations run without that (an OfferSolver in this process, never prepared)."""
    cfg = LmiConfig(u_max=60e3, defl_max=0.06)
    cold = LmiMpcSolver(model, LmiConfig(u_max=60e3, defl_max=0.06, use_tracking=False), w_variance=w_variance)
    with BackgroundLmiSolver(model, cfg, w_variance, budget=1) as bg:
        got = []
        for k, x in enumerate(binding_trajectory[:20]):
            bg.offer(k, x)
            assert bg.wait_idle(20.0)
            got += bg.received()
    assert len(got) >= 6  # 9 of these 20 (the first from the fixed start)
    inline = OfferSolver(model, cfg, w_variance, budget=1)
    unprepared = {k: inline.solve(k, x)[0] for k, x in enumerate(binding_trajectory[:20])}
    for g in got:
        same = unprepared[g.k]
        assert same is not None and np.array_equal(g.F, same.F) and g.cap == same.cap
    for g in got:
        x = binding_trajectory[g.k]
        alpha2 = float(x @ g.P @ x) + cold.g2w2
        assert alpha2 <= g.cap * (1 + 1e-9)
        assert alpha2 >= cold.solve(x).alpha2 * (1 - 1e-6)  # not below the optimum (a full SDP from the start)


def test_a_negative_solver_budget_is_refused_in_one_line(model, w_variance):
    with pytest.raises(ConfigError, match=r"solver budget = -1 must be 0"):
        OfferSolver(model, LmiConfig(u_max=60e3, defl_max=0.06), w_variance, budget=-1)


def test_a_solver_budget_without_the_ipm_backend_is_refused(model, w_variance):
    with pytest.raises(ConfigError, match=r"solver budget = 1: IPM iterations need the ipm backend, not 'cvxpy'"):
        OfferSolver(model, LmiConfig(u_max=60e3, defl_max=0.06, backend="cvxpy"), w_variance, budget=1)


def test_an_answer_crosses_the_pipe_as_raw_floats_and_comes_back_the_same_gain() -> None:
    """The child's answer record (_gain_record) read back (_read_gain): F, P, cap and k bit for bit; an
    answer without a gain stays without one."""
    from railmpc_core.lmi.background import _gain_record, _read_gain, _state_record
    from railmpc_core.lmi.certified import CertifiedGain

    rng = np.random.default_rng(0)
    gain = CertifiedGain(rng.standard_normal((2, 10)), rng.standard_normal((10, 10)), 123.5, 42)
    k, back, ms = _read_gain(_gain_record(42, gain, 0.75), 2, 10)
    assert (k, ms) == (42, 0.75) and back is not None and (back.k, back.cap) == (42, 123.5)
    np.testing.assert_array_equal(back.F, gain.F)
    np.testing.assert_array_equal(back.P, gain.P)
    assert _read_gain(_gain_record(7, None, 1.5), 2, 10) == (7, None, 1.5)
    x = rng.standard_normal(10)
    assert np.array_equal(np.frombuffer(_state_record(9, x)), np.concatenate([[9.0], x]))


def test_a_dead_child_leaves_the_loop_running_without_its_gains(model, w_variance, state_cov) -> None:
    """SIGKILL of the child: the next calls neither raise nor wait; `failed` says so, offers are dropped (busy)
    and nothing more is received."""
    import os
    import signal

    x = draw_states(state_cov, 1, seed=5, scale=2.0)[0]
    with BackgroundLmiSolver(model, LmiConfig(u_max=60e3, defl_max=0.06), w_variance, budget=1) as bg:
        assert not bg.failed
        os.kill(bg._proc.pid, signal.SIGKILL)
        bg._proc.join(10.0)
        for k in range(3):
            bg.offer(k, x)
            assert bg.received() == [] and bg.busy(k + 1)
        assert bg.failed
