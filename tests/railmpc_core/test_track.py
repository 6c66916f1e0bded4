"""Track input: the PSD convention, the delay, reproducibility, deterministic features, CSV."""

import math

import numpy as np
import pytest
from railmpc_core.errors import ConfigError
from railmpc_core.params import load_params
from railmpc_core.track import (
    cosine_feature_track,
    csv_track,
    gradient_track,
    make_track,
    random_track,
    white_noise_intensity,
)


def test_white_noise_intensity_is_reference_value():
    # docs/vehicle.md, "Track input": W = 2 pi^2 Ar V = 2.714e-4 m^2/s, one-sided velocity PSD (2 pi)^2 Ar V = 5.43e-4.
    p = load_params()
    assert white_noise_intensity(p) == pytest.approx(2.714e-4, rel=1e-3)
    assert 2 * white_noise_intensity(p) == pytest.approx(5.43e-4, rel=1e-3)


def test_sample_variance_is_w_over_dt():
    p = load_params()
    track = random_track(p, 1000.0, seed=3)  # 1e6 samples: relative std of the variance sqrt(2/n) = 0.14 %
    expected = white_noise_intensity(p) / p.sample_time  # docs/vehicle.md, "Track input": std 0.52 m/s
    assert math.sqrt(expected) == pytest.approx(0.52, abs=0.005)
    assert np.var(track.leading) == pytest.approx(expected, rel=0.01)
    assert abs(np.mean(track.leading)) < 4 * math.sqrt(expected / len(track))


def test_random_track_is_white():
    track = random_track(load_params(), 200.0, seed=4)
    x = track.leading
    for lag in (1, 2, 10, 345):
        rho = np.dot(x[:-lag], x[lag:]) / np.dot(x, x)
        assert abs(rho) < 5 / math.sqrt(len(x)), lag


def test_trailing_is_leading_delayed_by_345_samples():
    p = load_params()
    track = random_track(p, 5.0, seed=1)
    n = p.delay_samples
    assert n == 345
    np.testing.assert_array_equal(track.trailing[n:], track.leading[:-n])
    assert np.all(track.trailing[:n] != 0.0)  # the trailing wheel starts on track, not on zeros


def test_seeded_and_reproducible():
    p = load_params()
    a, b, c = random_track(p, 2.0, 7), random_track(p, 2.0, 7), random_track(p, 2.0, 8)
    np.testing.assert_array_equal(a.leading, b.leading)
    assert not np.array_equal(a.leading, c.leading)


def displacement(velocity, dt):
    return np.concatenate([[0.0], np.cumsum(velocity) * dt])


def test_gradient_is_a_velocity_step_of_v_times_grade():
    p = load_params()
    track = gradient_track(p, 3.0, grade=0.01, start=1.0)
    k0 = 1000
    assert np.all(track.leading[: k0 - 1] == 0.0)
    np.testing.assert_allclose(track.leading[k0 + 1 :], 0.01 * 55.0, rtol=1e-9)
    np.testing.assert_allclose(track.trailing[k0 + 345 + 1 :], 0.55, rtol=1e-9)
    assert np.all(track.trailing[: k0 + 345 - 1] == 0.0)


@pytest.mark.parametrize("crest", [False, True])
def test_cosine_feature_integrates_to_its_profile(crest):
    p = load_params()
    depth, wavelength = 0.02, 20.0
    track = cosine_feature_track(p, 3.0, depth, wavelength, start=1.0, crest=crest)
    z = displacement(track.leading, p.sample_time)
    sign = 1.0 if crest else -1.0
    extreme = z.max() if crest else z.min()
    assert extreme == pytest.approx(sign * depth, rel=1e-5)  # samples 55 mm apart miss the exact bottom
    assert z[-1] == pytest.approx(0.0, abs=1e-12)  # back on the level after one wavelength
    k_mid = int(round((1.0 + wavelength / 2 / 55.0) / p.sample_time))
    assert z[k_mid] == pytest.approx(sign * depth, rel=1e-3)


def test_csv_profile_round_trip(tmp_path):
    p = load_params()
    s = np.linspace(0.0, 200.0, 401)
    z = 0.005 * np.sin(2 * np.pi * s / 50.0)
    path = tmp_path / "track.csv"
    path.write_text(
        "distance_m,vertical_position_m\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(s, z, strict=True))
    )
    track = csv_track(p, 3.0, path)
    positions = displacement(track.leading, p.sample_time)
    t = np.arange(len(positions)) * p.sample_time
    np.testing.assert_allclose(positions, np.interp(55.0 * t, s, z) - z[0], atol=1e-12)
    assert make_track(f"csv:{path}", p, 3.0, 0).description.startswith("measured profile")


@pytest.mark.parametrize(
    "text, message",
    [
        ("0,0\n1,abc\n", ":2: expected two numbers"),
        ("0,0\n1\n", ":2: expected two finite numbers"),
        ("0,0\n1,nan\n", ":2: expected two finite numbers"),
        ("0,0\n2,0\n1,0\n", ":3: distance 1.0 m is not greater than the previous 2.0 m"),
        ("0,0\n", "needs at least two rows"),
    ],
)
def test_csv_errors_name_the_line(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        csv_track(load_params(), 1.0, path)
    assert str(err.value).startswith(str(path)) and message in str(err.value)


def test_bad_track_specs():
    p = load_params()
    with pytest.raises(ConfigError, match="--track: unknown track 'bumpy'"):
        make_track("bumpy", p, 1.0, 0)
    with pytest.raises(ConfigError, match="cannot read track CSV"):
        make_track("csv:/no/such/file.csv", p, 1.0, 0)
    with pytest.raises(ConfigError, match="duration = -1.0 s must be positive"):
        random_track(p, -1.0, 0)
