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

FAST = {"speed": 200.0}  # a short delay line keeps the filter design fast


def screened(name, p, level="typical", **options):
    sensors = load_sensors().with_level(level)
    return make_controller(name, p, ControllerOptions(state_source="estimated", sensors=sensors, **options)), sensors


def estimated(name, p, level="typical", **options):
    controller, sensors = screened(name, p, level, **options)
    return controller.inner, sensors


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
    a, _ = estimated("skyhook", p, delay_model="white")
    b, _ = estimated("skyhook", p, delay_model="white")
    s = np.array([0.2, -0.1, 0.5, 0.3, 0.001, -0.002])
    a.step(s)
    b.step(s)
    a.applied(np.zeros(2))
    b.kalman.xp = b.kalman.model.Phi @ b.kalman.xf  # u = 0 acted
    b.u_prev = np.zeros(2)
    assert a.kalman.xp == pytest.approx(b.kalman.xp, abs=1e-15)


def test_the_warm_up_filter_hands_over_to_the_delay_line_after_n_samples():
    p = load_params().with_overrides(**FAST)
    controller, _ = estimated("skyhook", p)
    n = p.delay_samples
    assert controller.kalman is controller.warmup
    readings = np.random.default_rng(1).standard_normal((n + 1, 6)) * 0.01
    for s in readings[:n]:
        controller.step(s)
    assert controller.kalman is controller.warmup
    controller.step(readings[n])
    assert controller.kalman is controller.steady
    # the delay line holds the warm-up filter's leading-input estimates, newest first, after wl[k] (predicted 0)
    assert controller.steady.xp[11:].tolist() == controller.leading[::-1][:n]
    assert controller.steady.xp[10] == 0.0


def run_screened(p, level, corrupt, n=1600):
    """A skyhook run on a random track with the readings passed through `corrupt(k, s)`."""
    from railmpc_core.track import random_track

    controller, sensors = screened("skyhook", p, level)
    plant, reader = Plant(discrete_model(p)), SensorModel(p, sensors)
    forces = []
    for k, w in enumerate(random_track(p, n * p.sample_time, seed=2).inputs()):
        u = controller.step(corrupt(k, reader.read(plant.x, plant.u_prev, plant.w_prev)))
        forces.append(u)
        plant.advance(u, w)
    return controller, np.array(forces)


def test_clean_readings_pass_the_screen_untouched():
    p = load_params().with_overrides(**FAST)
    for level in ("ideal", "typical", "poor"):
        controller, _ = run_screened(p, level, lambda k, s: s)
        assert sum(controller.counts.values()) == 0, (level, controller.counts)


@pytest.mark.parametrize(
    "kind, corrupt",
    [
        ("non_finite", lambda s: np.where(np.arange(6) == 2, np.nan, s)),  # a NaN, or a dropout (NaN slots)
    ],
)
def test_bad_readings_are_rejected_counted_coasted_then_zero_force(kind, corrupt):
    p = load_params().with_overrides(**FAST)
    start, length = 1200, 100
    controller, forces = run_screened(p, "typical", lambda k, s: corrupt(s) if start <= k < start + length else s)
    limit = controller.limits.coast_limit
    assert controller.counts[kind] == length
    assert controller.counts["coasted"] == limit and controller.counts["safe_zero"] == length - limit
    assert np.all(forces[start + limit : start + length] == 0.0)
    assert np.all(forces[start : start + limit] != 0.0)  # coasting on the model prediction
    assert np.all(np.isfinite(forces)) and controller.bad_run == 0  # good frames again after the burst


def test_a_burst_is_coasted_through_and_a_lasting_one_ends_in_zero_force_then_reacquisition():
    p = load_params().with_overrides(**FAST)
    spike = np.array([0, 0, 0, 0, 0.05, 0])  # 50 mm on the leading deflection transducer
    short, _ = run_screened(p, "typical", lambda k, s: s + spike if 1200 <= k < 1205 else s)
    assert short.counts["burst"] == 5 and short.counts["coasted"] == 5 and short.counts["safe_zero"] == 0
    lasting, forces = run_screened(p, "typical", lambda k, s: s + spike if 1200 <= k < 1300 else s)
    # 20 coasted, then zero force once; then the filter re-acquires from the readings (the burst test rests)
    assert lasting.counts["burst"] == 21 and lasting.counts["safe_zero"] == 1
    assert forces[1220].tolist() == [0.0, 0.0] and np.all(np.isfinite(forces)) and lasting.bad_run == 0


def test_a_stuck_sensor_is_rejected_once_it_repeated_itself():
    p = load_params().with_overrides(**FAST)
    frozen = {}

    def stick(k, s):
        if k >= 1200:
            frozen.setdefault("value", s[1])
            s = s.copy()
            s[1] = frozen["value"]
        return s

    controller, forces = run_screened(p, "typical", stick, n=1300)
    assert controller.counts["stuck"] == 100 - 19  # the 20th identical reading is the first refused
    assert np.all(forces[-50:] == 0.0)


def test_with_ideal_sensors_a_constant_reading_is_not_stuck():
    # On a track at rest a noise-free sensor reads the same value: no stuck test without noise.
    from railmpc_core.track import gradient_track

    p = load_params().with_overrides(**FAST)
    controller, sensors = screened("skyhook", p, "ideal")
    plant, reader = Plant(discrete_model(p)), SensorModel(p, sensors)
    for w in gradient_track(p, 0.5, start=0.4).inputs():
        plant.advance(controller.step(reader.read(plant.x, plant.u_prev, plant.w_prev)), w)
    assert sum(controller.counts.values()) == 0
