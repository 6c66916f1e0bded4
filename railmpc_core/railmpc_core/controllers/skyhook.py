"""Skyhook damping over each bogie: U_i = -c v_i, v_i the absolute body velocity above bogie i.

Ideal: v_i from the state, v_l = Z3c' + lv theta', v_r = Z3c' - lv theta'.
Practical (the paper's "classical" controller): v_i estimated from the body accelerometer over bogie
i by a leaky integrator 1/(s + wc), wc = 2 pi fc, which keeps the quasi-static response to
deterministic track features (gradients) small. Discretised exactly for a sample-held input:
v[k+1] = phi v[k] + (1 - phi)/wc a[k], phi = exp(-wc dt), a[k] the accelerometer reading at t_k.
"""

from __future__ import annotations

import math

import numpy as np

from railmpc_core.controllers.base import LinearController
from railmpc_core.errors import ConfigError
from railmpc_core.measurement import ACCELERATIONS, N_MEASUREMENTS
from railmpc_core.vehicle import I_BODY_VEL, I_PITCH_RATE, N_INPUTS

DEFAULT_GAIN = 80e3  # N s/m per end
DEFAULT_CORNER = 0.1  # Hz


def _check(name: str, value: float, source: str, allow_zero: bool = False) -> float:
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise ConfigError(f"{source}: {name} = {value!r} must be {'non-negative' if allow_zero else 'positive'}")
    return float(value)


def ideal_skyhook(gain: float, half_bogie_spacing: float, source: str = "skyhook") -> LinearController:
    """U_i = -gain * (Z3c' +/- lv theta'), gain in N s/m per end."""
    c = _check("skyhook gain", gain, source, allow_zero=True)
    d = np.zeros((N_INPUTS, N_MEASUREMENTS))
    d[0, I_BODY_VEL], d[0, I_PITCH_RATE] = -c, -c * half_bogie_spacing
    d[1, I_BODY_VEL], d[1, I_PITCH_RATE] = -c, c * half_bogie_spacing
    return LinearController.static("skyhook-ideal", d)


def practical_skyhook(gain: float, corner_hz: float, dt: float, source: str = "skyhook") -> LinearController:
    """U_i = -gain * v_i, v_i the accelerometer over bogie i through 1/(s + 2 pi corner_hz)."""
    c = _check("skyhook gain", gain, source, allow_zero=True)
    wc = 2.0 * math.pi * _check("skyhook corner frequency", corner_hz, source)
    phi = math.exp(-wc * dt)
    acc = np.arange(N_MEASUREMENTS)[ACCELERATIONS]  # centre, leading, trailing
    bc = np.zeros((N_INPUTS, N_MEASUREMENTS))
    bc[0, acc[1]] = bc[1, acc[2]] = (1.0 - phi) / wc
    return LinearController(
        "skyhook-practical", Ac=phi * np.eye(2), Bc=bc, Cc=-c * np.eye(2), Dc=np.zeros((N_INPUTS, N_MEASUREMENTS))
    )
