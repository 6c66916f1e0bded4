"""A simulated pair of secondary-suspension actuators on a CAN bus, replying like real ones.

It speaks the frames of controller_node.can_protocol (the DBC) and runs the core's actuator model
(railmpc_core.actuator: lag, rate limit, rating, delay, load-cell noise; ``--actuator``, default ideal):

- real time (default): the model steps once per tick (``dt``, 1 ms) with the newest valid set-point and
  every tick sends a status frame with the measured force and the sequence of the newest command;
- lock-step (``lockstep=True``): the model steps once per new command frame (an ENABLE frame whose
  sequence differs from the last one stepped; a re-sent command is answered, not stepped again) and
  every command frame gets a status frame back; a frame without ENABLE (the controller's safety zero) is
  answered and is not a sample, so the data do not depend on wall time; idle status every
  ``status_period``.

Reactions, both modes (counted, with the cause in `history` and on ``--print-changes``): FAULT
(`inject_fault`), ESTOP, a command older than ``command_timeout`` (TIMEOUT bit) and, in real time, a
garbled frame or a frame without ENABLE switch the actuators off: zero force at once, the model reset. A
garbled frame is counted in `bad_frames` (in lock-step it is only counted: the sim re-asks). A bus that
fails to receive is counted in `receive_errors` and the actuator goes on.

    can_actuator_sim --interface serial --channel /dev/pts/N --actuator lag:20    # over a can_pty_link
    can_actuator_sim --interface socketcan --channel vcan0                        # where SocketCAN exists
"""

from __future__ import annotations

import argparse
import math
import os
import queue
import signal
import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
import numpy as np
from railmpc_core.actuator import Actuator, ActuatorParams, parse_actuator
from railmpc_core.cli.common import ArgumentParser
from railmpc_core.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE, ConfigError

from controller_node.can_protocol import (
    COMMAND_OFFSET,
    DEFAULT_BASE_ID,
    FORCE_MAX,
    STATUS_OFFSET,
    CanFrameError,
    Status,
    decode_command,
    encode_status,
)

# TypeError: python-can's serial interface on an empty read ("ord() expected a character")
RECEIVE_ERRORS = (can.CanError, ValueError, struct.error, TypeError, OSError)


@dataclass(frozen=True)
class ForceChange:
    """A change of the measured force: when (monotonic s), the new forces (N), why ("command", "timeout",
    "estop", "fault", "disabled", "bad_frame"), and when the newest command frame came."""

    time: float
    leading: float
    trailing: float
    cause: str
    last_command: float | None

    def line(self) -> str:
        last = "-" if self.last_command is None else f"{self.last_command:.6f}"
        return f"applied {self.time:.6f} {self.leading!r} {self.trailing!r} {self.cause} {last}"


class CanActuatorSim:
    def __init__(self, bus: can.BusABC, base_id: int = DEFAULT_BASE_ID, command_timeout: float = 0.01,
                 status_period: float = 0.01, actuator: ActuatorParams | None = None, dt: float = 1e-3,
                 lockstep: bool = False, on_change: Callable[[ForceChange], None] | None = None) -> None:
        """on_change: called with every change of the measured force, on a reporting thread of its own (a
        slow or failing callback, e.g. a blocked stdout, never holds up the actuator)."""
        if not (math.isfinite(command_timeout) and command_timeout > 0):
            raise ConfigError(f"command timeout {command_timeout!r} s must be finite and positive")
        self.bus, self.on_change, self.lockstep, self.dt = bus, on_change, lockstep, dt
        self.model = Actuator(actuator or ActuatorParams(), dt)
        self.limit = min(self.model.params.rating, FORCE_MAX)  # a set-point beyond the rating is clamped
        self._changes: queue.SimpleQueue[ForceChange] = queue.SimpleQueue()
        self.report_error: BaseException | None = None
        self.command_id, self.status_id = base_id + COMMAND_OFFSET, base_id + STATUS_OFFSET
        self.command_timeout, self.status_period = command_timeout, status_period
        self.lock = threading.Lock()
        self.applied = (0.0, 0.0)  # the measured force now, N
        self.target: tuple[float, float] | None = None  # real time: the set-point the ticks follow
        self.sequence = 0
        self.stepped_sequence: int | None = None  # lock-step: the last command stepped
        self.enabled = self.estop = self.fault = self.timed_out = False
        self.last_command: float | None = None
        self.commands = self.bad_frames = self.receive_errors = self.samples = self.missed_ticks = 0
        self.history: list[tuple[float, float, float]] = [(time.monotonic(), 0.0, 0.0)]
        self.record: list[tuple[float, int, float, float]] | None = None  # every model step, when kept
        self.send_lock = threading.Lock()
        self.last_status = time.monotonic()
        self._stop = threading.Event()
        self.threads = [
            threading.Thread(target=self._receive, name="can-actuator-sim-rx", daemon=True),
            threading.Thread(target=self._watch if lockstep else self._tick, name="can-actuator-sim-clock",
                             daemon=True),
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
                self._switch_off("fault")
        self._send_status()

    # ---- the force -------------------------------------------------------------------------------
    def _show(self, forces: Any, cause: str) -> None:
        value = (float(forces[0]), float(forces[1]))
        if value != self.applied:
            self.applied = value
            now = time.monotonic()
            self.history.append((now, *value))
            if self.on_change is not None:
                self._changes.put(ForceChange(now, *value, cause, self.last_command))

    def _switch_off(self, cause: str) -> None:
        """Zero force now, the model reset (caller holds the lock)."""
        self.target = None
        self.model.switch_off()
        self._show((0.0, 0.0), cause)

    def _step(self, setpoint: tuple[float, float], cause: str) -> None:
        lim = self.limit
        measured = self.model.step(np.clip(np.array(setpoint), -lim, lim))
        self._show(measured, cause)
        self.samples += 1
        if self.record is not None:
            self.record.append((time.monotonic(), self.sequence, float(measured[0]), float(measured[1])))

    def save_record(self, path: str) -> None:
        """actuator_run.npz: time_s (monotonic), sequence (of the command stepped), measured (n, 2) N; one row
        per model step."""
        rows = np.array(self.record or [], dtype=float).reshape(-1, 4)
        np.savez(path, time_s=rows[:, 0], sequence=rows[:, 1].astype(int), measured=rows[:, 2:])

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

    # ---- command frames --------------------------------------------------------------------------
    def _on_command(self, data: bytes) -> None:
        now = time.monotonic()
        try:
            cmd = decode_command(data)
        except CanFrameError:
            with self.lock:
                self.bad_frames += 1
                if not self.lockstep:
                    self._switch_off("bad_frame")
            return
        with self.lock:
            self.commands += 1
            self.last_command, self.timed_out = now, False
            self.sequence, self.enabled, self.estop = cmd.sequence, cmd.enable, cmd.estop
            if cmd.estop or self.fault:
                self._switch_off("estop" if cmd.estop else "fault")
            elif not cmd.enable:
                if not self.lockstep:  # lock-step: the safety zero is not a sample
                    self._switch_off("disabled")
            elif not self.lockstep:
                self.target = (cmd.leading, cmd.trailing)
            elif cmd.sequence != self.stepped_sequence:
                self.stepped_sequence = cmd.sequence
                self._step((cmd.leading, cmd.trailing), "command")

    def _receive(self) -> None:
        """Command frames in; in lock-step a status frame back for each."""
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=0.05)
            except RECEIVE_ERRORS:  # a garbled frame on a byte-stream link, or the bus failing: counted
                with self.lock:
                    self.receive_errors += 1
                time.sleep(0.0005)  # not a busy loop if the bus stays broken
                continue
            if msg is not None and msg.arbitration_id == self.command_id and not msg.is_extended_id:
                self._on_command(bytes(msg.data))
                if self.lockstep:
                    self._send_status()

    def _expire(self, now: float) -> bool:
        """The command watchdog (caller holds the lock): True when the newest command just expired."""
        armed = self.last_command is not None and not self.timed_out
        if armed and now - (self.last_command or 0.0) > self.command_timeout:
            self.timed_out = True
            self._switch_off("timeout")
            return True
        return False

    def _tick(self) -> None:
        """Real time: every dt the watchdog, one model step with the newest set-point, a status frame."""
        next_tick = time.monotonic() + self.dt
        while not self._stop.wait(max(next_tick - time.monotonic(), 0.0)):
            now = time.monotonic()
            with self.lock:
                self._expire(now)
                if self.target is not None:
                    self._step(self.target, "command")
            self._send_status()
            next_tick += self.dt
            if now - next_tick > self.dt:  # stalled: skip the ticks that are gone, counted
                skipped = int((now - next_tick) / self.dt)
                self.missed_ticks += skipped
                next_tick += skipped * self.dt

    def _watch(self) -> None:
        """Lock-step: the command watchdog and the idle status frames, on a thread of their own (python-can's
        serial interface ignores recv timeouts)."""
        pause = 0.0
        while not self._stop.wait(pause):
            now = time.monotonic()
            with self.lock:
                expired = self._expire(now)
                idle = now - max(self.last_command or 0.0, self.last_status) >= self.status_period
                armed = self.last_command is not None and not self.timed_out
                left = (self.last_command or 0.0) + self.command_timeout - now if armed else 1.0
            if expired or idle:
                self._send_status()
            pause = max(min(left + 50e-6, self.status_period, self.command_timeout), 0.0)


def positive_seconds(text: str) -> float:
    """argparse type: a finite, positive number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"'{text}' must be finite and positive (seconds)")
    return value


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = ArgumentParser(prog="can_actuator_sim", description=__doc__.split("\n\n")[0] if __doc__ else "")
    parser.add_argument("--interface", default="socketcan", help="python-can interface (default: socketcan)")
    parser.add_argument("--channel", default="vcan0", help="CAN channel (default: vcan0)")
    parser.add_argument("--base-id", type=lambda t: int(t, 0), default=DEFAULT_BASE_ID, help="command frame ID")
    parser.add_argument("--timeout", type=positive_seconds, default=0.01, help="command timeout, s (default: 0.01)")
    parser.add_argument("--actuator", default="ideal", metavar="SPEC",
                        help="actuator model (railmpc_core.actuator spec; default: ideal)")
    parser.add_argument("--lockstep", action="store_true", help="step the model once per command frame (lock-step)")
    parser.add_argument("--dt", type=positive_seconds, default=1e-3, help="sample time, s (default: 0.001)")
    parser.add_argument("--record", metavar="NPZ", help="at exit, write every model step (time, sequence, measured)")
    parser.add_argument("--realtime-priority", type=int, default=0, metavar="P",
                        help="SCHED_FIFO priority of the process (default: 0, normal scheduling)")
    parser.add_argument(
        "--print-changes",
        action="store_true",
        help="print every change of the measured force: applied TIME LEADING TRAILING CAUSE LAST_COMMAND_TIME "
        "(monotonic s, N)",
    )
    args, _ros = parser.parse_known_args(argv)
    assert isinstance(args, argparse.Namespace)
    return args


def open_bus(interface: str, channel: str) -> can.BusABC:
    """The bus, or ConfigError in one line (no SocketCAN on this machine, no such device, ...)."""
    try:
        return can.Bus(interface=interface, channel=channel)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        hint = ""
        if interface == "socketcan":
            hint = " (no SocketCAN here? `can_pty_link` joins two pseudo-terminals for --interface serial)"
        raise ConfigError(f"--interface {interface} --channel {channel}: cannot open the bus: {exc}{hint}") from None


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        actuator = parse_actuator(args.actuator)
        bus = open_bus(args.interface, args.channel)
    except ConfigError as exc:
        print(f"can_actuator_sim: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.realtime_priority > 0:  # before the threads start: they inherit it
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))
        except OSError as exc:
            print(f"can_actuator_sim: --realtime-priority {args.realtime_priority}: {exc}; normal scheduling",
                  file=sys.stderr)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with bus:
        sim = CanActuatorSim(bus, args.base_id, args.timeout, actuator=actuator, dt=args.dt, lockstep=args.lockstep,
                             on_change=(lambda ch: print(ch.line(), flush=True)) if args.print_changes else None)
        sim.record = [] if args.record else None
        if args.print_changes:
            print(f"ready {args.interface} {args.channel} {actuator.describe()}", flush=True)
        sim.start()
        while not stop.wait(0.2) and all(t.is_alive() for t in sim.threads):
            pass
        sim.stop()
    if args.record:
        sim.save_record(args.record)
    if stop.is_set():
        return EXIT_OK
    dead = [t.name for t in sim.threads if not t.is_alive()]
    print(f"can_actuator_sim: {', '.join(dead)} stopped ({sim.report_error or 'see above'})", file=sys.stderr)
    return EXIT_FAILED


if __name__ == "__main__":
    raise SystemExit(main())
