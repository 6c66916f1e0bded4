"""A simulated pair of secondary-suspension actuators on a CAN bus, replying like real ones.

It speaks the frame layout of controller_node.can_protocol: it applies the set-points of each valid
command frame that has ENABLE and not ESTOP (within its own rating), answers every command frame with a
status frame, sends a status frame every ``status_period`` without commands, and has its own command
watchdog: when the newest command frame is older than ``command_timeout`` (default 10 ms) it applies
zero force and sets the TIMEOUT bit, so a controller that dies cannot leave a force applied. A fault can
be injected (`inject_fault`): FAULT bit, zero force, until cleared. `history` keeps (time, leading,
trailing) of every change of the applied force, for tests.

    can_actuator_sim --interface socketcan --channel vcan0      # a stand-alone actuator on a real bus
"""

from __future__ import annotations

import argparse
import threading
import time
from typing import Any

import can

from controller_node.can_protocol import (
    COMMAND_OFFSET,
    DEFAULT_BASE_ID,
    STATUS_OFFSET,
    CanFrameError,
    Status,
    decode_command,
    encode_status,
)


class CanActuatorSim:
    def __init__(
        self,
        bus: can.BusABC,
        base_id: int = DEFAULT_BASE_ID,
        command_timeout: float = 0.01,
        status_period: float = 0.01,
        rating: float = 60e3,
    ) -> None:
        self.bus = bus
        self.command_id, self.status_id = base_id + COMMAND_OFFSET, base_id + STATUS_OFFSET
        self.command_timeout = command_timeout
        self.status_period = status_period
        self.rating = rating
        self.lock = threading.Lock()
        self.applied = (0.0, 0.0)
        self.sequence = 0
        self.enabled = False
        self.estop = False
        self.fault = False
        self.timed_out = False
        self.last_command: float | None = None
        self.commands = 0
        self.bad_frames = 0
        self.history: list[tuple[float, float, float]] = [(time.monotonic(), 0.0, 0.0)]
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="can-actuator-sim", daemon=True)

    def start(self) -> CanActuatorSim:
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(1.0)

    def inject_fault(self, fault: bool = True) -> None:
        with self.lock:
            self.fault = fault
            if fault:
                self._apply(0.0, 0.0)
        self._send_status()

    def _apply(self, leading: float, trailing: float) -> None:
        if (leading, trailing) != self.applied:
            self.applied = (leading, trailing)
            self.history.append((time.monotonic(), leading, trailing))

    def _send_status(self) -> None:
        with self.lock:
            s = Status(
                self.applied[0], self.applied[1], self.sequence, self.enabled, self.fault, self.timed_out, self.estop
            )
        try:
            self.bus.send(can.Message(arbitration_id=self.status_id, data=encode_status(s), is_extended_id=False))
        except can.CanError:
            pass

    def _on_command(self, data: bytes) -> None:
        now = time.monotonic()
        try:
            cmd = decode_command(data)
        except CanFrameError:
            with self.lock:
                self.bad_frames += 1
                self._apply(0.0, 0.0)
            return
        with self.lock:
            self.commands += 1
            self.last_command = now
            self.timed_out = False
            self.sequence, self.enabled, self.estop = cmd.sequence, cmd.enable, cmd.estop
            if cmd.enable and not cmd.estop and not self.fault:
                lim = self.rating
                self._apply(max(-lim, min(lim, cmd.leading)), max(-lim, min(lim, cmd.trailing)))
            else:
                self._apply(0.0, 0.0)

    def _run(self) -> None:
        last_status = time.monotonic()
        while not self._stop.is_set():
            with self.lock:
                armed = self.last_command is not None and not self.timed_out
                deadline = (self.last_command or 0.0) + self.command_timeout
            wait = self.status_period if not armed else min(self.status_period, deadline - time.monotonic())
            msg = self.bus.recv(timeout=max(wait, 0.0002))
            if msg is not None and msg.arbitration_id == self.command_id and not msg.is_extended_id:
                self._on_command(bytes(msg.data))
                self._send_status()
                last_status = time.monotonic()
                continue
            now = time.monotonic()
            with self.lock:
                expired = self.last_command is not None and now - self.last_command > self.command_timeout
                if expired and not self.timed_out:
                    self.timed_out = True
                    self._apply(0.0, 0.0)
                    changed = True
                else:
                    changed = False
            if changed or now - last_status >= self.status_period:
                self._send_status()
                last_status = now


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="can_actuator_sim", description=__doc__.split("\n\n")[0] if __doc__ else "")
    parser.add_argument("--interface", default="socketcan", help="python-can interface (default: socketcan)")
    parser.add_argument("--channel", default="vcan0", help="CAN channel (default: vcan0)")
    parser.add_argument("--base-id", type=lambda t: int(t, 0), default=DEFAULT_BASE_ID, help="command frame ID")
    parser.add_argument("--timeout", type=float, default=0.01, help="command timeout, s (default: 0.01)")
    args, _ros = parser.parse_known_args(argv)
    kwargs: dict[str, Any] = {"interface": args.interface, "channel": args.channel}
    with can.Bus(**kwargs) as bus:
        sim = CanActuatorSim(bus, args.base_id, args.timeout).start()
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            sim.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
