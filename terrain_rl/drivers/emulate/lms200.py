"""The LMS200 emulator: baud rates, operating modes, variants, units, status, ACK/NAK and B0 frames, byte for
byte as :mod:`terrain_rl.drivers.lms2xx_protocol` has them. It answers each scan with the ranges its
:class:`~terrain_rl.drivers.emulate.scene.Scene` gives along the rays of the line at the tilt emulator's current
(encoder-quantised) angle."""

from __future__ import annotations

import select
import struct
import time
from collections import Counter

import numpy as np

from ...rangeimage import LMS200_VARIANTS, MIRROR_TURN_S, Mount, Reason, sensor_rays
from .. import lms2xx_protocol as P
from .pty_device import Fault, PtyDevice
from .scene import FlatGround, Scene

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
        scene: the world it measures (a :class:`~terrain_rl.drivers.emulate.scene.Scene`; default
            :class:`~terrain_rl.drivers.emulate.scene.FlatGround`), asked on each scan for the rays of the line.
        tilt_rad: callable giving the current tilt angle (the tilt emulator's ``angle_rad``).
        mount: where the scanner sits on the emulated rover (default the paper's); with the tilt it gives the
            rays, by :func:`~terrain_rl.rangeimage.sensor_rays`, in the base frame.
        baud: the rate it listens at (9600 after power-on).
        units: the configured unit ("cm" is the power-on default of the emulator, so the driver has to write it).
        variant: initial (fov, resolution).
    """

    name = "LMS200"
    TYPE = b"LMS200;30106"

    def __init__(self, scene: Scene | None = None, tilt_rad=None, *, mount: Mount | None = None, baud: int = 9600,
                 units: str = "cm", variant: tuple[int, float] = (180, 1.0), realtime: bool = False, seed: int = 0):
        super().__init__(baud=baud, realtime=realtime, seed=seed)
        self.scene = FlatGround() if scene is None else scene
        self.mount = Mount() if mount is None else mount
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
            origins, directions = sensor_rays(self.mount, beams, [tilt])
            # The scene may quantise in the configured unit itself; then the emulator's rounding is exact.
            ranges, reasons, labels = self.scene.measure_rays(np.repeat(origins, beams.size, axis=0), directions[0],
                                                              units=self.units)
            self._cache = (key, np.asarray(ranges, float), np.asarray(reasons, np.uint8),
                           np.asarray(labels, np.int16))
            self.measurements.append((tilt, self._cache[3]))
        return self._cache[1:]

    def _b0(self) -> bytes:
        ranges, reasons, _ = self._measure()
        self.scans_sent += 1
        return P.encode_b0(quantise(ranges, reasons, self.units), P.UNITS_CODES[self.units])
