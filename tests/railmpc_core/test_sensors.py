"""The sensor model: what each sensor reads from the plant, its noise, and the sensor file's validation."""

import math

import numpy as np
import pytest
from railmpc_core.errors import ConfigError
from railmpc_core.params import load_params
from railmpc_core.plant import Plant
from railmpc_core.sensors import CATALOGUE, SensorModel, load_sensors, sensor_matrices, sensors_from_mapping
from railmpc_core.vehicle import I_BOGIE_VEL_L, I_BOGIE_VEL_R, continuous_model, discrete_model, discretise

DEFAULT_SET = (
    "body_leading_accel", "body_trailing_accel", "bogie_leading_accel", "bogie_trailing_accel",
    "secondary_leading_deflection", "secondary_trailing_deflection",
)


def test_the_default_set_is_body_and_bogie_accelerometers_at_each_end_and_both_deflections():
    config = load_sensors()
    assert config.names == DEFAULT_SET and config.level == "typical" and config.accelerometer_bias == 0.0
    assert set(config.levels) == {"ideal", "typical", "poor"}


def test_body_accelerometers_and_deflections_read_what_the_plant_reports():
    # Reference: the plant's own outputs y[k] = C x[k] + D1u u[k-1] (railmpc_core.measurement).
    p = load_params()
    plant = Plant(discrete_model(p), x0=np.linspace(-0.01, 0.01, 10))
    plant.u_prev = np.array([1500.0, -800.0])
    m = plant.measure()
    names = ("body_centre_accel", "body_leading_accel", "body_trailing_accel", "secondary_leading_deflection",
             "secondary_trailing_deflection")
    h = sensor_matrices(p, names)
    assert h.Hx @ plant.x + h.Hu @ plant.u_prev == pytest.approx(m[10:], rel=1e-12)
    assert not h.Hw.any()


def test_a_bogie_accelerometer_reads_the_bogie_velocity_derivative_including_the_track_velocity():
    # Reference: the bogie velocity after a very short zero-order-hold step, differenced.
    p = load_params()
    x, u, w = np.linspace(-0.01, 0.01, 10), np.array([2000.0, 500.0]), np.array([0.02, -0.01])
    step = discretise(continuous_model(p), 1e-7)
    rate = (step.A @ x + step.B1 @ w + step.B2 @ u - x) / 1e-7
    h = sensor_matrices(p, ("bogie_leading_accel", "bogie_trailing_accel"))
    assert h.Hx @ x + h.Hu @ u + h.Hw @ w == pytest.approx(rate[[I_BOGIE_VEL_L, I_BOGIE_VEL_R]], rel=1e-5)
    assert h.Hw[0, 0] > 0 and h.Hw[1, 1] > 0  # the primary damper passes the track velocity through


def test_each_reading_has_the_noise_of_its_density_sampled_at_dt():
    # sigma = rho / sqrt(2 dt): white noise of one-sided density rho band-limited to the Nyquist frequency.
    p = load_params()
    config = load_sensors().with_level("poor")
    sensors = SensorModel(p, config)
    zero = np.zeros(10), np.zeros(2), np.zeros(2)
    readings = np.array([sensors.read(*zero) for _ in range(20000)])
    expected = np.array([3e-3] * 4 + [1e-5] * 2) / math.sqrt(2 * p.sample_time)
    assert readings.std(axis=0) == pytest.approx(expected, rel=0.03)  # 20000 samples: ~0.5 % standard error
    assert abs(np.corrcoef(readings[:, 0], readings[:, 1])[0, 1]) < 0.05


def test_the_noise_stream_is_seeded_and_restarts_on_reset():
    p, config = load_params(), load_sensors()
    sensors = SensorModel(p, config)
    zero = np.zeros(10), np.zeros(2), np.zeros(2)
    first = [sensors.read(*zero) for _ in range(3)]
    sensors.reset()
    assert np.array_equal(first, [sensors.read(*zero) for _ in range(3)])
    from dataclasses import replace

    other = SensorModel(p, replace(config, seed=config.seed + 1))
    assert not np.array_equal(first[0], other.read(*zero))


def test_an_accelerometer_bias_offsets_the_accelerometers_only():
    from dataclasses import replace

    p = load_params()
    config = replace(load_sensors().with_level("ideal"), accelerometer_bias=0.05)
    reading = SensorModel(p, config).read(np.zeros(10), np.zeros(2), np.zeros(2))
    assert reading.tolist() == [0.05] * 4 + [0.0] * 2


def good_file():
    return {
        "sensors": list(DEFAULT_SET), "noise": "typical", "seed": 2,
        "accelerometer_bias": {"value": 0.0, "unit": "m/s^2"},
        "levels": {"typical": {"accelerometer": 1e-4, "deflection": {"value": 1e-6}}},
    }


@pytest.mark.parametrize(
    "change, message",
    [
        ({"sensors": ["body_leading_accel", "wheel_accel"]}, "unknown sensor 'wheel_accel'"),
        ({"sensors": ["body_leading_accel", "body_leading_accel"]}, "distinct names"),
        ({"seed": True}, "seed = True"),
        ({"noise": "awful"}, "unknown noise level 'awful'"),
        ({"levels": {"typical": {"accelerometer": -1.0, "deflection": 0.0}}}, "levels.typical.accelerometer = -1.0"),
        ({"levels": {"typical": {"accelerometer": "loud", "deflection": 0.0}}}, "'loud' is not a number"),
        ({"accelerometer_bias": float("nan")}, "accelerometer_bias = nan"),
    ],
)
def test_a_bad_sensor_file_is_one_error_naming_the_value_and_the_file(change, message):
    with pytest.raises(ConfigError, match="sensors.yaml") as err:
        sensors_from_mapping({**good_file(), **change}, "my/sensors.yaml")
    assert message in str(err.value)


def test_every_catalogue_sensor_has_a_frame():
    assert all(frame for _, frame in CATALOGUE.values())
    assert len({frame for _, frame in CATALOGUE.values()}) == len(CATALOGUE)
