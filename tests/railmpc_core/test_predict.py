"""Analytical RMS against the published passive results and the reference skyhook table."""

import numpy as np
import pytest
from railmpc_core.controllers.factory import ControllerOptions, make_controller
from railmpc_core.params import load_params
from railmpc_core.predict import predict_rms

# Paper Table 1 (Orukpe et al. 2008), quoted in docs/vehicle.md, "What the model reproduces": %g and mm.
PAPER_TABLE_1 = {"leading": 2.66, "centre": 1.66, "trailing": 3.41, "defl_leading": 7.78, "defl_trailing": 11.00}
# docs/vehicle.md, "Ideal skyhook" table, c = 80 kN s/m per end.
REFERENCE_SKYHOOK_80 = {
    "acc_pctg": {"centre": 1.09, "leading": 1.94, "trailing": 1.97},
    "defl_mm": {"leading": 6.9, "trailing": 7.0},
    "force_kN": {"leading": 1.82, "trailing": 1.99},
}


def predicted(name, **options):
    p = load_params()
    return predict_rms(make_controller(name, p, ControllerOptions(**options)).linear_form(), p).to_json()


def test_passive_within_4_percent_of_paper_table_1():
    r = predicted("passive")
    for key in ("leading", "centre", "trailing"):
        assert r["acc_pctg"][key] == pytest.approx(PAPER_TABLE_1[key], rel=0.04), key
    assert r["defl_mm"]["leading"] == pytest.approx(PAPER_TABLE_1["defl_leading"], rel=0.04)
    assert r["defl_mm"]["trailing"] == pytest.approx(PAPER_TABLE_1["defl_trailing"], rel=0.04)
    assert r["force_kN"] == {"leading": 0.0, "trailing": 0.0}


def test_passive_matches_the_exact_reference_with_delay():
    # docs/vehicle.md, "What the model reproduces", exact row: 2.68 / 1.65 / 3.41 %g, 7.81 / 11.35 mm (3 digits).
    r = predicted("passive")
    assert [round(r["acc_pctg"][k], 2) for k in ("leading", "centre", "trailing")] == [2.68, 1.65, 3.41]
    assert [round(r["defl_mm"][k], 2) for k in ("leading", "trailing")] == [7.81, 11.35]


@pytest.mark.parametrize(
    "gain, acc, defl, force",
    [  # docs/vehicle.md, "Ideal skyhook" table
        (40e3, (1.21, 2.17, 2.32), (6.6, 7.1), (1.13, 1.33)),
        (80e3, (1.09, 1.94, 1.97), (6.9, 7.0), (1.82, 1.99)),
        (120e3, (1.02, 1.79, 1.80), (7.6, 7.6), (2.34, 2.47)),
    ],
)
def test_ideal_skyhook_within_3_percent_of_reference(gain, acc, defl, force):
    r = predicted("skyhook", skyhook_gain=gain, skyhook_corner_hz=0.0)
    assert [r["acc_pctg"][k] for k in ("centre", "leading", "trailing")] == pytest.approx(acc, rel=0.03)
    assert [r["defl_mm"][k] for k in ("leading", "trailing")] == pytest.approx(defl, rel=0.03)
    assert [r["force_kN"][k] for k in ("leading", "trailing")] == pytest.approx(force, rel=0.03)


def test_practical_skyhook_tends_to_the_ideal_one_as_the_corner_falls():
    ideal = predicted("skyhook", skyhook_corner_hz=0.0)
    gaps = [
        abs(predicted("skyhook", skyhook_corner_hz=fc)["acc_pctg"]["centre"] - ideal["acc_pctg"]["centre"])
        for fc in (0.5, 0.1, 0.01)
    ]
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 0.01 * ideal["acc_pctg"]["centre"]


def test_speed_changes_the_delay_and_the_input_power():
    p = load_params()
    ctrl = make_controller("passive", p).linear_form()
    slow, fast = predict_rms(ctrl, p.with_overrides(speed=30.0)), predict_rms(ctrl, p)
    assert slow.acc[0] < fast.acc[0]


def estimated_controller(name, p, level):
    from railmpc_core.sensors import load_sensors

    sensors = load_sensors().with_level(level)
    options = ControllerOptions(state_source="estimated", sensors=sensors, skyhook_corner_hz=0.0)
    return make_controller(name, p, options), sensors


def test_estimated_state_mpc_with_ideal_sensors_is_within_5_percent_of_full_state_mpc():
    from railmpc_core.predict import predict_estimated

    p = load_params()
    full = predict_rms(make_controller("mpc", p).linear_form(), p)
    controller, sensors = estimated_controller("mpc", p, "ideal")
    est = predict_estimated(controller.inner, p, sensors.sigma(p.sample_time)).rms
    assert est.acc[0] == pytest.approx(full.acc[0], rel=0.05)
    assert est.acc[0] != full.acc[0]  # the estimate is not the state


def test_estimated_state_prediction_agrees_with_a_simulation_within_its_95_percent_intervals():
    # A short delay line (speed 200 m/s, the top of the parameter range) keeps this affordable; the README's
    # 300 s run is at the vehicle's speed.
    from railmpc_core.predict import predict_estimated
    from railmpc_core.sensors import SensorModel
    from railmpc_core.simulate import simulate
    from railmpc_core.track import random_track
    from railmpc_core.vehicle import discrete_model

    p = load_params().with_overrides(speed=200.0)
    controller, sensors = estimated_controller("skyhook", p, "poor")
    pred = predict_estimated(controller.inner, p, sensors.sigma(p.sample_time)).rms
    run = simulate(controller, discrete_model(p), random_track(p, 60.0, seed=4), sensors=SensorModel(p, sensors))
    sim = run.rms(skip_seconds=10.0)
    for got, half, want in ((sim.acc, sim.ci95_acc, pred.acc), (sim.defl, sim.ci95_defl, pred.defl),
                            (sim.force, sim.ci95_force, pred.force)):
        assert np.all(np.abs(got - want) <= half), (got, half, want)


def test_noisier_sensors_cost_ride_quality_and_estimation_accuracy():
    from railmpc_core.predict import predict_estimated

    p = load_params().with_overrides(speed=200.0)
    results = []
    for level in ("typical", "poor"):
        controller, sensors = estimated_controller("mpc", p, level)
        results.append(predict_estimated(controller.inner, p, sensors.sigma(p.sample_time)))
    assert results[1].rms.acc[0] > results[0].rms.acc[0]  # centre
    assert np.all(results[1].estimation_error > results[0].estimation_error)
