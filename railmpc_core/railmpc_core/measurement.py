"""What a controller sees at sample k: the measurement vector m[k] = [x[k]; y[k]] (15 values, SI).

x[k] is the full state (for state feedback). y[k] = C x[k] + D1u u[k-1] are the sensor readings at
t_k, just before command k takes effect: body accelerations (centre, leading, trailing; m/s^2) and
secondary deflections (leading, trailing; m). The same y[k] is what the plant reports and what every
RMS in the project is computed from, so analysis, simulation and the ROS graph agree to the bit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from railmpc_core.vehicle import N_INPUTS, N_OUTPUTS, N_STATES, OUTPUT_NAMES, STATE_NAMES, DiscreteModel

MEASUREMENT_NAMES = STATE_NAMES + OUTPUT_NAMES
N_MEASUREMENTS = N_STATES + N_OUTPUTS
STATE = slice(0, N_STATES)
OUTPUTS = slice(N_STATES, N_MEASUREMENTS)
ACCELERATIONS = slice(N_STATES, N_STATES + 3)  # centre, leading, trailing
DEFLECTIONS = slice(N_STATES + 3, N_MEASUREMENTS)  # leading, trailing


def measurement_matrices(model: DiscreteModel) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(Mx, Mu) with m[k] = Mx x[k] + Mu u[k-1]: Mx = [I; C], Mu = [0; D1u]."""
    mx = np.vstack([np.eye(N_STATES), model.C])
    mu = np.vstack([np.zeros((N_STATES, N_INPUTS)), model.D1u])
    assert mx.shape == (N_MEASUREMENTS, N_STATES) and model.C.shape[0] == N_OUTPUTS
    return mx, mu
