"""The passive vehicle: no actuator force."""

from __future__ import annotations

import numpy as np

from railmpc_core.controllers.base import LinearController
from railmpc_core.measurement import N_MEASUREMENTS
from railmpc_core.vehicle import N_INPUTS


def passive() -> LinearController:
    """u[k] = 0."""
    return LinearController.static("passive", np.zeros((N_INPUTS, N_MEASUREMENTS)))
