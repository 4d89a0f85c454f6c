"""The pty plumbing the emulators share: :class:`PtyDevice` and fault injection (:class:`Fault`).

A device runs a thread on the master side of :func:`os.openpty`; the drivers open the slave path
(:attr:`PtyDevice.path`) like any serial port. A pty has no physical baud rate, so the device reads the rate the
driver configured on the slave (termios) and only understands the line when it equals its own, as on a real
wire; with ``realtime=True`` it also spends the transmit time (10 bits per byte). ``realtime=False`` runs as fast
as the host.

Faults are injected with :meth:`PtyDevice.inject` (see ``docs/drivers.md`` for how each one ends).
"""

from __future__ import annotations

import os
import select
import termios
import threading
import time
import tty
from dataclasses import dataclass

import numpy as np

from ...errors import InputError

#: Faults the emulators can inject.
FAULT_KINDS = ("crc", "drop", "garble", "noise", "split", "nak", "slow", "silence", "baud", "vanish", "stall", "fault")

_SPEEDS = {getattr(termios, f"B{b}"): b for b in (9600, 19200, 38400, 57600, 115200, 500000) if
           hasattr(termios, f"B{b}")}


@dataclass
class Fault:
    """One injected fault.

    Args:
        kind: one of :data:`FAULT_KINDS`: ``crc`` (corrupt checksum), ``drop`` / ``garble`` (one byte lost or
            changed), ``noise`` (junk and a false frame start before the frame), ``split`` (the reply in pieces),
            ``nak``, ``slow`` (reply after ``delay``, or as ``hold`` / ``until_resent`` say), ``silence`` (no
            reply), ``baud`` (the device restarts at ``rate``), ``vanish`` (the port disappears), ``stall`` (the
            tilt drive stops half way, no ACK), ``fault`` (the tilt controller reports fault ``code``).
        count: replies it affects (``None`` = every one from now on).
        skip: replies to let through first (e.g. vanish after 30 scans).
        on: only replies to this request/command code (e.g. 0x30 for scans, 0x02 for tilt moves).
        delay: seconds for ``slow`` (before the reply) and ``split`` (between the pieces).
        index: byte index for ``drop``/``garble`` (default: random, from the emulator's seed).
        rate: the new line rate for ``baud``.
        code: the controller fault code for ``fault`` (04 motor stall, 05 over-current).
        hold: for ``slow`` on the LMS200: withhold the reply until this event is set (``delay`` is ignored), so
            a test decides when it comes, e.g. only after the driver has given up.
        until_resent: for ``slow`` on the LMS200: withhold the reply until the host sends again (its retry),
            then send it before answering the retry: a reply late by exactly one ACK timeout, whatever the
            machine's load.
    """

    kind: str
    count: int | None = 1
    skip: int = 0
    on: int | None = None
    delay: float = 0.01
    index: int | None = None
    rate: int = 9600
    code: int = 0x04
    hold: threading.Event | None = None
    until_resent: bool = False

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise InputError(f"unknown fault {self.kind!r}; choose one of {', '.join(FAULT_KINDS)}")


class PtyDevice:
    """A device on the master side of a pseudo-terminal, served by a background thread."""

    name = "device"

    def __init__(self, *, baud: int, realtime: bool = False, seed: int = 0):
        self.baud = int(baud)
        self.realtime = bool(realtime)
        self.rng = np.random.default_rng(seed)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self._faults: list[Fault] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=f"{self.name}-emulator", daemon=True)
        self.vanished = False
        self.replies = 0
        self.log: list[str] = []

    # --------------------------------------------------------------------------- lifecycle
    def start(self):
        if not self._thread.is_alive():
            self._thread.start()
        return self

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc_info):
        self.close()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self._close_master()
        if self._slave is not None:
            os.close(self._slave)
            self._slave = None

    def _close_master(self) -> None:
        with self._lock:
            if self._master is not None:
                os.close(self._master)
                self._master = None

    def vanish(self) -> None:
        """Unplug: close the master side, so the driver's reads and writes fail."""
        self.vanished = True
        self._close_master()

    def inject(self, kind: str, **params) -> Fault:
        fault = Fault(kind, **params)
        with self._lock:
            self._faults.append(fault)
        return fault

    # --------------------------------------------------------------------------- line
    def line_baud(self) -> int | None:
        """The rate the host configured on its end of the pty."""
        if self._slave is None:
            return None
        return _SPEEDS.get(termios.tcgetattr(self._slave)[5])

    def _serve(self) -> None:
        while not self._stop.is_set():
            master = self._master
            if master is None:
                return
            try:
                ready, _, _ = select.select([master], [], [], self._poll_interval())
            except (OSError, ValueError):
                return
            data = b""
            if ready:
                try:
                    data = os.read(master, 4096)
                except BlockingIOError:
                    continue
                except OSError:
                    return
            if data and self.line_baud() != self.baud:
                continue  # framing errors: the device sees garbage at a mismatched rate and stays silent
            try:
                self.on_bytes(data)
            except OSError:
                return

    def _poll_interval(self) -> float:
        return 0.05

    def write(self, data: bytes) -> None:
        if self.realtime:
            time.sleep(len(data) * 10.0 / self.baud)
        with self._lock:
            if self._master is None:
                return
            if self.line_baud() != self.baud:
                data = bytes(self.rng.integers(0, 256, len(data), dtype=np.uint8))
            try:
                os.write(self._master, data)
            except BlockingIOError:
                pass  # the host's input buffer is full: on a real line those bytes are lost too
            except OSError:
                pass

    def take_fault(self, code: int | None) -> Fault | None:
        """The fault that applies to the next reply to ``code``, if any (consumes one count)."""
        with self._lock:
            for fault in self._faults:
                if fault.on is not None and fault.on != code:
                    continue
                if fault.skip > 0:
                    fault.skip -= 1
                    continue
                if fault.count is not None:
                    fault.count -= 1
                    if fault.count <= 0:
                        self._faults.remove(fault)
                self.log.append(fault.kind)
                return fault
        return None

    def send_reply(self, data: bytes, fault: Fault | None) -> None:
        """Send ``data`` with a byte-level fault applied."""
        self.replies += 1
        data = bytearray(data)
        if fault is not None and fault.kind in ("drop", "garble", "crc") and data:
            if fault.kind == "crc":
                data[-1] ^= 0x5A
            else:
                index = fault.index if fault.index is not None else int(self.rng.integers(1, len(data)))
                index = min(index, len(data) - 1)
                if fault.kind == "drop":
                    del data[index]
                else:
                    data[index] ^= int(self.rng.integers(1, 256))
        if fault is not None and fault.kind == "noise":
            # Junk with a false frame start after the first byte (the ACK), before the real frame.
            data[1:1] = b"\x55\x02\x80\x10\x00\xaa" + bytes(self.rng.integers(0, 256, 4, dtype=np.uint8))
        if fault is not None and fault.kind == "split" and len(data) > 2:
            cuts = sorted({1, len(data) // 2, len(data) - 1})
            pieces = [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True)]
            for i, piece in enumerate(pieces):
                if i:
                    time.sleep(fault.delay)
                self.write(bytes(piece))
            return
        self.write(bytes(data))

    def on_bytes(self, data: bytes) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

