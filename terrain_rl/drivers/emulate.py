"""Byte-exact emulators of the LMS200 and the tilt unit on real pseudo-terminals.

Each emulator runs a thread on the master side of :func:`os.openpty`; the drivers open the slave path
(:attr:`PtyDevice.path`) like any serial port. The LMS200 emulator answers B0 frames with ranges from a
:class:`~terrain_rl.rangeimage.LineSource` measured at the tilt emulator's current (encoder-quantised) angle.

A pty has no physical baud rate, so the emulator reads the rate the driver configured on the slave (termios)
and only understands the line when it equals its own, as on a real wire; with ``realtime=True`` it also spends
the transmit time (10 bits per byte) and the mirror/motion time. ``realtime=False`` runs as fast as the host.

Faults are injected with :meth:`PtyDevice.inject` (see ``docs/drivers.md`` for how each one ends).
"""

from __future__ import annotations

import copy
import inspect
import os
import select
import struct
import tempfile
import termios
import threading
import time
import tty
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..rangeimage import LMS200_VARIANTS, MIRROR_TURN_S, Mount, RangeImage, Reason, ScanPlan, sensor_rays
from . import lms2xx_protocol as P
from . import tilt as T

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


# ================================================================================================ tilt unit
class TiltEmulator(PtyDevice):
    """The tilt controller: homing, PD moves at ``speed_deg_s`` (18–75 °/s), position updates every
    ``update_s``, ARRIVED within ``threshold_counts``, then the unrequested encoder report.

    The stopping error of the PD loop is drawn from the seed (uniform within ± ``threshold_counts`` / 2), so
    the encoder-reported angle differs slightly from the commanded one, as on the real unit."""

    name = "tilt"

    def __init__(self, *, baud: int = 19200, speed_deg_s: float = 60.0, update_s: float = 0.02,
                 threshold_counts: int = 8, drive: T.TiltDrive | None = None, realtime: bool = False, seed: int = 0,
                 start_deg: float = 0.0):
        if not 18.0 <= speed_deg_s <= 75.0:
            raise InputError(f"the tilt unit moves at 18–75 °/s, not {speed_deg_s:g}")
        super().__init__(baud=baud, realtime=realtime, seed=seed)
        self.drive = drive or T.TiltDrive()
        self.speed_deg_s = float(speed_deg_s)
        self.update_s = float(update_s)
        self.threshold_counts = int(threshold_counts)
        self.counts = self.drive.deg_to_counts(start_deg)
        self.state = T.STATE_IDLE
        self.moves = 0
        #: The motion model's record of the latest move: (seconds since the move began, counts) of every
        #: position update sent, and the second its ARRIVED was sent (None until then). The seconds are the
        #: emulator's clock in realtime, the simulated time of the update otherwise.
        self.position_log: list[tuple[float, int]] = []
        self.arrival_s: float | None = None
        self._buffer = bytearray()
        self._motion: tuple | None = None  # (command, start_counts, final_counts, t0, duration, target, fault)

    @property
    def angle_rad(self) -> float:
        """The current angle exactly as the host computes it from the encoder report."""
        return float(np.deg2rad(self.drive.counts_to_deg(self.counts)))

    def _poll_interval(self) -> float:
        return self.update_s if self._motion is not None else 0.05

    def _frame(self, msg_type: int, payload: bytes) -> bytes:
        return T.build_frame(msg_type, payload)

    def _encoder_payload(self) -> bytes:
        deg = self.drive.counts_to_deg(self.counts)
        return struct.pack("<iHB", self.counts, self.drive.deg_to_axial(deg), self.state)

    def on_bytes(self, data: bytes) -> None:
        self._buffer.extend(data)
        while True:
            start = self._buffer.find(bytes([T.SYNC]))
            if start < 0:
                self._buffer.clear()
                break
            del self._buffer[:start]
            if len(self._buffer) < 2:
                break
            length = self._buffer[1]
            if length > T.MAX_PAYLOAD:
                del self._buffer[:1]
                continue
            if len(self._buffer) < length + 4:
                break
            frame = bytes(self._buffer[: length + 4])
            try:
                msg_type, payload = T.parse_frame(frame)
            except T.TiltProtocolError:
                del self._buffer[:1]
                self.write(self._frame(T.MSG_FAULT, struct.pack("<Bi", 0x01, self.counts)))
                continue
            del self._buffer[: length + 4]
            self._command(msg_type, payload)
        self._advance()

    def _command(self, msg_type: int, payload: bytes) -> None:
        if msg_type == T.CMD_QUERY:
            fault = self.take_fault(T.CMD_QUERY)
            if fault is not None and fault.kind == "silence":
                return
            self.send_reply(self._frame(T.MSG_ENCODER, self._encoder_payload()), fault)
            return
        if msg_type not in (T.CMD_HOME, T.CMD_MOVE):
            self.write(self._frame(T.MSG_FAULT, struct.pack("<Bi", 0x02, self.counts)))
            return
        target = 0 if msg_type == T.CMD_HOME else struct.unpack("<i", payload)[0]
        limit_lo = self.drive.deg_to_counts(-75.0) - self.threshold_counts
        limit_hi = self.drive.deg_to_counts(15.0) + self.threshold_counts
        if not limit_lo <= target <= limit_hi:
            self.write(self._frame(T.MSG_FAULT, struct.pack("<Bi", 0x03, self.counts)))
            return
        fault = self.take_fault(msg_type)
        if fault is not None and fault.kind == "vanish":
            self.vanish()
            return
        self.moves += 1
        half = self.threshold_counts // 2
        final = target + int(self.rng.integers(-half, half + 1))
        # The crossbar is a mechanical stop: settling never carries the scanner past the tilt limits.
        final = min(max(final, self.drive.deg_to_counts(-75.0)), self.drive.deg_to_counts(15.0))
        if fault is not None and fault.kind == "stall":
            final = self.counts + (target - self.counts) // 2  # the belt slips half way; no ACK ever comes
        distance = abs(self.drive.counts_to_deg(final - self.counts))
        self.state = T.STATE_MOVING
        self.position_log, self.arrival_s = [], None
        self._motion = (msg_type, self.counts, final, time.monotonic(), distance / self.speed_deg_s, target, fault)

    def _advance(self) -> None:
        """Move along the trajectory; in realtime by the clock, otherwise straight to the end."""
        if self._motion is None:
            return
        command, start, final, t0, duration, target, fault = self._motion
        if fault is not None and fault.kind == "fault":
            self._motion = None
            self.state = T.STATE_FAULT
            self.write(self._frame(T.MSG_FAULT, struct.pack("<Bi", fault.code & 0xFF, self.counts)))
            return
        if self.realtime:
            elapsed = time.monotonic() - t0
            frac = 1.0 if duration <= 0 else min(1.0, elapsed / duration)
            self.counts = int(round(start + (final - start) * frac))
            if frac < 1.0:
                self.position_log.append((elapsed, self.counts))
                self.write(self._frame(T.MSG_POSITION, struct.pack("<i", self.counts)))
                return
        else:
            elapsed = duration
            # A few intermediate updates, as the unit sends during motion, without the waiting.
            steps = max(1, min(4, int(np.ceil(duration / self.update_s))))
            for k in range(1, steps):
                counts = int(round(start + (final - start) * k / steps))
                self.position_log.append((duration * k / steps, counts))
                self.write(self._frame(T.MSG_POSITION, struct.pack("<i", counts)))
            self.counts = final
        if fault is not None and fault.kind == "stall":
            self._motion = (command, final, final, time.monotonic(), 0.0, target, fault)
            return  # stuck: answers queries (still moving), never acknowledges
        self._motion = None
        self.state = T.STATE_IDLE
        self.arrival_s = elapsed
        # The ACK and then the unrequested encoder report; reply faults (crc, drop, silence …) hit the ACK.
        if fault is not None and fault.kind == "silence":
            return
        self.send_reply(self._frame(T.MSG_ARRIVED, struct.pack("<Bi", command, target)), fault)
        self.write(self._frame(T.MSG_ENCODER, self._encoder_payload()))


# ================================================================================================ LMS200
class FlatGround:
    """A minimal analytic scene: flat ground at z = 0 seen from ``mount``; beams that miss it give no echo."""

    def __init__(self, mount: Mount | None = None, max_range: float = 8.0):
        self.mount = mount or Mount()
        self.max_range = float(max_range)

    def measure_line(self, tilt_rad, beam_angles_rad):
        origins, directions = sensor_rays(self.mount, beam_angles_rad, [tilt_rad])
        down = -directions[0, :, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            ranges = np.where(down > 1e-9, origins[0, 2] / down, np.nan)
        ranges[ranges > self.max_range] = np.nan
        reasons = np.where(np.isfinite(ranges), Reason.OK, Reason.NO_ECHO).astype(np.uint8)
        return ranges, reasons, np.full(ranges.shape, -1, dtype=np.int16)


REASON_CODES = {Reason.NO_ECHO: 0x1FFF, Reason.DAZZLE: 0x1FFE, Reason.OVERFLOW: 0x1FFD, Reason.LOW_SNR: 0x1FFB,
                Reason.READ_ERROR: 0x1FFA, Reason.OUT_OF_RANGE: 0x1FF7, Reason.MISSING: 0x1FFF}


def quantise(ranges: np.ndarray, reasons: np.ndarray, units: str) -> np.ndarray:
    """Raw B0 value words for ranges (m) and reasons: round-half-even to the unit; beyond the unit's maximum
    (8.182 m in mm, 80 m in cm) → 1FF7."""
    scale = 1000.0 if units == "mm" else 100.0
    limit = 0x1FF7 if units == "mm" else 8001
    raw = np.zeros(ranges.shape, dtype=np.int64)
    ok = (reasons == Reason.OK) & np.isfinite(ranges)
    raw[ok] = np.round(ranges[ok] * scale).astype(np.int64)
    over = ok & (raw >= limit)
    raw[over] = 0x1FF7
    for reason, code in REASON_CODES.items():
        raw[reasons == reason] = code
    return raw.astype(np.uint16)


class LMS200Emulator(PtyDevice):
    """An LMS200: baud rates, operating modes, variants, units, status, ACK/NAK and B0 frames.

    Args:
        line_source: the scene (any LineSource); measured at ``tilt_rad()`` on each scan.
        tilt_rad: callable giving the current tilt angle (the tilt emulator's ``angle_rad``).
        baud: the rate it listens at (9600 after power-on).
        units: the configured unit ("cm" is the power-on default of the emulator, so the driver has to write it).
        variant: initial (fov, resolution).
    """

    name = "LMS200"
    TYPE = b"LMS200;30106"

    def __init__(self, line_source=None, tilt_rad=None, *, baud: int = 9600, units: str = "cm",
                 variant: tuple[int, float] = (180, 1.0), realtime: bool = False, seed: int = 0):
        super().__init__(baud=baud, realtime=realtime, seed=seed)
        self.line_source = line_source or FlatGround()
        # The simulator can quantise in the configured unit itself; then the emulator's rounding is exact.
        try:
            self._source_takes_units = "units" in inspect.signature(self.line_source.measure_line).parameters
        except (TypeError, ValueError):
            self._source_takes_units = False
        self.tilt_rad = tilt_rad or (lambda: 0.0)
        self.mode = P.MODE_ON_REQUEST
        self.fov, self.resolution = int(variant[0]), float(variant[1])
        self.config = bytearray(P.CONFIG_LEN)
        self.config[P.CONFIG_UNITS_OFFSET] = P.UNITS_CODES[units]
        self.config_writes = 0
        self.scans_sent = 0
        self.requests: Counter[int] = Counter()  # valid requests received, by command code
        self.measurements: list[tuple[float, np.ndarray]] = []  # (tilt, labels) for every measured line
        self._cache: tuple | None = None
        self._buffer = bytearray()
        self._next_stream = 0.0

    @property
    def units(self) -> str:
        return "mm" if self.config[P.CONFIG_UNITS_OFFSET] == 1 else "cm"

    def beam_angles_rad(self) -> np.ndarray:
        start = 90.0 - self.fov / 2.0
        count = int(round(self.fov / self.resolution)) + 1
        return np.deg2rad(start + self.resolution * np.arange(count))

    def _turns(self) -> int:
        return {1.0: 1, 0.5: 2, 0.25: 4}[self.resolution]

    # --------------------------------------------------------------------------- frames
    def _poll_interval(self) -> float:
        if self.mode == P.MODE_STREAM:
            return max(0.0, self._next_stream - time.monotonic())
        return 0.05

    def on_bytes(self, data: bytes) -> None:
        self._buffer.extend(data)
        while True:
            start = self._buffer.find(bytes([P.STX]))
            if start < 0:
                self._buffer.clear()
                break
            del self._buffer[:start]
            if len(self._buffer) < 4:
                break
            length = self._buffer[2] | (self._buffer[3] << 8)
            if length + 6 > P.MAX_FRAME or length < 1:
                del self._buffer[:1]
                continue
            if len(self._buffer) < length + 6:
                break
            frame = bytes(self._buffer[: length + 6])
            address = frame[1]
            try:
                telegram = P.parse_telegram(frame)
            except P.LMSProtocolError:
                del self._buffer[:1]
                if address in (0x00,):
                    self.write(bytes([P.NAK]))
                continue
            del self._buffer[: length + 6]
            if telegram.address not in (0x00,) or telegram.is_response:
                continue  # another device's address: silence
            self._request(telegram)
        if self.mode == P.MODE_STREAM and time.monotonic() >= self._next_stream:
            self._next_stream = time.monotonic() + (MIRROR_TURN_S * self._turns() if self.realtime else 0.002)
            self.write(self._b0())

    def _hold_reply(self, fault: Fault) -> None:
        """Wait out a ``slow`` fault: until the host sends again, until ``fault.hold`` is set, or ``fault.delay``
        seconds; closing the emulator ends any of them."""
        if fault.until_resent:
            while not self._stop.is_set() and not self._buffer:
                master = self._master
                if master is None:
                    return
                try:
                    ready, _, _ = select.select([master], [], [], 0.05)  # left unread for the serving loop
                except (OSError, ValueError):
                    return
                if ready:
                    return
        elif fault.hold is not None:
            while not fault.hold.wait(0.05) and not self._stop.is_set():
                pass
        else:
            self._stop.wait(fault.delay)

    def _response(self, payload: bytes, status: int = 0x10) -> bytes:
        return P.build_telegram(payload + bytes([status]), 0x80)

    def _request(self, telegram: P.Telegram) -> None:
        code = telegram.command
        self.requests[code] += 1
        fault = self.take_fault(code)
        kind = fault.kind if fault is not None else None
        if kind == "silence":
            return
        if kind == "vanish":
            self.vanish()
            return
        if kind == "nak":
            self.write(bytes([P.NAK]))
            return
        if kind == "baud":
            self.baud = fault.rate  # a power glitch: the device restarts at another rate and misses this one
            return
        if kind == "slow":
            self._hold_reply(fault)
        byte_fault = kind in ("crc", "drop", "garble", "noise", "split")
        if not byte_fault:
            # The real device acknowledges within 60 ms, before it assembles the answer (a scan may take a turn).
            self.write(bytes([P.ACK]))
        after = None
        response = None
        data = telegram.data
        if code == 0x20:
            response, after = self._mode(data)
        elif code == 0x30 and data[:1] == b"\x01" and self.mode in (P.MODE_ON_REQUEST, P.MODE_STREAM):
            if self.realtime:
                time.sleep(MIRROR_TURN_S * self._turns())
            response = self._b0()
        elif code == 0x31:
            response = self._response(b"\xb1" + self._status_data())
        elif code == 0x3A:
            response = self._response(b"\xba" + self.TYPE)
        elif code == 0x32:
            response = self._response(b"\xb2")
        elif code == 0x3B and len(data) == 4 and self.mode == P.MODE_ON_REQUEST:
            angle, res = struct.unpack("<HH", data)
            if (angle, res / 100.0) in LMS200_VARIANTS:
                self.fov, self.resolution = angle, res / 100.0
                ok = 1
            else:
                ok = 0
            response = self._response(b"\xbb" + bytes([ok]) + struct.pack("<HH", self.fov,
                                                                          int(round(self.resolution * 100))))
        elif code == 0x74:
            response = self._response(b"\xf4" + bytes(self.config))
        elif code == 0x77 and self.mode == P.MODE_INSTALLATION and len(data) == P.CONFIG_LEN:
            self.config[:] = data
            self.config_writes += 1
            response = self._response(b"\xf7\x01" + bytes(self.config))
        elif code == 0x10:
            if byte_fault:
                self.write(bytes([P.ACK]))
            self.write(self._response(b"\x91"))
            self.baud, self.mode = 9600, P.MODE_ON_REQUEST
            self.write(self._response(b"\x90"))
            return
        if response is None:
            response = P.build_telegram(b"\x92\x10", 0x80)  # valid but not allowed
        # A byte-level fault applies to ACK and frame together (so "drop index 0" loses the ACK).
        self.send_reply((bytes([P.ACK]) if byte_fault else b"") + response, fault)
        if after is not None:
            after()

    def _mode(self, data: bytes):
        mode = data[0] if data else None
        if mode == P.MODE_INSTALLATION:
            ok = data[1:] == P.INSTALLATION_PASSWORD
            if ok:
                self.mode = mode
            return self._response(b"\xa0" + (b"\x00" if ok else b"\x01")), None
        if mode in (P.MODE_STREAM, P.MODE_ON_REQUEST) and len(data) == 1:
            self.mode = mode
            self._next_stream = time.monotonic() + 0.005
            return self._response(b"\xa0\x00"), None
        bauds = {v: k for k, v in P.BAUD_MODES.items()}
        if mode in bauds and len(data) == 1:
            def switch():
                self.baud = bauds[mode]
            return self._response(b"\xa0\x00"), switch
        return self._response(b"\xa0\x01"), None

    def _status_data(self) -> bytes:
        raw = bytearray(P.STATUS_PAYLOAD_LEN - 1)  # index 0 is the B1 byte; the last is the status byte
        raw[1:8] = b"V02.30 "
        raw[P.STATUS_MODE] = self.mode
        raw[P.STATUS_STATUS] = 0
        struct.pack_into("<H", raw, P.STATUS_ANGLE, self.fov)
        struct.pack_into("<H", raw, P.STATUS_RESOLUTION, int(round(self.resolution * 100)))
        struct.pack_into("<H", raw, P.STATUS_BAUD, P.BAUD_WORDS[self.baud])
        raw[P.STATUS_UNITS] = self.config[P.CONFIG_UNITS_OFFSET]
        return bytes(raw[1:])

    def _measure(self):
        tilt = float(self.tilt_rad())
        key = (tilt, self.fov, self.resolution)
        # A retried request at the same pose repeats the same measurement, so a retry cannot change the image.
        if self._cache is None or self._cache[0] != key:
            beams = self.beam_angles_rad()
            if self._source_takes_units:
                ranges, reasons, labels = self.line_source.measure_line(tilt, beams, units=self.units)
            else:
                ranges, reasons, labels = self.line_source.measure_line(tilt, beams)
            self._cache = (key, np.asarray(ranges, float), np.asarray(reasons, np.uint8),
                           np.asarray(labels, np.int16))
            self.measurements.append((tilt, self._cache[3]))
        return self._cache[1:]

    def _b0(self) -> bytes:
        ranges, reasons, _ = self._measure()
        self.scans_sent += 1
        return P.encode_b0(quantise(ranges, reasons, self.units), P.UNITS_CODES[self.units])


# ================================================================================================ one call
def default_scene(preset: str = "office", seed: int = 0, mount: Mount | None = None):
    """The simulator's preset scene if the simulator is installed, otherwise flat ground."""
    try:
        from ..sim.lidar import SimulatedLidar
        from ..sim.terrain import generate_terrain
    except ImportError:
        return FlatGround(mount)
    terrain = generate_terrain(seed, preset=preset)
    kwargs = {"seed": seed}
    if mount is not None:
        kwargs["mount"] = mount
    return SimulatedLidar(terrain, **kwargs)


def emulated_scan(plan: ScanPlan | None = None, line_source=None, seed: int = 0, *, realtime: bool = False,
                  out_dir=None, preset: str = "office", progress: bool = False, mount: Mount | None = None,
                  lms_baud: int = 38400, lms_faults=(), tilt_faults=(), resume: bool = False,
                  lms_timeouts=None, tilt_timeouts=None, record_path=None) -> RangeImage:
    """Run the real drivers and the acquisition sequence against both emulators on ptys.

    Starts an LMS200 emulator (at 9600 Bd, cm, as after power-on) and a tilt emulator, scans ``plan`` (the
    paper's 90-line default if None) through :class:`~terrain_rl.drivers.acquisition.TiltingScanner`, writing
    the line record into ``out_dir`` (a temporary folder if None) or ``record_path``, and shuts everything
    down. The emulator's ground-truth labels are attached to the image when the scene provides them. ``lms_faults`` and
    ``tilt_faults`` are :class:`Fault` objects or keyword dicts for :meth:`PtyDevice.inject`.
    """
    from .acquisition import TiltingScanner

    plan = plan or ScanPlan.paper_default()
    mount = mount or Mount()
    scene = line_source if line_source is not None else default_scene(preset, seed, mount)
    _warm_up(scene, plan)
    with tempfile.TemporaryDirectory(prefix="terrain_rl_scan_") as tmp:
        folder = Path(out_dir) if out_dir is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        with TiltEmulator(realtime=realtime, seed=seed) as tilt_emu, \
                LMS200Emulator(scene, lambda: tilt_emu.angle_rad, realtime=realtime, seed=seed) as lms_emu:
            for device, faults in ((lms_emu, lms_faults), (tilt_emu, tilt_faults)):
                for fault in faults:
                    fault = fault if isinstance(fault, Fault) else Fault(**fault)
                    device.inject(**fault.__dict__)
            scanner = TiltingScanner.open(lms_emu.path, tilt_emu.path, mount=mount, lms_baud=lms_baud,
                                          record_dir=folder, record_path=record_path, progress=progress,
                                          lms_timeouts=lms_timeouts,
                                          tilt_timeouts=tilt_timeouts)
            with scanner:
                image = scanner.scan(plan, resume=resume)
            labels = _labels_for(image, lms_emu.measurements)
        if labels is not None:
            image.labels = labels
        image.meta["emulated"] = {"realtime": realtime, "seed": seed, "scene": type(scene).__name__,
                                  "lms_faults": list(lms_emu.log), "tilt_faults": list(tilt_emu.log)}
    return image


def _warm_up(scene, plan: ScanPlan) -> None:
    """Measure one line on a copy of the scene, so one-off costs (JIT compilation, caches) are paid before the
    drivers' timeouts run, without advancing the scene's own random stream."""
    try:
        copy.deepcopy(scene).measure_line(np.deg2rad(plan.tilt_start_deg), np.deg2rad(plan.beam_angles_deg()))
    except Exception:  # noqa: BLE001 - a scene that cannot be copied is simply not warmed up
        pass


def _labels_for(image: RangeImage, measurements) -> np.ndarray | None:
    """Ground-truth labels per line, matched on the exact tilt angle the emulator measured at."""
    if not measurements or np.all(measurements[0][1] < 0) and all(np.all(m[1] < 0) for m in measurements):
        return None
    by_tilt = {float(t): lab for t, lab in measurements}
    labels = np.full(image.shape, -1, dtype=np.int16)
    for i, tilt in enumerate(image.tilt_angles):
        lab = by_tilt.get(float(tilt))
        if lab is not None and lab.shape == (image.shape[1],):
            labels[i] = lab
    return labels
