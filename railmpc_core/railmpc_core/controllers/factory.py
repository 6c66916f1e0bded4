"""Build a controller by name from options: the one place CLI, simulation and ROS nodes get one."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from railmpc_core.controllers.base import Controller
from railmpc_core.controllers.passive import passive
from railmpc_core.controllers.skyhook import DEFAULT_CORNER, DEFAULT_GAIN, ideal_skyhook, practical_skyhook
from railmpc_core.errors import ConfigError
from railmpc_core.params import VehicleParams

if TYPE_CHECKING:
    from railmpc_core.controllers.mpc import MpcConfig

CONTROLLER_NAMES = ("passive", "skyhook", "mpc")


@dataclass(frozen=True)
class ControllerOptions:
    """Controller settings. skyhook_corner_hz = 0 selects the ideal skyhook (state feedback); mpc None
    is the paper's best row with constraints off (railmpc_core.controllers.mpc.MpcConfig defaults)."""

    skyhook_gain: float = DEFAULT_GAIN  # N s/m per end
    skyhook_corner_hz: float = DEFAULT_CORNER  # Hz, leaky-integrator corner of the practical skyhook
    mpc: MpcConfig | None = None


def make_controller(name: str, p: VehicleParams, options: ControllerOptions | None = None) -> Controller:
    """passive | skyhook (practical, or ideal when skyhook_corner_hz == 0) | mpc."""
    o = options or ControllerOptions()
    if name == "passive":
        return passive()
    if name == "skyhook":
        if o.skyhook_corner_hz == 0.0:
            return ideal_skyhook(o.skyhook_gain, p.half_bogie_spacing)
        return practical_skyhook(o.skyhook_gain, o.skyhook_corner_hz, p.sample_time)
    if name == "mpc":  # imported here: the LMI machinery is not needed by the other controllers
        from railmpc_core.controllers.mpc import mpc_from_args

        return mpc_from_args(p, config=o.mpc)
    raise ConfigError(f"--controller: unknown controller '{name}' (expected one of: {', '.join(CONTROLLER_NAMES)})")
