"""A state-feedback law from the sensors: the filter's estimate in place of the state."""

import numpy as np
import pytest
from railmpc_core.controllers.factory import ControllerOptions, make_controller
from railmpc_core.errors import ConfigError
from railmpc_core.params import load_params
from railmpc_core.plant import Plant
from railmpc_core.sensors import SensorModel, load_sensors
from railmpc_core.track import random_track
from railmpc_core.vehicle import discrete_model

FAST = {"speed": 400.0}  # a short delay line keeps the filter design fast


def estimated(name, p, level="typical", **options):
    sensors = load_sensors().with_level(level)
    return make_controller(name, p, ControllerOptions(state_source="estimated", sensors=sensors, **options)), sensors


def test_the_skyhook_runs_its_ideal_law_on_the_estimate():
    p = load_params().with_overrides(**FAST)
    controller, _ = estimated("skyhook", p)
    assert controller.name == "skyhook-ideal-estimated"
    gain = controller.static_gain()
    controller.kalman.xp = np.zeros(controller.kalman.model.n)
    controller.kalman.xp[0] = 0.1  # body vertical velocity 0.1 m/s predicted, readings agree with it
    u = controller.coast()
    assert u == pytest.approx(gain[:, :10] @ controller.estimate)
    assert u == pytest.approx([-80e3 * 0.1, -80e3 * 0.1])


def test_with_ideal_sensors_the_estimate_tracks_the_state():
    p = load_params().with_overrides(**FAST)
    controller, sensors = estimated("skyhook", p, "ideal")
    model = discrete_model(p)
    plant, reader = Plant(model), SensorModel(p, sensors)
    # The trailing input is the leading one delayed, as modelled; the trailing wheel starts on track the filter
    # never saw, an error that decays over the first seconds.
    track = random_track(p, 10.0, seed=5).inputs()
    errors, states = [], []
    for w in track:
        u = controller.step(reader.read(plant.x, plant.u_prev, plant.w_prev))
        errors.append(plant.x - controller.estimate)
        states.append(plant.x.copy())
        plant.advance(u, w)
    rel = np.std(errors[7500:], axis=0) / np.std(states[7500:], axis=0)
    assert np.all(rel < 0.01), rel


def test_a_new_run_forgets_the_estimate():
    p = load_params().with_overrides(**FAST)
    controller, _ = estimated("mpc", p)
    first = controller.step(np.full(6, 0.1))
    controller.step(np.full(6, -0.3))
    controller.reset()
    assert np.array_equal(controller.step(np.full(6, 0.1)), first)


def test_unknown_state_source_is_refused():
    with pytest.raises(ConfigError, match="state_source: 'guessed'"):
        make_controller("mpc", load_params(), ControllerOptions(state_source="guessed"))


def test_a_law_with_states_has_no_exact_analysis():
    p = load_params().with_overrides(**FAST)
    controller, _ = estimated("skyhook", p)
    controller.law = make_controller("skyhook", p)  # the practical skyhook has a leaky integrator
    with pytest.raises(ConfigError, match="static linear law"):
        controller.static_gain()


def test_applied_force_corrects_the_prediction():
    # When the safety layer changes the force, the filter predicts with the force that acted.
    p = load_params().with_overrides(**FAST)
    a, _ = estimated("skyhook", p)
    b, _ = estimated("skyhook", p)
    s = np.array([0.2, -0.1, 0.5, 0.3, 0.001, -0.002])
    a.step(s)
    b.step(s)
    a.applied(np.zeros(2))
    b.kalman.xp = b.kalman.model.Phi @ b.kalman.xf  # u = 0 acted
    b.u_prev = np.zeros(2)
    assert a.kalman.xp == pytest.approx(b.kalman.xp, abs=1e-15)
