"""The sensors a vehicle has: which ones, what each reads from the plant, and its noise.

Each reading at t_k is a row of the plant with the inputs held over the sample that ended at t_k::

    s[k] = Hx x[k] + Hu u[k-1] + Hw w[k-1] + b + v[k],    v[k] ~ N(0, diag(sigma^2))

Body accelerometers read Z3i'' (rows of C, D1u); bogie accelerometers read Z1i'' = A_i x + B2_i u + B1_i w
(the primary damper passes the track velocity straight through, hence Hw); deflection transducers read
Z3i - Z1i. A noise density rho (one-sided, in the sensor's unit per sqrt(Hz)) sampled at dt gives
sigma = rho / sqrt(2 dt) (white noise band-limited to the Nyquist frequency 1/(2 dt)). b is the optional
accelerometer bias (m/s^2, every accelerometer). The set and the levels are YAML (data/sensors.yaml).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from railmpc_core.arrays import Matrix, Vector
from railmpc_core.errors import ConfigError
from railmpc_core.params import VehicleParams, read_yaml
from railmpc_core.vehicle import (
    I_BOGIE_VEL_L,
    I_BOGIE_VEL_R,
    N_DISTURBANCES,
    N_INPUTS,
    N_STATES,
    continuous_model,
)

NOISE_LEVELS = ("ideal", "typical", "poor")
ACCELEROMETER, DEFLECTION = "accelerometer", "deflection"
# name -> (kind, the frame it sits on: the Imu frame_id or the JointState joint name)
CATALOGUE: dict[str, tuple[str, str]] = {
    "body_centre_accel": (ACCELEROMETER, "body_centre"),
    "body_leading_accel": (ACCELEROMETER, "body_leading"),
    "body_trailing_accel": (ACCELEROMETER, "body_trailing"),
    "bogie_leading_accel": (ACCELEROMETER, "bogie_leading"),
    "bogie_trailing_accel": (ACCELEROMETER, "bogie_trailing"),
    "secondary_leading_deflection": (DEFLECTION, "leading_secondary"),
    "secondary_trailing_deflection": (DEFLECTION, "trailing_secondary"),
}
UNITS = {ACCELEROMETER: "m/s^2", DEFLECTION: "m"}


@dataclass(frozen=True)
class SensorConfig:
    """The sensor set (names from CATALOGUE, in reading order), the noise densities per kind, bias, seed."""

    names: tuple[str, ...]
    densities: dict[str, float]  # kind -> rho, (m/s^2)/sqrt(Hz) or m/sqrt(Hz)
    level: str
    seed: int
    accelerometer_bias: float = 0.0  # m/s^2
    levels: dict[str, dict[str, float]] | None = None  # every level of the file, for with_level

    def kinds(self) -> tuple[str, ...]:
        return tuple(CATALOGUE[n][0] for n in self.names)

    def frames(self) -> tuple[str, ...]:
        return tuple(CATALOGUE[n][1] for n in self.names)

    def sigma(self, dt: float) -> Vector:
        """Standard deviation of one reading per sensor, sigma = rho / sqrt(2 dt), in the sensor's unit."""
        return np.array([self.densities[k] for k in self.kinds()]) / math.sqrt(2.0 * dt)

    def bias(self) -> Vector:
        return np.array([self.accelerometer_bias if k == ACCELEROMETER else 0.0 for k in self.kinds()])

    def with_level(self, level: str, source: str = "--sensor-noise") -> SensorConfig:
        """The same set at another noise level of the file (ideal | typical | poor)."""
        if self.levels is None or level not in self.levels:
            known = ", ".join(self.levels or {})
            raise ConfigError(f"{source}: unknown noise level '{level}' (expected one of: {known})")
        return replace(self, densities=dict(self.levels[level]), level=level)


@dataclass(frozen=True)
class SensorMatrices:
    """s[k] = Hx x[k] + Hu u[k-1] + Hw w[k-1] (noise-free part), one row per sensor."""

    Hx: Matrix
    Hu: Matrix
    Hw: Matrix


def sensor_matrices(p: VehicleParams, names: tuple[str, ...]) -> SensorMatrices:
    """The rows of each sensor from the continuous model (accelerations are instantaneous, so exact)."""
    cm = continuous_model(p)
    rows: dict[str, tuple[Vector, Vector, Vector]] = {}
    zero_w = np.zeros(N_DISTURBANCES)
    for i, place in enumerate(("centre", "leading", "trailing")):
        rows[f"body_{place}_accel"] = (cm.C[i], cm.D1u[i], zero_w)
    for place, i_vel in (("leading", I_BOGIE_VEL_L), ("trailing", I_BOGIE_VEL_R)):
        rows[f"bogie_{place}_accel"] = (cm.A[i_vel], cm.B2[i_vel], cm.B1[i_vel])
    for i, place in enumerate(("leading", "trailing")):
        rows[f"secondary_{place}_deflection"] = (cm.C[3 + i], cm.D1u[3 + i], zero_w)
    hx = np.array([rows[n][0] for n in names]).reshape(len(names), N_STATES)
    hu = np.array([rows[n][1] for n in names]).reshape(len(names), N_INPUTS)
    hw = np.array([rows[n][2] for n in names]).reshape(len(names), N_DISTURBANCES)
    return SensorMatrices(hx, hu, hw)


class SensorModel:
    """Readings s[k] of the sensor set for the plant's x[k], u[k-1], w[k-1], with seeded noise."""

    def __init__(self, p: VehicleParams, config: SensorConfig) -> None:
        self.config = config
        self.matrices = sensor_matrices(p, config.names)
        self.sigma = config.sigma(p.sample_time)
        self.offset = config.bias()
        self.reset()

    def reset(self) -> None:
        """Restart the noise stream at the configured seed."""
        self.rng = np.random.default_rng(self.config.seed)

    def read(self, x: Vector, u_prev: Vector, w_prev: Vector) -> Vector:
        """s[k] (see the module docstring): one standard normal per sensor drawn per call, in set order."""
        h = self.matrices
        noise = self.rng.standard_normal(len(self.sigma)) * self.sigma
        s: Vector = h.Hx @ x + h.Hu @ u_prev + h.Hw @ w_prev + self.offset + noise
        return s


def _number(entry: Any, what: str, source: str, allow_negative: bool = False) -> float:
    raw = entry.get("value") if isinstance(entry, dict) else entry
    try:
        if isinstance(raw, bool) or raw is None:
            raise TypeError
        value = float(raw)
    except (TypeError, ValueError):
        raise ConfigError(f"{source}: {what} = {raw!r} is not a number") from None
    if not math.isfinite(value) or (value < 0 and not allow_negative):
        raise ConfigError(f"{source}: {what} = {raw!r} must be finite{'' if allow_negative else ' and >= 0'}")
    return value


def _levels(data: Any, source: str) -> dict[str, dict[str, float]]:
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"{source}: 'levels' must map level names to accelerometer/deflection densities")
    out: dict[str, dict[str, float]] = {}
    for level, entry in data.items():
        if not isinstance(entry, dict) or set(entry) != {ACCELEROMETER, DEFLECTION}:
            raise ConfigError(f"{source}: level '{level}' needs exactly 'accelerometer' and 'deflection'")
        out[str(level)] = {k: _number(entry[k], f"levels.{level}.{k}", source) for k in (ACCELEROMETER, DEFLECTION)}
    return out


def sensors_from_mapping(data: Any, source: str) -> SensorConfig:
    """Validate a parsed sensor file (data/sensors.yaml shows every key); `source` names it in errors."""
    keys = {"sensors", "noise", "seed", "accelerometer_bias", "levels"}
    if not isinstance(data, dict) or set(data) != keys:
        got = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise ConfigError(f"{source}: expected the keys {', '.join(sorted(keys))}, got {got}")
    names = data["sensors"]
    if not isinstance(names, list) or not names or len(set(names)) != len(names):
        raise ConfigError(f"{source}: 'sensors' must be a non-empty list of distinct names, got {names!r}")
    for name in names:
        if name not in CATALOGUE:
            raise ConfigError(f"{source}: unknown sensor '{name}' (expected one of: {', '.join(CATALOGUE)})")
    seed = data["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{source}: seed = {seed!r} must be a non-negative integer")
    levels = _levels(data["levels"], source)
    config = SensorConfig(tuple(names), {}, "", seed, _number(data["accelerometer_bias"], "accelerometer_bias",
                                                             source, allow_negative=True), levels)
    return config.with_level(str(data["noise"]), f"{source}: noise")


def load_sensors(path: str | Path | None = None) -> SensorConfig:
    """Load and validate a sensor file; None loads the shipped default (data/sensors.yaml)."""
    data, source = read_yaml(path, "data/sensors.yaml", "sensor")
    return sensors_from_mapping(data, source)
