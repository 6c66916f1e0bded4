"""Skyhook: ideal from the state, practical from integrated accelerometers with a leaky integrator."""

import math

import numpy as np
import pytest
from railmpc_core.controllers.factory import ControllerOptions, make_controller
from railmpc_core.controllers.passive import passive
from railmpc_core.controllers.skyhook import ideal_skyhook, practical_skyhook
from railmpc_core.errors import ConfigError
from railmpc_core.measurement import N_MEASUREMENTS
from railmpc_core.params import load_params
from railmpc_core.simulate import simulate
from railmpc_core.track import gradient_track
from railmpc_core.vehicle import discrete_model


def test_passive_is_zero_force():
    m = np.random.default_rng(0).standard_normal(N_MEASUREMENTS)
    assert np.all(passive().step(m) == 0.0)


def test_ideal_skyhook_opposes_absolute_body_velocity_over_each_bogie():
    c, lv = 80e3, 9.5
    m = np.zeros(N_MEASUREMENTS)
    m[0], m[1] = 0.01, 0.002  # body bounce 10 mm/s, pitch 2 mrad/s
    u = ideal_skyhook(c, lv).step(m)
    np.testing.assert_allclose(u, [-c * (0.01 + lv * 0.002), -c * (0.01 - lv * 0.002)])


def test_practical_skyhook_is_a_leaky_integrator_of_acceleration():
    c, fc, dt = 50e3, 0.1, 1e-3
    ctrl = practical_skyhook(c, fc, dt)
    m = np.zeros(N_MEASUREMENTS)
    m[11] = 1.0  # leading accelerometer 1 m/s^2, held
    forces = np.array([ctrl.step(m) for _ in range(20000)])
    wc = 2 * math.pi * fc
    t = np.arange(20000) * dt
    # step response of 1/(s + wc): (1 - e^{-wc t})/wc, sampled with one sample of delay
    np.testing.assert_allclose(forces[1:, 0], -c * (1 - np.exp(-wc * t[1:])) / wc, rtol=1e-9)
    assert np.all(forces[:, 1] == 0.0)


def test_practical_skyhook_forgets_a_gradient_the_ideal_one_fights():
    """On a 1 % gradient the body climbs at V*0.01 = 0.55 m/s: the ideal skyhook pushes against that
    velocity for ever, the practical one's high-pass lets the force return to zero."""
    p = load_params()
    model, track = discrete_model(p), gradient_track(p, 40.0)
    ideal = simulate(make_controller("skyhook", p, ControllerOptions(skyhook_corner_hz=0.0)), model, track)
    practical = simulate(make_controller("skyhook", p, ControllerOptions(skyhook_corner_hz=0.2)), model, track)
    assert abs(ideal.forces[-1, 0]) == pytest.approx(80e3 * 0.55, rel=0.01)
    assert abs(practical.forces[-1, 0]) < 0.02 * abs(ideal.forces[-1, 0])


def test_bad_gains_are_refused():
    with pytest.raises(ConfigError, match="skyhook gain = -1.0 must be non-negative"):
        ideal_skyhook(-1.0, 9.5)
    with pytest.raises(ConfigError, match="skyhook corner frequency = nan must be positive"):
        practical_skyhook(1e3, math.nan, 1e-3)
    with pytest.raises(ConfigError, match="unknown controller 'lqr'"):
        make_controller("lqr", load_params())
