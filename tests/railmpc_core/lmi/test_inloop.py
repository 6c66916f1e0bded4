"""The in-loop solve: IPM iterations from the previous sample's iterate, certified at x[k] by scaling."""

from __future__ import annotations

import numpy as np
import pytest
from railmpc_core.errors import ConfigError
from railmpc_core.lmi.certified import GainBank, certify, certify_iterate
from railmpc_core.lmi.config import LmiConfig
from railmpc_core.lmi.inloop import GAP, InLoopSolver
from railmpc_core.lmi.solver import LmiMpcSolver, check_constraints

from .conftest import draw_states

CFG = LmiConfig(u_max=60e3, defl_max=0.06, use_tracking=False)  # the cold reference


@pytest.fixture(scope="module")
def solver(model, w_variance):
    return LmiMpcSolver(model, CFG, w_variance=w_variance)


def test_certify_iterate_agrees_with_the_physical_check_of_the_gain_bank(solver, state_cov):
    """Two implementations of the same check: scaled blocks (certify_iterate) and P, cap in SI (certify)."""
    form, backend = solver.formulation, solver.backend()
    states = draw_states(state_cov, 12, seed=5, scale=2.0)
    agree = 0
    for xa in states[:4]:
        r = backend.solve(xa)
        if r.v is None:
            continue
        a2, q, _, f = form.physical(*form.unpack(r.v))
        gain = certify(form, solver.inputs, solver.states, a2, q, f)
        assert gain is not None
        bank = GainBank(solver.g2w2, 1)
        bank.add(gain)
        for x in states:
            scaled, physical = certify_iterate(form, backend.problem, r.v, x), bank.best(x)
            assert (scaled is None) == (physical is None), (scaled, physical)
            if scaled is not None and physical is not None:
                assert scaled.alpha2 == pytest.approx(physical[1], rel=1e-6)
                assert scaled.cap == pytest.approx(gain.cap, rel=1e-6)
                agree += 1
    assert agree > 0


def test_inloop_gains_are_feasible_at_the_state_and_within_the_gap_of_a_cold_solve(solver, binding_trajectory):
    tracker = InLoopSolver(solver.backend(), budget=50)
    certified = 0
    for x in binding_trajectory:
        g = tracker.step(x)
        cold = solver.solve(x)
        assert cold.path == "sdp" and cold.alpha2 is not None
        if g is None:
            continue
        certified += 1
        assert min(check_constraints(solver.model, solver.config, g.F, g.Q).values()) >= -1e-6  # (19)-(20)
        p = g.alpha2 * np.linalg.inv(g.Q)
        assert float(x @ p @ x) + solver.g2w2 == pytest.approx(g.alpha2, rel=1e-9)  # (17) active at x
        assert g.gap <= GAP
        assert cold.alpha2 * (1 - 1e-6) <= g.alpha2 <= cold.alpha2 * (1 + GAP)
        bank = certify(solver.formulation, solver.inputs, solver.states, g.alpha2, g.Q, g.F)  # numpy, in SI
        assert bank is not None and g.cap == pytest.approx(bank.cap, rel=1e-6)
        assert g.alpha2 <= g.cap
    # every state: the ipm backend solves (19h)-(20h) backed off, so converged iterates meet the true ones
    # strictly (without the back-off 37 of these 40 were certified: the rest converged just outside)
    assert certified == len(binding_trajectory)


def test_the_ipm_backend_backs_off_the_identity_blocks_of_the_constraints_only(solver):
    """backoff = F0 of the true problem minus F0 of the solved one: CONSTRAINT_BACKOFF on the leading identity of
    each (19h)/(20h) block, nothing on (17h) and (18h) (their F0 is the formulation's)."""
    from railmpc_core.lmi.backends import CONSTRAINT_BACKOFF

    backend, form = solver.backend(), solver.formulation
    problem = backend.problem
    expected = np.zeros(problem.N)
    for b, block in enumerate(form.F0_blocks):
        off, padded, size = problem.layout[b]
        if b >= 2:
            k = size - form.n
            rows = np.arange(k)
            expected[off + rows * padded + rows] = CONSTRAINT_BACKOFF * np.diag(block)[:k]
    np.testing.assert_array_equal(np.flatnonzero(backend.backoff), np.flatnonzero(expected))
    np.testing.assert_allclose(backend.backoff, expected, rtol=1e-9, atol=0.0)
    assert np.count_nonzero(expected) == len(solver.inputs) + len(solver.states)


def test_a_budget_below_one_iteration_is_refused_in_one_line(solver):
    with pytest.raises(ConfigError, match=r"test: budget = 0 must be at least 1"):
        InLoopSolver(solver.backend(), budget=0, source="test")


def test_a_state_met_again_is_certified_at_the_start_without_an_iteration(solver, binding_trajectory):
    """Every iterate is certified, the start (the last sample's iterate) included."""
    tracker = InLoopSolver(solver.backend(), budget=50)
    x = binding_trajectory[0]
    first = tracker.step(x)
    again = tracker.step(x)
    assert first is not None and first.iterations > 0
    assert again is not None and again.iterations == 0
    assert again.alpha2 == pytest.approx(first.alpha2, rel=1e-12)


def test_under_a_time_limit_the_iterations_are_the_same_one_call_at_a_time(solver, binding_trajectory):
    backend = solver.backend()
    tracker = InLoopSolver(backend, budget=3)

    def run() -> list[tuple[float, int] | None]:
        tracker.reset()
        return [None if g is None else (g.alpha2, g.iterations) for g in map(tracker.step, binding_trajectory[:15])]

    free = run()
    backend.time_limit_s = 60.0
    try:
        limited = run()
    finally:
        backend.time_limit_s = None
    assert limited == free
    assert sum(g is not None and g[1] == 3 for g in free) > 0  # some samples used the whole budget


def test_the_in_loop_check_of_the_bounded_real_lmi_has_no_tolerance(solver, binding_trajectory):
    """Start the in-loop solver from a point whose -(18h) is indefinite by half the SDP tolerance (a near-optimal
    iterate with ah lowered: (18h) has -ah gamma^2 I and -ah I on its diagonal): the tolerant check accepts
    that point, the in-loop one (ITERATE_TOL = 0) does not, so with any gap accepted it still iterates."""
    from railmpc_core.lmi.certified import BOUNDED_REAL_TOL
    from railmpc_core.lmi.inloop import ITERATE_TOL

    backend, form, problem = solver.backend(), solver.formulation, solver.backend().problem
    x = binding_trajectory[0]
    problem.set_f0(0, form.f0_blocks_for(x)[0])
    near = problem.solve(tol=backend.tol, max_iter=backend.max_iter, warm=backend.start(), warm_mu=1e-6).warm
    o, p, s = problem.layout[1]

    def lam_min(v: np.ndarray) -> tuple[float, float]:
        b18 = problem.flat_at(v)[o:o + p * p].reshape(p, p)[:s, :s]
        return float(np.linalg.eigvalsh(b18).min()), BOUNDED_REAL_TOL * (1 + float(np.abs(b18).max()))

    lo, hi = 0.0, 0.5 * near.v[0]  # bisect the decrease of ah that puts lambda_min at -tol / 2
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        v = near.v.copy()
        v[0] -= mid
        lam, slack = lam_min(v)
        lo, hi = (mid, hi) if lam > -0.5 * slack else (lo, mid)
    v = near.v.copy()
    v[0] -= hi
    lam, slack = lam_min(v)
    assert -slack < lam < 0
    assert certify_iterate(form, problem, v, x, BOUNDED_REAL_TOL) is not None
    assert certify_iterate(form, problem, v, x, ITERATE_TOL) is None
    tracker = InLoopSolver(backend, budget=1, gap=np.inf)  # accepts the first certified iterate
    tracker.v[:], tracker.s[:], tracker.z[:] = v, near.S, near.Z
    tracker.warm = True
    g = tracker.step(x)
    assert g is None or g.iterations == 1  # the start (certified by the tolerant check) was not taken


def test_factors_prepared_between_samples_give_the_same_iterations(solver, binding_trajectory):
    """The real-time iteration's split: the factors of the next first iteration computed after a sample
    (prepare) instead of inside the next one, with the same arithmetic: the same gains, bit for bit."""
    backend = solver.backend()
    inline, ahead = InLoopSolver(backend, budget=1), InLoopSolver(backend, budget=1)
    problem, x = backend.problem, binding_trajectory[0]
    problem.set_f0(0, solver.formulation.f0_blocks_for(x)[0])
    by_block = problem.f0.copy()
    ahead.step(x)  # patches the state's entries of f0 only
    np.testing.assert_array_equal(problem.f0, by_block)
    ahead.reset()
    assert not ahead.prepare(), "nothing to prepare before the first sample (no iterate yet)"
    prepared = 0
    for x in binding_trajectory[:20]:
        a, b = inline.step(x), ahead.step(x)
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            assert (a.alpha2, a.iterations) == (b.alpha2, b.iterations) and np.array_equal(a.F, b.F)
        assert np.array_equal(inline.v, ahead.v) and np.array_equal(inline.z, ahead.z)
        prepared += ahead.prepare()
        assert ahead.prepare(), "a second call finds them ready"
    assert prepared == 20
    ahead.reset()
    assert not ahead.prepare(), "after a reset the next sample starts from the fixed start: nothing prepared"
