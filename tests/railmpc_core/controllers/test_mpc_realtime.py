"""RealtimeMpcController: each sample's gain is the certificate, an SDP gain certified at the sample's state,
or the fallback F_inf."""

from __future__ import annotations

import time

import numpy as np
import pytest
from railmpc_core.controllers.gain_path import GainPath
from railmpc_core.controllers.mpc import MpcConfig, MpcController
from railmpc_core.controllers.mpc_realtime import RealtimeMpcController
from railmpc_core.errors import ConfigError
from railmpc_core.lmi.solver import check_constraints
from railmpc_core.params import load_params
from railmpc_core.plant import Plant
from railmpc_core.simulate import simulate
from railmpc_core.track import cosine_feature_track, random_track
from railmpc_core.vehicle import discrete_model


@pytest.fixture(scope="module")
def params():
    return load_params()


def binding_state(params) -> np.ndarray:
    """A state of the cosine dip (docs/lmi.md) where the force constraint binds: the first one the offline
    MPC solves by SDP rather than by the certificate."""
    track = cosine_feature_track(params, 0.12, depth=0.1, wavelength=5.0, start=0.02)
    offline = MpcController(params, MpcConfig(u_max=60e3))
    run = simulate(offline, discrete_model(params), track, "step")
    for m in run.measurements:
        if offline.solver.certified_alpha2(m[:10]) is None and np.any(m[:10]):
            return m
    raise AssertionError("the constraint never binds on the dip")


def test_an_sdp_gain_is_applied_where_it_is_certified_and_the_fallback_where_nothing_is(params):
    m = binding_state(params)
    # full SDPs in the solver process: each offer of the same state gives the same gain (tracked solves of a
    # repeated state differ within their 1e-3 gap)
    cfg = MpcConfig(u_max=60e3, use_tracking=False)
    ctrl = RealtimeMpcController(params, cfg, max_gain_age=1000)
    try:
        x = m[:10]
        u = ctrl.step(m)
        # before any SDP gain: the rest gain where it is certified, else F_inf (the fallback)
        assert ctrl.last_path in (GainPath.CERTIFIED, GainPath.HINF) and ctrl.gain_age == 0
        if ctrl.last_path == GainPath.HINF:
            np.testing.assert_array_equal(u, ctrl.oracle @ x)
        assert ctrl.background is not None and ctrl.background.wait_idle(20.0)
        ctrl.step(m)
        ctrl.step(m)
        assert ctrl.last_path == GainPath.CERTIFIED and ctrl.gain_age == 2, "solved for sample 0, now at 2"
        reference = MpcController(params, cfg).gain(x)
        np.testing.assert_allclose(ctrl.step(m), reference.F @ x, rtol=1e-6)
        # a state far outside every ellipsoid: nothing is certified there, the fallback F_inf is applied
        far = m.copy()
        far[:10] *= 30.0
        assert ctrl.bank.best(far[:10]) is None
        np.testing.assert_array_equal(ctrl.step(far), ctrl.oracle @ far[:10])
        assert ctrl.last_path == GainPath.HINF
        assert sum(ctrl.path_counts.values()) == 5 and ctrl.gain_age_max == 3
    finally:
        ctrl.close()


def test_every_applied_gain_is_certified_at_its_state_along_a_binding_track(params):
    """The deterministic stand-in for the solver process (DelayedLmiSolver, results 10 samples late): at every
    step on the CERTIFIED path the applied force is F x of a bank gain with x'Px + gamma^2 wbar^2 <= cap, and
    that gain's (Q, Y, alpha^2), scaled to x, passes the solver-independent check of (19)-(20) (check_constraints)
    and (17)."""
    ctrl = RealtimeMpcController(params, MpcConfig(u_max=60e3), latency=10)
    track = cosine_feature_track(params, 0.15, depth=0.1, wavelength=5.0, start=0.02)
    plant = Plant(discrete_model(params))
    checked, peak = 0, 0.0
    for w in track.inputs():
        m = plant.measure()
        x = m[:10]
        u = ctrl.step(m)
        if ctrl.last_path == GainPath.CERTIFIED:
            best = ctrl.bank.best(x)
            assert best is not None
            gain, alpha2 = best
            np.testing.assert_allclose(u, gain.F @ x, rtol=1e-12)
            q = alpha2 * np.linalg.inv(gain.P)  # Q of the scaled point
            assert min(check_constraints(ctrl.solver.model, ctrl.solver.config, gain.F, q).values()) >= -1e-9
            assert float(x @ np.linalg.solve(q, x)) + ctrl.solver.g2w2 / alpha2 <= 1.0 + 1e-12  # (17), Schur form
            checked += 1
        peak = max(peak, float(np.abs(u).max()))
        plant.advance(u, w)
    assert checked > 20, ctrl.path_counts
    assert ctrl.path_counts[GainPath.ZERO] == 0
    # the unconstrained controller peaks at 75.5 kN on this dip (docs/lmi.md, section 7); here every force is a
    # certified gain's (|u| <= u_max over its ellipsoid) or the fallback F_inf x clipped to u_max
    assert peak <= 60e3


def test_the_fallback_is_refused_unless_known(params):
    with pytest.raises(ConfigError, match="fallback = 'aged'"):
        RealtimeMpcController(params, MpcConfig(), fallback="aged")


def test_the_loop_never_waits_for_the_solver_on_a_binding_track(params):
    ctrl = RealtimeMpcController(params, MpcConfig(u_max=60e3))
    try:
        track = cosine_feature_track(params, 0.12, depth=0.1, wavelength=5.0, start=0.02)
        t = time.perf_counter()
        run = simulate(ctrl, discrete_model(params), track, "step")
        elapsed = time.perf_counter() - t
        # solved inline, the ~100 binding samples of this track take > 100 SDP solves of milliseconds each;
        # here the loop only hands states over and picks results up
        assert elapsed < 1.5
        assert set(ctrl.path_counts) <= {GainPath.CERTIFICATE, GainPath.CERTIFIED, GainPath.HINF}
        assert ctrl.path_counts[GainPath.CERTIFICATE] > 0
        assert ctrl.path_counts[GainPath.CERTIFIED] + ctrl.path_counts[GainPath.HINF] > 0
        assert np.all(np.isfinite(run.forces))
    finally:
        ctrl.close()


def test_without_constraints_every_sample_is_certified_and_no_solver_process_runs(params):
    ctrl = RealtimeMpcController(params, MpcConfig())
    track = cosine_feature_track(params, 0.05, depth=0.1, wavelength=5.0, start=0.02)
    simulate(ctrl, discrete_model(params), track, "step")
    assert ctrl.background is None
    assert ctrl.path_counts == {GainPath.CERTIFICATE: len(track)}


def _binding_run(params, horizon: int) -> RealtimeMpcController:
    """3 s of the random track (seed 1) with u_max = 60 kN, defl_max = 60 mm, solver results 2 samples late
    (DelayedLmiSolver) from one IPM iteration per state, no gain older than one sample."""
    ctrl = RealtimeMpcController(params, MpcConfig(u_max=60e3, defl_max=0.06), max_gain_age=1, latency=2,
                                 solver_budget=1, prediction_horizon=horizon)
    plant = Plant(discrete_model(params))
    for w in random_track(params, 3.0, seed=1).inputs():
        m = plant.measure()
        u = ctrl.step(m)
        if ctrl.last_path == GainPath.CERTIFIED:  # applied only where certified at the measured state
            best = ctrl.bank.best(m[:10])
            assert best is not None
            np.testing.assert_allclose(u, best[0].F @ m[:10], rtol=1e-12)
        plant.advance(u, w)
    ctrl.close()
    return ctrl


def test_solving_for_the_predicted_state_gives_gains_certified_where_they_arrive(params):
    """Solved for x[k], a gain 2 samples late is older than the one sample allowed and never applied; solved
    for the prediction of x[k+2], it arrives at the sample it was solved for and is certified there on a
    large share of the binding samples (docs/lmi.md, "Solving for the predicted state", measures the ride)."""
    now, ahead = _binding_run(params, 0), _binding_run(params, 2)
    binding = sum(ahead.path_counts.values()) - ahead.path_counts[GainPath.CERTIFICATE]
    assert binding > 1000, ahead.path_counts
    assert now.path_counts[GainPath.CERTIFIED] == 0, now.path_counts
    assert ahead.path_counts[GainPath.CERTIFIED] > 0.3 * binding, ahead.path_counts
    assert ahead.gain_age_max <= 1 and now.gain_age_max <= 1


@pytest.mark.parametrize("scale", [1.0, 300.0])  # 300: the force is clipped on the way (asserted)
def test_the_prediction_is_the_model_under_clipped_f_inf_without_track_input(params, scale):
    """Reference: the plant model stepped with u = F_inf x clipped to u_max and w = 0 (railmpc_core.plant)."""
    ctrl = RealtimeMpcController(params, MpcConfig(u_max=60e3), latency=1, prediction_horizon=3)
    ctrl.close()
    x = scale * binding_state(params)[:10]
    plant = Plant(discrete_model(params), x0=x)
    clipped = False
    for _ in range(3):
        state = plant.measure()[:10]
        clipped |= bool(np.abs(ctrl.oracle @ state).max() > 60e3)
        plant.advance(np.clip(ctrl.oracle @ state, -60e3, 60e3), np.zeros(2))
    assert clipped == (scale > 1.0)
    np.testing.assert_allclose(ctrl.predicted(x), plant.measure()[:10], rtol=1e-10, atol=1e-15)


@pytest.mark.parametrize("horizon", [-1, 51, 2.5])
def test_a_prediction_horizon_outside_0_50_samples_is_refused(params, horizon):
    with pytest.raises(ConfigError, match=f"prediction_horizon = {horizon!r} samples"):
        RealtimeMpcController(params, MpcConfig(u_max=60e3), latency=1, prediction_horizon=horizon)


@pytest.mark.parametrize("priority", [-1, 99, 2.5])
def test_a_solver_priority_outside_0_98_is_refused(params, priority):
    with pytest.raises(ConfigError, match=rf"solver_priority = {priority!r} \(expected an integer 0-98"):
        RealtimeMpcController(params, MpcConfig(u_max=60e3), latency=1, solver_priority=priority)


def test_the_in_loop_solver_prepares_the_next_sample_after_the_command(params):
    """inloop_budget = 1 along the binding dip: prepare() (the control loop calls it after each command) leaves
    the in-loop solver's factors ready for the next sample, and the forces are those of a controller that
    never prepares (the same arithmetic, split in two)."""
    ahead = RealtimeMpcController(params, MpcConfig(u_max=60e3), latency=10, inloop_budget=1)
    inline = RealtimeMpcController(params, MpcConfig(u_max=60e3), latency=10, inloop_budget=1)
    track = cosine_feature_track(params, 0.1, depth=0.1, wavelength=5.0, start=0.02)
    plant = Plant(discrete_model(params))
    ready = 0
    try:
        for w in track.inputs():
            m = plant.measure()
            u = ahead.step(m)
            np.testing.assert_array_equal(u, inline.step(m))
            ahead.prepare()
            assert ahead.inloop is not None
            ready += int(ahead.inloop.state[3])
            plant.advance(u, w)
        assert ahead.path_counts[GainPath.TRACKED] > 0 and ready > 0, ahead.path_counts
    finally:
        ahead.close()
        inline.close()


def test_in_loop_iterations_after_the_command_serve_the_next_sample_where_certified_there(params):
    """inloop_phase = "after" along the binding dip: step() runs no iteration (no TRACKED path); prepare() runs
    them on the sample's state, and their gain is applied at the next sample (gain age 1) only where the check
    at that sample's state passes: its (17)-(20) point there, rescaled, keeps (19)-(20) (check_constraints)."""
    ctrl = RealtimeMpcController(params, MpcConfig(u_max=60e3), max_gain_age=1, inloop_budget=1,
                                 inloop_phase="after", solver_process=False)
    assert ctrl.background is None  # the in-loop iterations are the only source of SDP gains
    track = cosine_feature_track(params, 0.1, depth=0.1, wavelength=5.0, start=0.02)
    plant = Plant(discrete_model(params))
    served = 0
    try:
        for w in track.inputs():
            m = plant.measure()
            u = ctrl.step(m)
            assert ctrl.last_path != GainPath.TRACKED
            if ctrl.last_path == GainPath.CERTIFIED:
                assert ctrl.gain_age == 1
                gain, a2 = ctrl.bank.best(m[:10])  # the gain applied: the bank's best at this state
                np.testing.assert_allclose(u, gain.F @ m[:10])
                q = a2 * np.linalg.inv(gain.P)
                assert min(check_constraints(ctrl.solver.model, ctrl.solver.config, gain.F, q).values()) >= -1e-9
                served += 1
            ctrl.prepare()
            plant.advance(u, w)
        assert served > 0 and ctrl.gain_age_max == 1, ctrl.path_counts
    finally:
        ctrl.close()


def test_an_unknown_inloop_phase_is_refused(params):
    with pytest.raises(ConfigError, match=r"inloop_phase = 'during' \(expected one of: before, after\)"):
        RealtimeMpcController(params, MpcConfig(u_max=60e3), latency=1, inloop_budget=1, inloop_phase="during")


def test_without_a_solver_process_or_in_loop_iterations_binding_samples_take_the_fallback(params):
    """solver_process = False, no in-loop budget: nothing but the certificate, the rest gain and F_inf clipped."""
    ctrl = RealtimeMpcController(params, MpcConfig(u_max=60e3), solver_process=False)
    m = binding_state(params)
    try:
        u = ctrl.step(m)
        assert ctrl.background is None and ctrl.last_path in (GainPath.HINF, GainPath.CERTIFIED), ctrl.last_path
        assert np.all(np.abs(u) <= 60e3)
    finally:
        ctrl.close()


def test_the_controller_goes_on_when_its_solver_process_dies(params):
    """SIGKILL of the solver process: the step at a binding state still returns a bounded force (certified or
    F_inf clipped) and solver_failed says why no new gains come."""
    import os
    import signal

    ctrl = RealtimeMpcController(params, MpcConfig(u_max=60e3), solver_budget=1)
    m = binding_state(params)
    try:
        assert not ctrl.solver_failed
        os.kill(ctrl.background._proc.pid, signal.SIGKILL)
        ctrl.background._proc.join(10.0)
        for _ in range(3):
            u = ctrl.step(m)
            assert np.all(np.abs(u) <= 60e3) and ctrl.last_path in (GainPath.CERTIFIED, GainPath.HINF)
        assert ctrl.solver_failed
    finally:
        ctrl.close()
