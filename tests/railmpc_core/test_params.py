"""Parameter file: the shipped default set, the parallel-form conversion, and every validation error."""

import math
from pathlib import Path

import pytest
import yaml
from railmpc_core.errors import ConfigError
from railmpc_core.params import load_params, params_from_mapping


def default_mapping() -> dict:
    text = (Path(__file__).parents[2] / "railmpc_core/railmpc_core/data/vehicle.yaml").read_text()
    return yaml.safe_load(text)


def test_default_set_is_docs_vehicle_md():
    # Values from docs/vehicle.md, table "Parameters".
    p = load_params()
    assert (p.body_mass, p.body_pitch_inertia, p.bogie_mass, p.half_bogie_spacing) == (38000.0, 2.31e6, 2500.0, 9.5)
    assert (p.airspring_bag_stiffness, p.airspring_reservoir_stiffness) == (1.016e6, 0.508e6)
    assert p.airspring_orifice_damping == 64.11e3
    assert (p.primary_stiffness, p.primary_damping) == (9.87e6, 101.48e3)
    assert (p.speed, p.track_roughness, p.sample_time) == (55.0, 2.5e-7, 0.001)


def test_every_default_value_has_unit_and_source():
    for key, entry in default_mapping().items():
        assert entry.get("unit") and entry.get("source"), key


def test_parallel_airspring_matches_reference_conversion():
    # docs/vehicle.md, "Airspring": Ks = 0.3387e6 N/m, Kr = 0.6773e6 N/m, Cs = 28.49e3 N s/m.
    p = load_params()
    assert p.secondary_stiffness == pytest.approx(0.3387e6, rel=2e-4)
    assert p.relaxation_stiffness == pytest.approx(0.6773e6, rel=2e-4)
    assert p.relaxation_damping == pytest.approx(28.49e3, rel=2e-4)


def test_delay_is_two_lv_over_v_in_samples():
    p = load_params()
    assert p.delay == pytest.approx(2 * 9.5 / 55)
    assert p.delay_samples == 345
    assert p.with_overrides(speed=38.0).delay_samples == round(19.0 / 38.0 / 0.001)


def test_bare_numbers_and_yaml11_exponents_are_accepted():
    data = {k: v["value"] for k, v in default_mapping().items()}
    data["body_pitch_inertia"] = "2.31e6"  # YAML 1.1 reads this as a string
    assert params_from_mapping(data, "test").body_pitch_inertia == 2.31e6


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.pop("bogie_mass"), "missing parameter(s): bogie_mass"),
        (lambda d: d.update(bogie_mass={"value": -1.0}), "'bogie_mass' = -1.0 must be positive"),
        (lambda d: d.update(primary_stiffness={"value": 0.0}), "'primary_stiffness' = 0.0 must be positive"),
        (lambda d: d.update(primary_damping={"value": math.nan}), "'primary_damping' = nan is not finite"),
        (lambda d: d.update(speed={"value": math.inf}), "'speed' = inf is not finite"),
        (lambda d: d.update(bogey_mass={"value": 1.0}), "unknown parameter 'bogey_mass'"),
        (lambda d: d.update(body_mass={"value": "heavy"}), "'body_mass' = 'heavy' is not a number"),
        (lambda d: d.update(body_mass={"unit": "kg"}), "'body_mass' has no 'value' field"),
        (lambda d: d.update(body_mass={"value": True}), "'body_mass' = True is not a number"),
    ],
)
def test_validation_errors_name_the_value_and_the_file(tmp_path, edit, message):
    data = default_mapping()
    edit(data)
    path = tmp_path / "vehicle.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_params(path)
    assert str(err.value).startswith(str(path))
    assert message in str(err.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read parameter file"):
        load_params(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("body_mass: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_params(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_params(bad)


def test_override_is_validated():
    with pytest.raises(ConfigError, match="--speed: parameter 'speed' = -3.0 must be positive"):
        load_params().with_overrides("--speed", speed=-3.0)
