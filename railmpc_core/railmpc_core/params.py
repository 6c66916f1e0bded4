"""Vehicle parameters: loading, validation, and the series-to-parallel airspring conversion.

The parameter file is YAML, one key per quantity, each either ``{value: v, unit: u, source: s}`` or a
bare number, in SI units. Every key is required and no other key is allowed.

The airspring is given in series form (bag stiffness Ksz in series with the reservoir stiffness Krz
and orifice damping Crz in parallel). Its impedance equals that of the paper's parallel form (a spring
Ks in parallel with a series spring Kr / damper Cs) exactly when::

    Ks = Ksz*Krz/(Ksz+Krz),  Kr = Ksz^2/(Ksz+Krz),  Cs = Crz*Ksz^2/(Ksz+Krz)^2
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from railmpc_core.errors import ConfigError


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of the side-view vehicle, SI units."""

    body_mass: float  # mv, kg
    body_pitch_inertia: float  # Iv, kg m^2
    bogie_mass: float  # mb, kg
    half_bogie_spacing: float  # lv, m
    airspring_bag_stiffness: float  # Ksz, N/m (series form)
    airspring_reservoir_stiffness: float  # Krz, N/m (series form)
    airspring_orifice_damping: float  # Crz, N s/m (series form)
    primary_stiffness: float  # kp per bogie, N/m
    primary_damping: float  # cp per bogie, N s/m
    speed: float  # V, m/s
    track_roughness: float  # Ar, m (S(n) = Ar/n^2)
    sample_time: float  # dt, s

    @property
    def secondary_stiffness(self) -> float:
        """Ks = Ksz*Krz/(Ksz+Krz), N/m: the spring between body and bogie (parallel form)."""
        ksz, krz = self.airspring_bag_stiffness, self.airspring_reservoir_stiffness
        return ksz * krz / (ksz + krz)

    @property
    def relaxation_stiffness(self) -> float:
        """Kr = Ksz^2/(Ksz+Krz), N/m: the spring from the body to the internal node Z2."""
        ksz, krz = self.airspring_bag_stiffness, self.airspring_reservoir_stiffness
        return ksz**2 / (ksz + krz)

    @property
    def relaxation_damping(self) -> float:
        """Cs = Crz*Ksz^2/(Ksz+Krz)^2, N s/m: the damper from node Z2 to the bogie."""
        ksz, krz = self.airspring_bag_stiffness, self.airspring_reservoir_stiffness
        return self.airspring_orifice_damping * ksz**2 / (ksz + krz) ** 2

    @property
    def delay(self) -> float:
        """Leading-to-trailing wheel delay tau = 2 lv / V, s."""
        return 2.0 * self.half_bogie_spacing / self.speed

    @property
    def delay_samples(self) -> int:
        """The delay in whole samples at dt (rounded to nearest)."""
        return int(round(self.delay / self.sample_time))

    @property
    def fingerprint(self) -> str:
        """8 hex digits identifying these values (SHA-256 of every field's repr): equal sets, equal prints."""
        text = ";".join(f"{f.name}={getattr(self, f.name)!r}" for f in fields(self))
        return hashlib.sha256(text.encode()).hexdigest()[:8]

    def with_overrides(self, source: str = "override", **values: float | None) -> VehicleParams:
        """A copy with the given (non-None) values replaced and validated, e.g. ``speed=40.0``."""
        given = {k: v for k, v in values.items() if v is not None}
        for key, value in given.items():
            _check_value(key, value, source)
        return replace(self, **given)


_NAMES = tuple(f.name for f in fields(VehicleParams))

# What the model is valid for and its numerics handle: (lowest, highest) value, SI units. Wide around a
# rail vehicle (docs/vehicle.md, "Parameters"); beyond them the model's sums overflow (a mass of 1e308) or
# its delay line does not fit in memory (lv 1e6 m, dt 1e-9 s: 2 lv / (V dt) samples).
RANGES: dict[str, tuple[float, float]] = {
    "body_mass": (1e2, 1e7),  # kg
    "body_pitch_inertia": (1e2, 1e10),  # kg m^2
    "bogie_mass": (1e1, 1e6),  # kg
    "half_bogie_spacing": (0.1, 100.0),  # m
    "airspring_bag_stiffness": (1e2, 1e10),  # N/m
    "airspring_reservoir_stiffness": (1e2, 1e10),  # N/m
    "airspring_orifice_damping": (1.0, 1e9),  # N s/m
    "primary_stiffness": (1e2, 1e11),  # N/m
    "primary_damping": (1.0, 1e9),  # N s/m
    "speed": (0.1, 200.0),  # m/s
    "track_roughness": (1e-15, 1e-2),  # m
    "sample_time": (1e-5, 0.1),  # s
}


def _check_value(key: str, value: Any, source: str) -> float:
    if key not in _NAMES:
        raise ConfigError(f"{source}: unknown parameter '{key}' (expected one of: {', '.join(_NAMES)})")
    # YAML 1.1 reads "1e6" (no dot, no exponent sign) as a string: accept any text float() reads.
    try:
        if isinstance(value, bool):
            raise TypeError
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{source}: parameter '{key}' = {value!r} is not a number") from None
    if not math.isfinite(number):
        raise ConfigError(f"{source}: parameter '{key}' = {value!r} is not finite")
    if number <= 0.0:
        raise ConfigError(f"{source}: parameter '{key}' = {value!r} must be positive")
    low, high = RANGES[key]
    if not low <= number <= high:
        raise ConfigError(f"{source}: parameter '{key}' = {value!r} is outside [{low:g}, {high:g}] (SI units)")
    return number


def params_from_mapping(data: Any, source: str) -> VehicleParams:
    """Validate a parsed parameter mapping (see the module docstring); `source` names it in errors."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of parameter names to values, got {type(data).__name__}")
    values: dict[str, float] = {}
    for key, entry in data.items():
        raw = entry.get("value") if isinstance(entry, dict) else entry
        if isinstance(entry, dict) and "value" not in entry:
            raise ConfigError(f"{source}: parameter '{key}' has no 'value' field")
        values[str(key)] = _check_value(str(key), raw, source)
    missing = [name for name in _NAMES if name not in values]
    if missing:
        raise ConfigError(f"{source}: missing parameter(s): {', '.join(missing)}")
    return VehicleParams(**values)


def read_yaml(path: str | Path | None, shipped: str, what: str) -> tuple[Any, str]:
    """The YAML document of `path` (None: the package's data file `shipped`) and the name of its source; a
    ConfigError naming the file when it cannot be read, is not UTF-8 or is not valid YAML."""
    if path is None:
        text, source = resources.files("railmpc_core").joinpath(shipped).read_text(), f"railmpc_core/{shipped}"
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{source}: cannot read {what} file ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{source}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        return yaml.safe_load(text), source
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML ({exc})") from None


def load_params(path: str | Path | None = None) -> VehicleParams:
    """Load and validate a parameter file; None loads the default set shipped with the package."""
    data, source = read_yaml(path, "data/vehicle.yaml", "parameter")
    return params_from_mapping(data, source)
