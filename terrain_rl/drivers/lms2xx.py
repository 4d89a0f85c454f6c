"""The serial session with a SICK LMS2xx (LMS200 and kin): the :class:`LMS2xx` driver.

Timeouts, retries, baud-rate detection and switching, operating modes, variant and units, over the bytes of
:mod:`terrain_rl.drivers.lms2xx_protocol`; see ``docs/drivers.md``. The port is opened with
:func:`serial.serial_for_url`, so a device path, a pseudo-terminal (the emulator), ``loop://`` or
``socket://host:port`` all work.

Every read has a deadline. A bad reply is retried (the LMS can miss a request during a mirror turn) and a
reply that does not come ends in :class:`~terrain_rl.errors.DeviceTimeout`; either error names the device, the
port and the step.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import serial

from ..errors import DeviceError, DeviceTimeout, InputError
from ..rangeimage import validate_variant
from .lms2xx_protocol import (
    ACK,
    BAUD_MODES,
    BAUD_WORDS,
    CONFIG_LEN,
    CONFIG_UNITS_OFFSET,
    INSTALLATION_PASSWORD,
    MAX_FRAME,
    MODE_INSTALLATION,
    MODE_ON_REQUEST,
    MODE_STREAM,
    NAK,
    NOT_ALLOWED,
    RESPONSE_ADDRESS_BIT,
    STATUS_ANGLE,
    STATUS_BAUD,
    STATUS_MODE,
    STATUS_RESOLUTION,
    STATUS_STATUS,
    STATUS_UNITS,
    STX,
    UNITS_CODES,
    LMSProtocolError,
    Scan,
    Telegram,
    build_telegram,
    parse_b0,
    parse_telegram,
    transmit_time_s,
)

try:  # a vanished pty makes termios calls fail with termios.error, which is not an OSError
    from termios import error as _TermiosError
except ImportError:  # pragma: no cover - non-POSIX
    _TermiosError = OSError

PORT_ERRORS = (serial.SerialException, OSError, ValueError, _TermiosError)

#: Order in which :meth:`LMS2xx.detect_baud` probes the line (power-on default first).
BAUD_PROBE_ORDER = (9600, 38400, 19200, 500000)


@dataclass(frozen=True)
class LMSTimeouts:
    """Timeouts and retries in seconds; the defaults are the fact sheet's (mature drivers' values)."""

    ack: float = 0.06
    reply: float = 1.0
    mode_switch: float = 3.0
    config_write: float = 15.0
    nak_wait: float = 0.03
    retries: int = 3
    baud_settle: float = 0.25
    probe: float = 0.3  # per baud rate probed during detection
    read_slice: float = 0.02  # the longest single blocking read


@dataclass
class LMSStatus:
    """The fields of a B1 status reply the driver uses."""

    mode: int
    status: int
    fov_deg: int
    resolution_deg: float
    baud: int | None
    units: str
    raw: bytes = field(repr=False, default=b"")



def open_port(url: str, baud: int, read_timeout: float, write_timeout: float, where: str):
    """Open a serial port (device path, pty, ``loop://``, ``socket://``) at 8N1 with both timeouts set, so no
    read or write can hang; failures become a :class:`DeviceError` naming ``where``."""
    try:
        return serial.serial_for_url(url, baudrate=baud, bytesize=8, parity="N", stopbits=1, timeout=read_timeout,
                                     write_timeout=write_timeout)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise DeviceError(f"{where}: cannot open the port ({exc})") from exc

class LMS2xx:
    """A SICK LMS2xx on a serial port.

    Args:
        port: a device path or any pyserial URL (``loop://``, ``socket://``, a pty path).
        address: device address (00 = broadcast).
        timeouts: :class:`LMSTimeouts`.
        name: used in error messages.

    Use as a context manager, or call :meth:`open` / :meth:`close`. :meth:`initialise` detects the line rate,
    switches to the wanted one and sets mode, variant and units.
    """

    def __init__(self, port: str, *, address: int = 0, timeouts: LMSTimeouts | None = None, name: str = "LMS200"):
        self.port_url = str(port)
        self.address = int(address)
        self.timeouts = timeouts or LMSTimeouts()
        self.name = name
        self.serial: serial.SerialBase | None = None
        self.baud = 9600
        self.fov_deg: int | None = None
        self.resolution_deg: float | None = None
        self.units: str | None = None
        self.type_string: str | None = None
        self.stats = {"retries": 0, "naks": 0, "crc_errors": 0, "resyncs": 0, "requests": 0}
        self._buffer = bytearray()
        self._streaming = False

    # --------------------------------------------------------------------------- port handling
    def _where(self, step: str) -> str:
        return f"{self.name} on {self.port_url}: {step}"

    def open(self) -> LMS2xx:
        if self.serial is not None:
            return self
        self.serial = open_port(self.port_url, self.baud, self.timeouts.read_slice, self.timeouts.reply,
                                self._where("open"))
        return self

    def __enter__(self) -> LMS2xx:
        return self.open()

    def __exit__(self, *exc_info) -> None:
        self.close(restore=exc_info[0] is None)

    def _port(self, step: str) -> serial.SerialBase:
        if self.serial is None:
            raise DeviceError(f"{self._where(step)}: the port is not open (call open() or use 'with')")
        return self.serial

    def _set_host_baud(self, baud: int, step: str) -> None:
        try:
            self._port(step).baudrate = baud
        except PORT_ERRORS as exc:
            raise DeviceError(f"{self._where(step)}: cannot set the port to {baud} Bd ({exc})") from exc
        self.baud = baud

    def _write(self, data: bytes, step: str) -> None:
        port = self._port(step)
        try:
            port.reset_input_buffer()
            self._buffer.clear()
            port.write(data)
            port.flush()
        except PORT_ERRORS as exc:
            raise DeviceError(f"{self._where(step)}: the device vanished while writing ({exc})") from exc

    def _read(self, size: int, deadline: float, step: str) -> bytes:
        """Up to ``size`` bytes, returning early on a short read; never blocks past ``deadline``."""
        port = self._port(step)
        if time.monotonic() >= deadline:
            return b""
        try:
            return port.read(size)
        except PORT_ERRORS as exc:
            raise DeviceError(f"{self._where(step)}: the device vanished while reading ({exc})") from exc

    def _fill(self, need: int, deadline: float, step: str) -> bool:
        while len(self._buffer) < need:
            chunk = self._read(need - len(self._buffer), deadline, step)
            if not chunk and time.monotonic() >= deadline:
                return False
            self._buffer.extend(chunk)
        return True

    # --------------------------------------------------------------------------- frames
    def _wait_ack(self, deadline: float, step: str) -> str:
        """'ack', 'nak', 'frame' (a frame began without its ACK: the ACK byte was lost) or 'timeout'."""
        while True:
            if not self._fill(1, deadline, step):
                return "timeout"
            byte = self._buffer[0]
            if byte == ACK:
                del self._buffer[0]
                return "ack"
            if byte == NAK:
                del self._buffer[0]
                return "nak"
            if byte == STX:
                return "frame"
            del self._buffer[0]  # noise before the ACK

    def read_frame(self, deadline: float, step: str = "read frame") -> Telegram | None:
        """The next valid response frame before ``deadline``, resynchronising on ``02 80``; None on timeout."""
        header = bytes([STX, (self.address | RESPONSE_ADDRESS_BIT) & 0xFF])
        while True:
            if not self._fill(2, deadline, step):
                return None
            start = self._buffer.find(header)
            if start < 0:
                # Keep a trailing STX: it may be the first half of the header.
                keep = 1 if self._buffer[-1] == STX else 0
                del self._buffer[: len(self._buffer) - keep]
                continue
            if start:
                del self._buffer[:start]
            if not self._fill(4, deadline, step):
                return None
            length = self._buffer[2] | (self._buffer[3] << 8)
            if length + 6 > MAX_FRAME or length < 2:
                self._resync()
                continue
            if not self._fill(length + 6, deadline, step):
                # A false start (noise that looked like a header) can announce a length that swallows the real
                # frame behind it: try any later header already received before giving up.
                later = self._buffer.find(header, 1)
                if later < 0:
                    return None
                self.stats["resyncs"] += 1
                del self._buffer[:later]
                continue
            frame = bytes(self._buffer[: length + 6])
            try:
                telegram = parse_telegram(frame)
            except LMSProtocolError:
                self.stats["crc_errors"] += 1
                self._resync()
                continue
            del self._buffer[: length + 6]
            return telegram

    def _resync(self) -> None:
        """Drop the current STX so the search restarts at the next ``02 80``."""
        self.stats["resyncs"] += 1
        del self._buffer[:1]

    def request(self, payload: bytes, step: str, *, timeout: float | None = None, expect: int | None = None,
                need_ack: bool = True) -> Telegram:
        """Send a request and return its response telegram, with ACK/NAK handling and retries.

        ``expect`` is the response code (default: request code + 80). 92 ("not allowed") raises at once.
        """
        timeouts = self.timeouts
        timeout = timeouts.reply if timeout is None else timeout
        expect = (payload[0] | 0x80) if expect is None else expect
        frame = build_telegram(payload, self.address)
        failures = []
        crc_before = self.stats["crc_errors"]
        for attempt in range(timeouts.retries + 1):
            if attempt:
                self.stats["retries"] += 1
            self.stats["requests"] += 1
            self._write(frame, step)
            sent = time.monotonic()
            if need_ack:
                answer = self._wait_ack(sent + timeouts.ack + transmit_time_s(len(frame), self.baud), step)
                if answer == "nak":
                    self.stats["naks"] += 1
                    failures.append("NAK")
                    time.sleep(timeouts.nak_wait)
                    continue
                if answer == "timeout":
                    failures.append(f"no ACK within {timeouts.ack * 1000:.0f} ms")
                    continue
            deadline = sent + timeout
            while True:
                telegram = self.read_frame(deadline, step)
                if telegram is None:
                    failures.append(f"no reply within {timeout:g} s")
                    break
                if telegram.command == NOT_ALLOWED:
                    raise DeviceError(f"{self._where(step)}: the device answered 'command not allowed' (92)")
                if telegram.command == expect:
                    return telegram
                # A stale frame (e.g. a streamed B0): keep looking for ours.
            if need_ack:
                time.sleep(timeouts.nak_wait)
        tried = "; ".join(failures)
        bad = self.stats["crc_errors"] - crc_before
        if bad:
            tried += f"; {bad} frame(s) with a bad CRC discarded"
        error = DeviceTimeout if all(not f.startswith("NAK") for f in failures) else DeviceError
        raise error(f"{self._where(step)}: no valid answer after {timeouts.retries + 1} tries at {self.baud} Bd "
                    f"({tried}); check the cable, the port and the baud rate")

    # --------------------------------------------------------------------------- commands
    def status(self, step: str = "status (31)", *, timeout: float | None = None, retries: int | None = None
               ) -> LMSStatus:
        """Request and decode the B1 status reply."""
        saved = self.timeouts
        if retries is not None:
            self.timeouts = replace(saved, retries=retries)
        try:
            telegram = self.request(b"\x31", step, timeout=timeout)
        finally:
            self.timeouts = saved
        raw = bytes([telegram.command]) + telegram.data
        if len(raw) <= STATUS_UNITS:
            raise LMSProtocolError(f"{self._where(step)}: status reply too short ({len(raw)} bytes)")
        baud_word = struct.unpack_from("<H", raw, STATUS_BAUD)[0]
        bauds = {w: b for b, w in BAUD_WORDS.items()}
        return LMSStatus(
            mode=raw[STATUS_MODE], status=raw[STATUS_STATUS],
            fov_deg=struct.unpack_from("<H", raw, STATUS_ANGLE)[0],
            resolution_deg=struct.unpack_from("<H", raw, STATUS_RESOLUTION)[0] / 100.0,
            baud=bauds.get(baud_word), units="mm" if raw[STATUS_UNITS] else "cm", raw=raw,
        )

    def detect_baud(self) -> int:
        """Find the rate the LMS is listening at: 9600 first (power-on), then the others, by status request."""
        self.open()
        for baud in BAUD_PROBE_ORDER:
            self._set_host_baud(baud, "detect baud rate")
            try:
                self.status(f"detect baud rate (status at {baud} Bd)", timeout=self.timeouts.probe, retries=0)
            except DeviceError:
                continue
            return baud
        raise DeviceTimeout(f"{self._where('detect baud rate')}: no status reply at any of "
                            f"{', '.join(map(str, BAUD_PROBE_ORDER))} Bd; is the scanner powered and connected?")

    def set_baud(self, baud: int) -> None:
        """Switch the LMS and then the host port to ``baud``."""
        if baud not in BAUD_MODES:
            raise InputError(f"the LMS2xx has no {baud} Bd rate; choose one of {sorted(BAUD_MODES)}")
        if baud == self.baud:
            return
        step = f"switch to {baud} Bd (20 {BAUD_MODES[baud]:02X})"
        self._mode_request(BAUD_MODES[baud], step)
        self._set_host_baud(baud, step)
        time.sleep(self.timeouts.baud_settle)

    def _mode_request(self, mode_data, step: str, *, need_ack: bool = True) -> None:
        payload = b"\x20" + (bytes([mode_data]) if isinstance(mode_data, int) else bytes(mode_data))
        reply = self.request(payload, step, timeout=self.timeouts.mode_switch, need_ack=need_ack)
        if not reply.data or reply.data[0] != 0x00:
            raise DeviceError(f"{self._where(step)}: the device refused the mode switch (A0 {reply.data.hex()})")

    def set_mode(self, mode: int) -> None:
        """Switch the operating mode (25 on request, 24 streaming, 00 installation)."""
        data = bytes([MODE_INSTALLATION]) + INSTALLATION_PASSWORD if mode == MODE_INSTALLATION else bytes([mode])
        # While streaming, B0 bytes surround the ACK: wait for the A0 frame itself.
        self._mode_request(data, f"mode {mode:02X} (20 {mode:02X})", need_ack=not self._streaming)
        self._streaming = mode == MODE_STREAM

    def read_type(self) -> str:
        reply = self.request(b"\x3a", "type (3A)")
        self.type_string = reply.data.decode("ascii", "replace").strip("\x00 ")
        return self.type_string

    def set_variant(self, fov_deg: float, resolution_deg: float) -> None:
        """Angular range and resolution (100°/180°; 1°, 0.5°, 0.25°)."""
        validate_variant(fov_deg, resolution_deg)
        angle, res = int(round(fov_deg)), int(round(resolution_deg * 100))
        step = f"variant {angle}°/{resolution_deg:g}° (3B)"
        reply = self.request(b"\x3b" + struct.pack("<HH", angle, res), step)
        if len(reply.data) < 5 or reply.data[0] != 0x01:
            raise DeviceError(f"{self._where(step)}: the device refused the variant (BB {reply.data.hex()})")
        got = struct.unpack_from("<HH", reply.data, 1)
        if got != (angle, res):
            raise DeviceError(f"{self._where(step)}: the device confirmed {got[0]}°/{got[1] / 100:g}° instead")
        self.fov_deg, self.resolution_deg = angle, float(resolution_deg)

    def read_config(self) -> bytes:
        reply = self.request(b"\x74", "read configuration (74)")
        if len(reply.data) < CONFIG_LEN:
            raise LMSProtocolError(f"{self._where('read configuration (74)')}: reply has {len(reply.data)} bytes, "
                                   f"expected {CONFIG_LEN}")
        return bytes(reply.data[:CONFIG_LEN])

    def set_units(self, units: str) -> bool:
        """Range unit mm or cm by read-modify-write of the configuration, only if it changes (the EEPROM wears).

        Returns True when the configuration was written."""
        if units not in UNITS_CODES:
            raise InputError(f"units must be 'mm' or 'cm', got {units!r}")
        config = bytearray(self.read_config())
        if config[CONFIG_UNITS_OFFSET] == UNITS_CODES[units]:
            self.units = units
            return False
        config[CONFIG_UNITS_OFFSET] = UNITS_CODES[units]
        self.set_mode(MODE_INSTALLATION)
        step = f"write configuration (77, units {units})"
        reply = self.request(b"\x77" + bytes(config), step, timeout=self.timeouts.config_write)
        if not reply.data or reply.data[0] != 0x01:
            raise DeviceError(f"{self._where(step)}: the device refused the configuration (F7 {reply.data[:1].hex()})")
        self.set_mode(MODE_ON_REQUEST)
        self.units = units
        return True

    def initialise(self, *, baud: int = 38400, fov_deg: float = 100, resolution_deg: float = 1.0,
                   units: str = "mm") -> LMSStatus:
        """Detect the rate, switch to ``baud``, mode 25, read type and status, set variant and units."""
        validate_variant(fov_deg, resolution_deg)
        if baud not in BAUD_MODES:
            raise InputError(f"the LMS2xx has no {baud} Bd rate; choose one of {sorted(BAUD_MODES)}")
        self.open()
        self.detect_baud()
        self.set_baud(baud)
        self.set_mode(MODE_ON_REQUEST)
        self.read_type()
        self.status()
        self.set_variant(fov_deg, resolution_deg)
        self.set_units(units)
        return self.status()

    def read_scan(self) -> Scan:
        """One scan on request (30 01)."""
        step = "read scan (30 01)"
        reply = self.request(b"\x30\x01", step)
        try:
            return parse_b0(reply, time.monotonic())
        except LMSProtocolError as exc:
            raise LMSProtocolError(f"{self._where(step)}: {exc}") from exc

    def stream(self, max_scans: int | None = None) -> Iterator[Scan]:
        """Yield scans as the LMS streams them (mode 24); closing the generator returns to mode 25."""
        self.set_mode(MODE_STREAM)
        step = "stream (mode 24)"
        count = 0
        try:
            while max_scans is None or count < max_scans:
                telegram = self.read_frame(time.monotonic() + self.timeouts.reply, step)
                if telegram is None:
                    raise DeviceTimeout(f"{self._where(step)}: no B0 frame within {self.timeouts.reply:g} s")
                if telegram.command != 0xB0:
                    continue
                yield parse_b0(telegram, time.monotonic())
                count += 1
        finally:
            if self.serial is not None:
                try:
                    self.set_mode(MODE_ON_REQUEST)
                except DeviceError:
                    self._streaming = False
                    raise

    def close(self, restore: bool = True) -> None:
        """Return the LMS to mode 25 and 9600 Bd (best effort), then close the port."""
        if self.serial is None:
            return
        try:
            if restore:
                try:
                    self.set_mode(MODE_ON_REQUEST)
                    self.set_baud(9600)
                except DeviceError:
                    pass  # the device is gone or unresponsive; closing must still succeed
        finally:
            try:
                self.serial.close()
            except PORT_ERRORS:
                pass  # the port is already gone
            finally:
                self.serial = None

