"""A CAN link between two processes on this machine: python-can's ``serial`` interface over two
pseudo-terminals joined back to back (what ``socat pty pty`` does), for where there is no vcan.

Each end is a real python-can bus (``can.Bus(interface="serial", channel=link.a)``) in any process; the
bytes each end writes reach the other end unchanged. The joining thread lives in the process that made
the link (`railmpc up --hil` holds one; ``can_pty_link`` is the stand-alone tool)."""

from __future__ import annotations

import os
import select
import threading
import tty


class PtyCanLink:
    def __init__(self, priority: int = 0) -> None:
        """priority > 0: the joining thread runs SCHED_FIFO at it (where allowed), as the real-time nodes do."""
        self.priority = priority
        self._ends = [os.openpty() for _ in range(2)]  # (master, slave) each
        for _, slave in self._ends:
            tty.setraw(slave)  # no echo, no line editing: bytes pass as they are
        self.a, self.b = (os.ttyname(slave) for _, slave in self._ends)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._join, name="pty-can-link", daemon=True)
        self._thread.start()

    def _join(self) -> None:
        if self.priority > 0:
            try:
                os.sched_setscheduler(threading.get_native_id(), os.SCHED_FIFO, os.sched_param(self.priority))
            except OSError:
                pass  # normal scheduling
        (ma, _), (mb, _) = self._ends
        other = {ma: mb, mb: ma}
        while not self._stop.is_set():
            ready, _, _ = select.select([ma, mb], [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:  # an end not open yet, or closed
                    continue
                os.write(other[fd], data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        for master, slave in self._ends:
            os.close(master)
            os.close(slave)

    def __enter__(self) -> PtyCanLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    """`can_pty_link`: join two pseudo-terminals, print their names (one line: END_A END_B), until SIGINT/SIGTERM.

    Each end is a python-can ``serial`` channel: ``-p can_interface:=serial -p can_channel:=END_A`` for the
    controller, ``can_actuator_sim --interface serial --channel END_B`` for the actuators."""
    import signal

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with PtyCanLink() as link:
        print(f"{link.a} {link.b}", flush=True)
        stop.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
