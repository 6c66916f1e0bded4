"""Simulation: the two engines agree, and simulated RMS agrees with the Lyapunov prediction."""

import numpy as np
import pytest
from railmpc_core.controllers.factory import ControllerOptions, make_controller
from railmpc_core.errors import ConfigError
from railmpc_core.params import load_params
from railmpc_core.plant import Plant
from railmpc_core.predict import predict_rms
from railmpc_core.simulate import simulate
from railmpc_core.track import gradient_track, random_track
from railmpc_core.vehicle import discrete_model

CONTROLLERS = [("passive", {}), ("skyhook", {"skyhook_corner_hz": 0.0}), ("skyhook", {"skyhook_corner_hz": 0.1})]


@pytest.mark.parametrize("name, options", CONTROLLERS)
def test_batch_engine_equals_step_engine(name, options):
    p = load_params()
    model, track = discrete_model(p), random_track(p, 3.0, seed=5)
    ctrl = make_controller(name, p, ControllerOptions(**options))
    step, batch = simulate(ctrl, model, track, "step"), simulate(ctrl, model, track, "batch")
    assert (step.engine, batch.engine) == ("step", "batch")
    scale = np.std(step.measurements, axis=0)
    np.testing.assert_allclose(batch.measurements / scale, step.measurements / scale, atol=1e-9)
    np.testing.assert_allclose(batch.forces, step.forces, atol=1e-9 * max(1.0, np.abs(step.forces).max()))


def test_step_engine_is_the_plant_loop():
    """m = plant.measure(); u = controller.step(m); plant.advance(u, w): what the ROS nodes do, to the bit."""
    p = load_params()
    model, track = discrete_model(p), random_track(p, 0.5, seed=2)
    ctrl = make_controller("skyhook", p)
    run = simulate(ctrl, model, track, "step")
    plant, ctrl2 = Plant(model), make_controller("skyhook", p)
    for k, w in enumerate(track.inputs()):
        m = plant.measure()
        u = ctrl2.step(m)
        assert np.array_equal(m, run.measurements[k]) and np.array_equal(u, run.forces[k])
        plant.advance(u, w)


def test_passive_300_s_within_its_confidence_interval_of_predict():
    """The issue's check (seed 1, 300 s). The interval's width is reported, and bounded loosely here:
    from the exact autocorrelation the true 95 % half-width over 295 s is 5.4 % (centre acceleration)
    and 6.3 % (trailing deflection), so 5 % cannot be promised for every value at this length."""
    p = load_params()
    run = simulate(make_controller("passive", p), discrete_model(p), random_track(p, 300.0, seed=1))
    sim, pred = run.rms(skip_seconds=5.0), predict_rms(make_controller("passive", p).linear_form(), p)
    for s, ci, e in [(sim.acc, sim.ci95_acc, pred.acc), (sim.defl, sim.ci95_defl, pred.defl)]:
        assert np.all(np.abs(s - e) <= ci), (s, ci, e)
        assert np.all(ci < 0.08 * s)


def test_ci_shrinks_like_one_over_root_duration():
    p = load_params()
    model, ctrl = discrete_model(p), make_controller("passive", p)
    short = simulate(ctrl, model, random_track(p, 100.0, seed=9)).rms(5.0)
    long = simulate(ctrl, model, random_track(p, 1600.0, seed=9)).rms(5.0)
    ratio = np.mean(long.ci95_acc / long.acc) / np.mean(short.ci95_acc / short.acc)
    assert 0.15 < ratio < 0.4  # expected sqrt(95/1595) = 0.24


def test_gradient_passive_settles_with_no_deflection():
    """A passive vehicle on a steady climb: no force, no quasi-static secondary deflection."""
    p = load_params()
    run = simulate(make_controller("passive", p), discrete_model(p), gradient_track(p, 20.0))
    assert np.all(np.abs(run.measurements[-1, 13:15]) < 1e-5)


def test_bad_engine_and_mismatched_sample_time():
    p = load_params()
    model, track = discrete_model(p), random_track(p, 1.0, 0)
    with pytest.raises(ConfigError, match="unknown engine 'fast'"):
        simulate(make_controller("passive", p), model, track, "fast")
    other = random_track(p.with_overrides(sample_time=0.002), 1.0, 0)
    with pytest.raises(ConfigError, match="track sample time 0.002 s differs"):
        simulate(make_controller("passive", p), model, other)


def test_an_estimated_state_run_is_reproducible_from_its_track_and_sensor_seeds():
    from dataclasses import replace

    from railmpc_core.controllers.factory import ControllerOptions, make_controller
    from railmpc_core.sensors import SensorModel, load_sensors
    from railmpc_core.track import random_track

    p = load_params().with_overrides(speed=200.0)
    sensors = load_sensors()
    controller = make_controller("skyhook", p, ControllerOptions(state_source="estimated", sensors=sensors))
    track = random_track(p, 1.0, seed=3)
    runs = [simulate(controller, discrete_model(p), track, sensors=SensorModel(p, s))
            for s in (sensors, sensors, replace(sensors, seed=sensors.seed + 1))]
    assert runs[0].engine == "step" and runs[0].estimates is not None
    assert np.array_equal(runs[0].forces, runs[1].forces) and np.array_equal(runs[0].estimates, runs[1].estimates)
    assert not np.array_equal(runs[0].forces, runs[2].forces)
    with pytest.raises(ConfigError, match="estimated-state run steps"):
        simulate(controller, discrete_model(p), track, engine="batch", sensors=SensorModel(p, sensors))
