"""A simulated pair of secondary-suspension actuators on a CAN bus, replying like real ones.

It speaks the frame layout of controller_node.can_protocol: it applies the set-points of each valid
command frame that has ENABLE and not ESTOP (within its own rating), answers every command frame with a
status frame, sends a status frame every ``status_period`` without commands, and has its own command
watchdog: when the newest command frame is older than ``command_timeout`` (default 10 ms) it applies
zero force and sets the TIMEOUT bit, so a controller that dies cannot leave a force applied. A fault can
be injected (`inject_fault`): FAULT bit, zero force, until cleared. `history` keeps (time, leading,
trailing) of every change of the applied force, for tests.

Threads: one receives command frames and answers each with a status frame (a garbled frame or a bus
error is counted in `receive_errors` and skipped); one is the command watchdog and sends the idle status
frames (it does not rely on the bus's recv timeout, which python-can's serial interface ignores); with
`on_change`, a third reports the changes, so a slow consumer never holds up the actuator.

    can_actuator_sim --interface socketcan --channel vcan0      # a stand-alone actuator on a real bus
    can_actuator_sim --interface serial --channel /dev/ttyUSB0 --print-changes   # python-can's serial link
"""

from __future__ import annotations

import argparse
import queue
import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
from railmpc_core.errors import EXIT_FAILED

from controller_node.can_protocol import (
    COMMAND_OFFSET,
    DEFAULT_BASE_ID,
    STATUS_OFFSET,
    CanFrameError,
    Status,
    decode_command,
    encode_status,
)


@dataclass(frozen=True)
class ForceChange:
    """A change of the applied force: when (monotonic s), the new set-points (N), why ("command",
    "timeout", "estop", "fault", "disabled", "bad_frame"), and when the newest command frame came."""

    time: float
    leading: float
    trailing: float
    cause: str
    last_command: float | None

    def line(self) -> str:
        last = "-" if self.last_command is None else f"{self.last_command:.6f}"
        return f"applied {self.time:.6f} {self.leading:g} {self.trailing:g} {self.cause} {last}"


class CanActuatorSim:
    def __init__(
        self,
        bus: can.BusABC,
        base_id: int = DEFAULT_BASE_ID,
        command_timeout: float = 0.01,
        status_period: float = 0.01,
        rating: float = 60e3,
        on_change: Callable[[ForceChange], None] | None = None,
    ) -> None:
        """on_change: called with every change of the applied force, on a reporting thread of its own (a
        slow or failing callback, e.g. a blocked stdout, never holds up the actuator)."""
        self.bus = bus
        self.on_change = on_change
        self._changes: queue.SimpleQueue[ForceChange] = queue.SimpleQueue()
        self.report_error: BaseException | None = None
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
        self.send_lock = threading.Lock()
        self.last_status = time.monotonic()
        self._stop = threading.Event()
        self.receive_errors = 0
        self.threads = [
            threading.Thread(target=self._receive, name="can-actuator-sim-rx", daemon=True),
            threading.Thread(target=self._watch, name="can-actuator-sim-watchdog", daemon=True),
        ]
        if on_change is not None:
            self.threads.append(threading.Thread(target=self._report, name="can-actuator-sim-report", daemon=True))

    def start(self) -> CanActuatorSim:
        for t in self.threads:
            t.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for t in self.threads:
            t.join(1.0)

    def inject_fault(self, fault: bool = True) -> None:
        with self.lock:
            self.fault = fault
            if fault:
                self._apply(0.0, 0.0, "fault")
        self._send_status()

    def _apply(self, leading: float, trailing: float, cause: str) -> None:
        if (leading, trailing) != self.applied:
            self.applied = (leading, trailing)
            now = time.monotonic()
            self.history.append((now, leading, trailing))
            if self.on_change is not None:
                self._changes.put(ForceChange(now, leading, trailing, cause, self.last_command))

    def _report(self) -> None:
        assert self.on_change is not None
        while not self._stop.is_set():
            try:
                change = self._changes.get(timeout=0.1)
            except queue.Empty:
                continue
            try:
                self.on_change(change)
            except Exception as exc:  # noqa: BLE001 - e.g. a closed stdout: reporting stops, the actuator not
                self.report_error = exc
                return

    def _send_status(self) -> None:
        with self.send_lock:  # two threads send: frames must not interleave, nor go out older-first
            with self.lock:
                lead, trail = self.applied
                s = Status(lead, trail, self.sequence, self.enabled, self.fault, self.timed_out, self.estop)
            frame = can.Message(arbitration_id=self.status_id, data=encode_status(s), is_extended_id=False)
            self.last_status = time.monotonic()
            try:
                self.bus.send(frame)
            except can.CanError:
                pass

    def _on_command(self, data: bytes) -> None:
        now = time.monotonic()
        try:
            cmd = decode_command(data)
        except CanFrameError:
            with self.lock:
                self.bad_frames += 1
                self._apply(0.0, 0.0, "bad_frame")
            return
        with self.lock:
            self.commands += 1
            self.last_command = now
            self.timed_out = False
            self.sequence, self.enabled, self.estop = cmd.sequence, cmd.enable, cmd.estop
            if cmd.enable and not cmd.estop and not self.fault:
                lim = self.rating
                self._apply(max(-lim, min(lim, cmd.leading)), max(-lim, min(lim, cmd.trailing)), "command")
            else:
                self._apply(0.0, 0.0, "estop" if cmd.estop else ("fault" if self.fault else "disabled"))

    def _receive(self) -> None:
        """Command frames in, a status frame back for each (the bus's recv timeout only bounds the stop)."""
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=0.05)
            except (can.CanError, ValueError, struct.error):  # a garbled frame on a byte-stream link, or the
                with self.lock:  # bus failing: no command taken (the watchdog zeroes), counted, go on
                    self.receive_errors += 1
                time.sleep(0.0005)  # not a busy loop if the bus stays broken
                continue
            if msg is not None and msg.arbitration_id == self.command_id and not msg.is_extended_id:
                self._on_command(bytes(msg.data))
                self._send_status()

    def _watch(self) -> None:
        """The command watchdog and the idle status frames, on a thread of their own: the watchdog must not
        depend on how a bus honours recv timeouts (python-can's serial interface ignores them)."""
        pause = 0.0
        while not self._stop.wait(pause):
            now = time.monotonic()
            with self.lock:
                armed = self.last_command is not None and not self.timed_out
                expired = armed and now - (self.last_command or 0.0) > self.command_timeout
                if expired:
                    self.timed_out = True
                    self._apply(0.0, 0.0, "timeout")
                idle = now - max(self.last_command or 0.0, self.last_status) >= self.status_period
                # armed: until the newest command expires; idle: poll within the timeout, so that a first
                # command is never watched later than command_timeout after it came
                left = (self.last_command or 0.0) + self.command_timeout - now if armed and not expired else 1.0
            if expired or idle:
                self._send_status()
            pause = max(min(left + 50e-6, self.status_period, self.command_timeout), 0.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="can_actuator_sim", description=__doc__.split("\n\n")[0] if __doc__ else "")
    parser.add_argument("--interface", default="socketcan", help="python-can interface (default: socketcan)")
    parser.add_argument("--channel", default="vcan0", help="CAN channel (default: vcan0)")
    parser.add_argument("--base-id", type=lambda t: int(t, 0), default=DEFAULT_BASE_ID, help="command frame ID")
    parser.add_argument("--timeout", type=float, default=0.01, help="command timeout, s (default: 0.01)")
    parser.add_argument(
        "--print-changes",
        action="store_true",
        help="print every change of the applied force: applied TIME LEADING TRAILING CAUSE LAST_COMMAND_TIME "
        "(monotonic s, N)",
    )
    args, _ros = parser.parse_known_args(argv)
    kwargs: dict[str, Any] = {"interface": args.interface, "channel": args.channel}

    def show(change: ForceChange) -> None:
        print(change.line(), flush=True)

    with can.Bus(**kwargs) as bus:
        sim = CanActuatorSim(bus, args.base_id, args.timeout, on_change=show if args.print_changes else None)
        if args.print_changes:
            print(f"ready {args.interface} {args.channel}", flush=True)
        sim.start()
        try:
            while all(t.is_alive() for t in sim.threads):
                time.sleep(0.2)
        except KeyboardInterrupt:
            sim.stop()
            return 0
    dead = [t.name for t in sim.threads if not t.is_alive()]
    print(f"can_actuator_sim: {', '.join(dead)} stopped ({sim.report_error or 'see above'})", file=sys.stderr)
    return EXIT_FAILED


if __name__ == "__main__":
    raise SystemExit(main())
