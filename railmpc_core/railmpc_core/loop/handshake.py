"""The run the sim announces: mode, number of steps and vehicle, so that the other nodes follow one owner.

The sim owns the run's configuration (its ``mode``, ``duration`` and ``vehicle_params``). Every step
handshake it sends carries a `RunDescriptor` as text (``"lockstep steps=60000 vehicle=1a2b3c4d"``, the
vehicle as `VehicleParams.fingerprint`); the track node generates its track for that many steps and
refuses a vehicle (or an explicitly set duration) that differs, naming both values. Once a stream has
announced a run, a different descriptor on it is rejected: no message can switch a run's mode.
"""

from __future__ import annotations

from dataclasses import dataclass

from railmpc_core.graph import MODES
from railmpc_core.loop.samples import InputError


@dataclass(frozen=True)
class RunDescriptor:
    """mode: lockstep | realtime; steps: samples in the run; vehicle: the sim's vehicle fingerprint."""

    mode: str
    steps: int
    vehicle: str

    def encode(self) -> str:
        return f"{self.mode} steps={self.steps} vehicle={self.vehicle}"

    @classmethod
    def parse(cls, text: str, source: str) -> RunDescriptor:
        """The descriptor in `text`, or InputError (kind "names") naming the text and the source."""
        mode, *fields = text.split(" ")
        values = dict(f.partition("=")[::2] for f in fields)
        steps = values.get("steps", "")
        if mode not in MODES or set(values) != {"steps", "vehicle"} or not steps.isdigit() or not values["vehicle"]:
            raise InputError(
                source, "names", f"run descriptor '{text}' is not 'MODE steps=N vehicle=FINGERPRINT' (MODE: {MODES})"
            )
        return cls(mode, int(steps), values["vehicle"])
