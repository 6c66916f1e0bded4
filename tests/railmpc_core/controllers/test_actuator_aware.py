"""The actuator-aware LMI-MPC gain: the lag in the design model, its internal force model, what it buys."""

from dataclasses import replace

import numpy as np
import pytest
from railmpc_core.actuated import Actuated
from railmpc_core.actuator import parse_actuator
from railmpc_core.controllers.actuator_aware import actuator_aware_mpc
from railmpc_core.controllers.factory import ControllerOptions, make_controller
from railmpc_core.controllers.mpc import MpcConfig
from railmpc_core.errors import ConfigError
from railmpc_core.measurement import STATE
from railmpc_core.params import load_params
from railmpc_core.plant import Plant
from railmpc_core.predict import predict_rms
from railmpc_core.track import make_track
from railmpc_core.vehicle import discrete_model

P = load_params()


def test_a_lag_far_above_the_sample_rate_gives_back_the_plain_gain():
    # reference: the LMI-MPC's own central gain F_inf (railmpc_core.lmi.oracle on the vehicle alone)
    plain = make_controller("mpc", P, ControllerOptions(mpc=MpcConfig()))
    aware = actuator_aware_mpc(P, MpcConfig(), parse_actuator("lag:1e6"))  # exp(-2 pi 1e6 dt) = 0: no lag
    assert aware.Dc[:, STATE] == pytest.approx(plain.oracle_gain, rel=1e-6, abs=1e-6 * np.abs(plain.oracle_gain).max())


def test_its_force_model_follows_the_actuators():
    spec = replace(parse_actuator("lag:20"), resolution=0.0)
    loop = Actuated(actuator_aware_mpc(P, MpcConfig(), spec), spec, P.sample_time)
    loop.reset()
    plant, w = Plant(discrete_model(P)), make_track("random", P, 1.0, 2).inputs()
    for wk in w:
        plant.advance(loop.step(plant.measure()), wk)
        assert loop.controller._c == pytest.approx(loop.actuator.force, rel=1e-9, abs=1e-6)


def test_it_pays_off_behind_a_10_hz_lag():
    """The decision: behind lag:10 the plain gain loses ~48 % on the centre acceleration; the aware one not."""
    lag = parse_actuator("lag:10,resolution=0")
    ideal = predict_rms(make_controller("mpc", P).linear_form(), P).to_json()["acc_pctg"]["centre"]
    plain = predict_rms(make_controller("mpc", P).linear_form(), P, lag).to_json()["acc_pctg"]["centre"]
    aware = predict_rms(actuator_aware_mpc(P, MpcConfig(), lag), P, lag).to_json()["acc_pctg"]["centre"]
    assert plain > 1.3 * ideal and aware < 1.02 * ideal


@pytest.mark.parametrize(
    "spec, config, message",
    [("ideal", MpcConfig(), "needs a first-order lag"), ("lag:20,delay=2", MpcConfig(), "without delay"),
     ("lag:20,order=2", MpcConfig(), "first-order"), ("lag:20", MpcConfig(u_max=6e4), "constraints")],
)
def test_what_it_cannot_design_for_is_refused(spec, config, message):
    with pytest.raises(ConfigError, match=message):
        actuator_aware_mpc(P, config, parse_actuator(spec))
