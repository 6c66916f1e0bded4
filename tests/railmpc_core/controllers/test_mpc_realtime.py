"""RealtimeMpcController: each sample's gain is the certificate, a fresh-enough SDP gain, or F_inf."""

from __future__ import annotations

import time

import numpy as np
import pytest
from railmpc_core.controllers.gain_path import GainPath
from railmpc_core.controllers.mpc import MpcConfig, MpcController
from railmpc_core.controllers.mpc_realtime import RealtimeMpcController
from railmpc_core.params import load_params
from railmpc_core.simulate import simulate
from railmpc_core.track import cosine_feature_track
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


def test_uncertified_states_get_hinf_until_the_sdp_gain_arrives_then_the_aged_sdp_gain(params):
    m = binding_state(params)
    ctrl = RealtimeMpcController(params, MpcConfig(u_max=60e3), max_gain_age=1000)
    try:
        oracle = ctrl.oracle
        u = ctrl.step(m)
        assert ctrl.last_path == GainPath.HINF and ctrl.gain_age == 0
        np.testing.assert_array_equal(u, oracle @ m[:10])
        assert ctrl.background is not None and ctrl.background.wait_idle(20.0)
        ctrl.step(m)
        ctrl.step(m)
        assert ctrl.last_path == GainPath.SDP_AGED and ctrl.gain_age == 2, "solved for sample 0, now at 2"
        reference = MpcController(params, MpcConfig(u_max=60e3)).gain(m[:10])
        np.testing.assert_allclose(ctrl.step(m), reference.F @ m[:10], rtol=1e-6)
        ctrl.max_gain_age = 2  # now 3 samples old: too old
        ctrl.step(m)
        assert ctrl.last_path == GainPath.HINF and ctrl.gain_age > 2
        assert sum(ctrl.path_counts.values()) == 5
    finally:
        ctrl.close()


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
        assert set(ctrl.path_counts) <= {GainPath.CERTIFICATE, GainPath.SDP_AGED, GainPath.HINF}
        assert ctrl.path_counts[GainPath.CERTIFICATE] > 0
        assert ctrl.path_counts[GainPath.SDP_AGED] + ctrl.path_counts[GainPath.HINF] > 0
        assert np.all(np.isfinite(run.forces))
    finally:
        ctrl.close()


def test_without_constraints_every_sample_is_certified_and_no_solver_process_runs(params):
    ctrl = RealtimeMpcController(params, MpcConfig())
    track = cosine_feature_track(params, 0.05, depth=0.1, wavelength=5.0, start=0.02)
    simulate(ctrl, discrete_model(params), track, "step")
    assert ctrl.background is None
    assert ctrl.path_counts == {GainPath.CERTIFICATE: len(track)}
