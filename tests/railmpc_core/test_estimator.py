"""The steady-state Kalman filter: its Riccati solution, the observability check, and what it refuses."""

from dataclasses import replace

import numpy as np
import pytest
from railmpc_core.errors import ConfigError
from railmpc_core.estimator import KalmanFilter, design_filter, filter_model, observability, solve_filter_dare
from railmpc_core.params import load_params
from railmpc_core.sensors import load_sensors
from scipy.linalg import solve_discrete_are

FAST = {"speed": 200.0}  # a short delay line (96 samples) keeps the filter design fast


@pytest.mark.parametrize("delay_model", ["white", "line"])
def test_the_doubling_riccati_solution_equals_scipys(delay_model):
    # Reference: scipy.linalg.solve_discrete_are (QZ on the symplectic pencil), affordable at 59 states.
    p = load_params().with_overrides(**FAST)
    config = load_sensors()
    model = filter_model(p, config.names, delay_model)
    r = np.diag(config.sigma(p.sample_time) ** 2)
    reference = solve_discrete_are(model.Phi.T, model.H.T, model.Gam @ model.Q @ model.Gam.T, r)
    ours = solve_filter_dare(model, r)
    assert np.linalg.norm(ours - reference) <= 1e-6 * np.linalg.norm(reference)


def test_the_filter_gain_is_the_kalman_gain_of_its_riccati_solution():
    p = load_params().with_overrides(**FAST)
    config = load_sensors()
    kf = design_filter(p, config, "line")
    m, r = kf.model, np.diag(config.sigma(p.sample_time) ** 2)
    innovation = m.H @ kf.P_prior @ m.H.T + r
    assert kf.L @ innovation == pytest.approx(kf.P_prior @ m.H.T, rel=1e-9, abs=1e-15)
    assert np.max(np.abs(np.linalg.eigvals(m.Phi - m.Phi @ kf.L @ m.H))) < 1.0


def test_the_default_sensor_set_is_observable():
    assert observability(load_params(), load_sensors().names).observable


def test_a_centre_accelerometer_alone_cannot_see_antisymmetric_motion():
    # By symmetry the centre acceleration (F_l + F_r)/mv carries no antisymmetric motion (pitch, antiphase bogies).
    obs = observability(load_params(), ("body_centre_accel",))
    assert not obs.observable
    with pytest.raises(ConfigError, match="body_centre_accel: NOT observable"):
        design_filter(load_params(), replace(load_sensors(), names=("body_centre_accel",)))


def test_a_biased_sensor_is_refused():
    with pytest.raises(ConfigError, match=r"accelerometer_bias = 0.02 m/s\^2: the estimator does not estimate"):
        design_filter(load_params(), replace(load_sensors(), accelerometer_bias=0.02))


def test_the_line_model_knows_the_trailing_input_the_white_model_does_not():
    # The delay line carries wl[k-1..k-N-1]: the trailing input wr[k] = wl[k-N] is a state the filter already
    # estimated at the leading end, so its a-priori error is below the fresh-noise variance W/dt.
    p = load_params().with_overrides(**FAST)
    line = design_filter(p, load_sensors(), "line")
    n = p.delay_samples
    wr_index = 10 + n - 1
    from railmpc_core.track import sample_variance

    assert line.P_prior[wr_index, wr_index] < 0.01 * sample_variance(p)
    white = design_filter(p, load_sensors(), "white")
    assert white.model.n == 12 and line.model.n == 10 + n + 1


def test_coasting_is_the_model_prediction():
    p = load_params().with_overrides(**FAST)
    kf = design_filter(p, load_sensors(), "white")
    kf.xp = np.arange(kf.model.n, dtype=float)
    assert kf.coast().tolist() == list(range(10))


def test_an_unstable_filter_is_refused():
    p = load_params().with_overrides(**FAST)
    model = filter_model(p, load_sensors().names, "white")
    unstable = replace(model, Phi=model.Phi * 1.01, H=model.H * 0.0)
    with pytest.raises(ConfigError, match="Kalman filter"):
        KalmanFilter(unstable, np.ones(6))
