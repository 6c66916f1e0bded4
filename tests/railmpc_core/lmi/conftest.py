"""Shared fixtures for the LMI tests: the default vehicle, its model and a set of closed-loop states."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from railmpc_core.lmi.config import LmiConfig
from railmpc_core.lmi.oracle import hinf_oracle
from railmpc_core.lmi.solver import LmiMpcSolver
from railmpc_core.lmi.weights import Weights, performance_output
from railmpc_core.measurement import STATE
from railmpc_core.params import load_params
from railmpc_core.plant import Plant
from railmpc_core.track import random_track, white_noise_intensity
from railmpc_core.vehicle import discrete_model


@pytest.fixture(scope="session")
def params():
    return load_params()


@pytest.fixture(scope="session")
def model(params):
    return discrete_model(params)


@pytest.fixture(scope="session")
def w_variance(params):
    return white_noise_intensity(params) / params.sample_time


@pytest.fixture(scope="session")
def state_cov(model, w_variance):
    """Stationary state covariance of the oracle closed loop on white track velocity (delay ignored)."""
    oracle = hinf_oracle(model, performance_output(model, Weights()), 1000.0)
    acl = model.A + model.B2 @ oracle.F
    return scipy.linalg.solve_discrete_lyapunov(acl, w_variance * model.B1 @ model.B1.T)


def draw_states(cov: np.ndarray, n: int, seed: int, scale: float = 1.0) -> list[np.ndarray]:
    chol = np.linalg.cholesky(cov)
    rng = np.random.default_rng(seed)
    return [scale * chol @ rng.standard_normal(cov.shape[0]) for _ in range(n)]


@pytest.fixture(scope="session")
def unconstrained_solver(model, w_variance):
    return LmiMpcSolver(model, LmiConfig(), w_variance=w_variance)


@pytest.fixture(scope="session")
def binding_trajectory(params, model, w_variance):
    """40 consecutive states of a closed loop (F_inf, clipped) on the random track (seed 1) where the certificate
    fails with u_max = 60 kN, defl_max = 60 mm."""
    solver = LmiMpcSolver(model, LmiConfig(u_max=60e3, defl_max=0.06, use_tracking=False), w_variance=w_variance)
    w = random_track(params, 1.5, seed=1).inputs()
    plant, out = Plant(model), []
    for k in range(len(w)):
        x = plant.measure()[STATE].copy()
        plant.advance(np.clip(solver.oracle.F @ x, -60e3, 60e3), w[k])
        if k > 1000 and solver.certified_alpha2(x) is None:
            out.append(x)
    assert len(out) > 40
    return out[:40]
