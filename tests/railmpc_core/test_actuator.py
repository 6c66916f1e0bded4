"""The actuator model: its dynamics against the continuous solution, its linear form against its steps,
the limits, the noise and the resolution, and the exact RMS with actuators against the simulation."""

import math
from dataclasses import replace

import numpy as np
import pytest
from railmpc_core.actuated import Actuated
from railmpc_core.actuator import Actuator, linear_actuator, parse_actuator, quantize
from railmpc_core.controllers.factory import ControllerOptions, make_controller
from railmpc_core.errors import ConfigError
from railmpc_core.measurement import ACCELERATIONS
from railmpc_core.params import load_params
from railmpc_core.plant import Plant
from railmpc_core.predict import predict_rms
from railmpc_core.report import GRAVITY
from railmpc_core.vehicle import discrete_model

DT = 1e-3
LINEAR = {"resolution": 0.0}


def steps(spec, commands, **over):
    act = Actuator(replace(parse_actuator(spec), **over), DT)
    return np.array([act.step(c) for c in commands])


def test_first_order_step_response_is_the_continuous_exponential_at_each_sample_end():
    # reference: f(t) = 1 - exp(-2 pi fc t) for a unit step held from t = 0; sample k ends at (k + 1) dt
    y = steps("lag:20", np.ones((50, 2)), **LINEAR)
    t = DT * np.arange(1, 51)
    assert y[:, 0] == pytest.approx(1 - np.exp(-2 * math.pi * 20 * t), rel=1e-12)
    assert np.array_equal(y[:, 0], y[:, 1])


def test_second_order_step_response_is_the_continuous_one():
    # reference: the underdamped step response 1 - exp(-z w t) (cos(wd t) + z w / wd sin(wd t))
    w, z = 2 * math.pi * 10, 0.5
    wd = w * math.sqrt(1 - z * z)
    t = DT * np.arange(1, 201)
    ref = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z * w / wd * np.sin(wd * t))
    assert steps("lag:10,order=2,zeta=0.5", np.ones((200, 2)), **LINEAR)[:, 0] == pytest.approx(ref, abs=1e-12)


@pytest.mark.parametrize("spec", ["ideal", "lag:20", "lag:20,delay=3", "lag:10,order=2,zeta=0.3,delay=1"])
def test_the_linear_form_reproduces_the_steps(spec):
    p = replace(parse_actuator(spec), **LINEAR)
    lin, act = linear_actuator(p, DT), Actuator(p, DT)
    s = np.zeros(lin.A.shape[0])
    for c in np.random.default_rng(0).normal(scale=1e3, size=(300, 2)):
        assert act.step(c) == pytest.approx(lin.C @ s + lin.D @ c, rel=1e-12, abs=1e-9)
        s = lin.A @ s + lin.B @ c


def test_a_delay_shifts_the_response_by_whole_samples():
    c = np.random.default_rng(1).normal(size=(100, 2))
    assert np.array_equal(steps("lag:20,delay=4", c, **LINEAR)[4:], steps("lag:20", c, **LINEAR)[:-4])
    assert not steps("lag:20,delay=4", c, **LINEAR)[:4].any()


def test_rate_limit_and_rating_bound_the_force():
    y = steps("lag:200,rate=1e6,rating=3000", np.full((20, 2), 1e4), **LINEAR)
    assert np.diff(y[:, 0], prepend=0.0).max() == pytest.approx(1e6 * DT)  # 1 kN per sample at most
    assert y.max() == 3000.0 and y[3, 0] == 3000.0


def test_load_cell_noise_is_seeded_and_has_its_rms():
    c = np.zeros((20000, 2))
    a, b = steps("ideal", c, noise_rms=50.0), steps("ideal", c, noise_rms=50.0)
    assert np.array_equal(a, b) and not np.array_equal(a, steps("ideal", c, noise_rms=50.0, seed=2))
    assert a.std() == pytest.approx(50.0, rel=0.03)  # 40 000 samples: 1 sigma of the std is 0.35 %


def test_the_resolution_is_that_of_the_can_frame():
    y = steps("lag:20", np.random.default_rng(2).normal(scale=1e4, size=(100, 2)))
    counts = np.round(y / 0.1)
    assert np.array_equal(y, counts * 0.1)  # what a CAN frame's 0.1 N signal decodes to: raw * scale
    assert np.array_equal(quantize(np.array([0.04, 0.06, -0.16]), 0.1), np.array([0.0, 0.1, -0.2]))


@pytest.mark.parametrize(
    "spec, error",
    [("lag:0", "bandwidth 0.0 Hz"), ("lag:20,foo=1", "'foo=1'"), ("lag:20,delay=1.5", "delay_samples = 1.5"),
     ("lag:inf", "bandwidth inf"), ("lag:20,noise=nan", "noise nan"), ("bogus", "'bogus' is not an actuator spec")],
)
def test_a_bad_spec_is_one_line_naming_it(spec, error):
    with pytest.raises(ConfigError, match=error) as info:
        parse_actuator(spec)
    assert "\n" not in str(info.value)


def test_every_spec_reads_back_from_its_description():
    for spec in ("ideal", "lag:20", "lag:10,order=2,zeta=0.5,delay=2,noise=3", "typical"):
        p = parse_actuator(spec)
        assert parse_actuator(p.describe()) == p


class Pulse:
    """Stands in for the noise generator: one unit reading in one actuator, then silence."""

    def __init__(self, first):
        self.values = iter([first])

    def standard_normal(self, n):
        return next(self.values, np.zeros(n))


def test_predicted_noise_share_equals_the_sum_of_squared_impulse_responses():
    # reference: the load-cell noise is white, so its share of a variance is noise^2 * sum_k h_k^2 per actuator,
    # h the response of the stepped loop (Plant + controller + actuator) to a unit reading in one actuator
    p = load_params()
    skyhook = make_controller("skyhook", p, ControllerOptions())
    spec = replace(parse_actuator("lag:20"), **LINEAR)
    quiet, noisy = (predict_rms(skyhook.linear_form(), p, replace(spec, noise_rms=n)).to_json() for n in (0.0, 100.0))
    share = 0.0
    for j in range(2):
        loop, plant = Actuated(skyhook, replace(spec, noise_rms=1.0), DT), Plant(discrete_model(p))
        loop.reset()
        loop.actuator.rng = Pulse(np.eye(2)[j])
        acc = []
        for _ in range(30000):
            m = plant.measure()
            acc.append(m[ACCELERATIONS][0])  # the centre body acceleration
            plant.advance(loop.step(m), np.zeros(2))
        share += float(np.sum(np.square(acc)))
    g = GRAVITY / 100  # m/s^2 per %g
    lhs = (noisy["acc_pctg"]["centre"] * g) ** 2 - (quiet["acc_pctg"]["centre"] * g) ** 2
    assert lhs == pytest.approx(100.0**2 * share, rel=1e-6)


@pytest.mark.parametrize("spec", ["lag:20", "lag:50"])
def test_batch_equals_step_behind_a_linear_actuator(spec):
    from railmpc_core.simulate import simulate
    from railmpc_core.track import make_track

    p = load_params()
    act = replace(parse_actuator(spec), **LINEAR)
    track = make_track("random", p, 2.0, 3)
    runs = [simulate(Actuated(make_controller("skyhook", p, ControllerOptions()), act, DT), discrete_model(p), track, e)
            for e in ("batch", "step")]
    assert runs[0].engine == "batch" and runs[1].engine == "step"
    gap = np.abs(runs[0].measurements - runs[1].measurements).max(axis=0)
    assert (gap <= 1e-9 * np.abs(runs[1].measurements).max(axis=0)).all()  # rounding, relative to each signal


def test_a_delay_or_noise_makes_the_loop_step():
    p = load_params()
    skyhook = make_controller("skyhook", p, ControllerOptions())
    for spec in ("lag:20,delay=1,resolution=0", "lag:20,noise=1,resolution=0", "lag:20"):
        assert Actuated(skyhook, parse_actuator(spec), DT).batch_form() is None, spec
