"""Host side of the tilt unit (PIC16F877 controller, Maxon RE25, 531:1 belt drive, two encoders).

The paper describes the controller's behaviour (home, PD move, position updates during motion, an ACK on
arrival within a threshold, then the encoder values unrequested) but not its bytes; the project's framed
protocol is documented in ``docs/tilt-protocol.md`` and implemented here and in the emulator.

Frame: ``A5 LEN TYPE PAYLOAD[LEN] CRC8`` with CRC-8 (polynomial 0x07, initial 0) over LEN, TYPE and PAYLOAD.
Multi-byte fields are little-endian. Angles on the wire are motor-shaft counts relative to home (0°).
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass

import serial

from ..errors import DeviceError, DeviceTimeout, InputError
from ..rangeimage import TILT_MAX_DEG, TILT_MIN_DEG, validate_tilt
from .lms2xx import PORT_ERRORS, open_port

SYNC = 0xA5
MAX_PAYLOAD = 16

# Host → unit
CMD_HOME = 0x01
CMD_MOVE = 0x02  # int32 target (motor-shaft counts)
CMD_QUERY = 0x03  # asks for an ENCODER report
# Unit → host
MSG_POSITION = 0x81  # int32 motor counts, sent every update period during motion
MSG_ARRIVED = 0x82  # uint8 command (HOME/MOVE), int32 target: the acknowledgement on arrival
MSG_ENCODER = 0x83  # int32 motor counts, uint16 axial counts, uint8 state: sent unrequested after ARRIVED
MSG_FAULT = 0x8F  # uint8 code, int32 motor counts

STATE_IDLE, STATE_MOVING, STATE_FAULT = 0, 1, 2
FAULTS = {
    0x01: "bad checksum in the last command",
    0x02: "unknown command",
    0x03: "target beyond the mechanical limits",
    0x04: "motor stall detected",
    0x05: "motor over-current",
}
PAYLOAD_LENGTHS = {CMD_HOME: 0, CMD_MOVE: 4, CMD_QUERY: 0, MSG_POSITION: 4, MSG_ARRIVED: 5, MSG_ENCODER: 7,
                   MSG_FAULT: 5}


class TiltProtocolError(DeviceError):
    """A tilt-unit frame is malformed (sync, length, checksum or type)."""


def crc8(data: bytes) -> int:
    """CRC-8, polynomial x^8 + x^2 + x + 1 (0x07), initial value 0, no reflection."""
    crc = 0
    for byte in bytes(data):
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def build_frame(msg_type: int, payload: bytes = b"") -> bytes:
    payload = bytes(payload)
    if len(payload) > MAX_PAYLOAD:
        raise InputError(f"tilt frame payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes([len(payload), msg_type]) + payload
    return bytes([SYNC]) + body + bytes([crc8(body)])


def parse_frame(frame: bytes) -> tuple[int, bytes]:
    """(type, payload) of one whole frame; :class:`TiltProtocolError` if it is not valid."""
    frame = bytes(frame)
    if len(frame) < 4 or frame[0] != SYNC:
        raise TiltProtocolError("tilt frame must start with A5 and hold at least 4 bytes")
    length = frame[1]
    if length > MAX_PAYLOAD or len(frame) != length + 4:
        raise TiltProtocolError(f"tilt frame length {length} does not match its {len(frame)} bytes")
    if crc8(frame[1:-1]) != frame[-1]:
        raise TiltProtocolError("tilt frame checksum mismatch")
    msg_type = frame[2]
    expected = PAYLOAD_LENGTHS.get(msg_type)
    if expected is None or expected != length:
        raise TiltProtocolError(f"tilt frame type {msg_type:02X} with {length} payload bytes is not defined")
    return msg_type, frame[3:-1]


@dataclass(frozen=True)
class TiltDrive:
    """Counts ↔ degrees of the paper's drive: 500 counts/rev on the motor shaft through 531:1 gearing, plus an
    absolute encoder on the tilt axis (its resolution is not in the paper; 12 bits by default)."""

    motor_counts_per_rev: int = 500
    gear_ratio: float = 531.0
    axial_counts_per_rev: int = 4096

    @property
    def counts_per_deg(self) -> float:
        return self.motor_counts_per_rev * self.gear_ratio / 360.0

    def deg_to_counts(self, deg: float) -> int:
        return int(round(deg * self.counts_per_deg))

    def counts_to_deg(self, counts: int) -> float:
        return counts / self.counts_per_deg

    def deg_to_axial(self, deg: float) -> int:
        return int(round(deg / 360.0 * self.axial_counts_per_rev)) % self.axial_counts_per_rev

    def axial_to_deg(self, axial: int) -> float:
        deg = (axial % self.axial_counts_per_rev) * 360.0 / self.axial_counts_per_rev
        return deg - 360.0 if deg > 180.0 else deg

    def fused_deg(self, motor_counts: int, axial_counts: int) -> tuple[float, bool]:
        """The angle from both encoders and whether they agree.

        Without quadrature decoding the motor-shaft count can drift; the axial encoder's global position bounds
        it. When they disagree by more than 1.5 axial steps the axial angle is used (coarser, but right)."""
        fine = self.counts_to_deg(motor_counts)
        coarse = self.axial_to_deg(axial_counts)
        agree = abs(fine - coarse) <= 1.5 * 360.0 / self.axial_counts_per_rev
        return (fine if agree else coarse), agree


@dataclass(frozen=True)
class TiltReading:
    """The encoder report after an arrival: the angle (degrees) and the raw counts it came from."""

    angle_deg: float
    motor_counts: int
    axial_counts: int
    encoders_agree: bool
    received_at: float


@dataclass(frozen=True)
class TiltTimeouts:
    reply: float = 0.5  # a QUERY's ENCODER report
    move_margin: float = 1.0  # added to the slowest travel time (18 °/s)
    min_speed_deg_s: float = 18.0
    poll: float = 0.25  # silence during a move after which the host asks for an encoder report
    read_slice: float = 0.02


class TiltUnit:
    """The tilt unit on a serial port (device path or pyserial URL).

    Limits (−75° … +15° by default) are enforced before anything is sent; every wait has a deadline, and a
    move that never ends in an ACK raises :class:`~terrain_rl.errors.DeviceTimeout` naming the port, the step
    and the last position reported.
    """

    def __init__(self, port: str, *, baud: int = 19200, drive: TiltDrive | None = None,
                 timeouts: TiltTimeouts | None = None, limits_deg: tuple[float, float] = (TILT_MIN_DEG, TILT_MAX_DEG),
                 threshold_counts: int = 8, name: str = "tilt unit"):
        self.port_url = str(port)
        self.baud = int(baud)
        self.drive = drive or TiltDrive()
        self.timeouts = timeouts or TiltTimeouts()
        self.limits_deg = (float(limits_deg[0]), float(limits_deg[1]))
        self.threshold_counts = int(threshold_counts)
        self.name = name
        self.serial: serial.SerialBase | None = None
        self.last_counts: int | None = None
        self.stats = {"bad_frames": 0, "queries": 0, "position_updates": 0}
        self._buffer = bytearray()

    def _where(self, step: str) -> str:
        return f"{self.name} on {self.port_url}: {step}"

    def open(self) -> TiltUnit:
        if self.serial is None:
            self.serial = open_port(self.port_url, self.baud, self.timeouts.read_slice, self.timeouts.reply,
                                    self._where("open"))
        return self

    def __enter__(self) -> TiltUnit:
        return self.open()

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        if self.serial is not None:
            try:
                self.serial.close()
            except PORT_ERRORS:
                pass  # the port is already gone
            finally:
                self.serial = None

    # --------------------------------------------------------------------------- bytes
    def _send(self, msg_type: int, payload: bytes, step: str, *, flush: bool) -> None:
        if self.serial is None:
            raise DeviceError(f"{self._where(step)}: the port is not open (call open() or use 'with')")
        try:
            if flush:
                self.serial.reset_input_buffer()
                self._buffer.clear()
            self.serial.write(build_frame(msg_type, payload))
            self.serial.flush()
        except PORT_ERRORS as exc:
            raise DeviceError(f"{self._where(step)}: the device vanished while writing ({exc})") from exc

    def _fill(self, need: int, deadline: float, step: str) -> bool:
        while len(self._buffer) < need:
            if time.monotonic() >= deadline:
                return False
            try:
                chunk = self.serial.read(need - len(self._buffer))
            except PORT_ERRORS as exc:
                raise DeviceError(f"{self._where(step)}: the device vanished while reading ({exc})") from exc
            self._buffer.extend(chunk)
        return True

    def read_frame(self, deadline: float, step: str) -> tuple[int, bytes] | None:
        """The next valid frame before ``deadline`` (resynchronising on A5), or None."""
        while True:
            if not self._fill(1, deadline, step):
                return None
            start = self._buffer.find(bytes([SYNC]))
            if start < 0:
                self._buffer.clear()
                continue
            del self._buffer[:start]
            if not self._fill(2, deadline, step):
                return None
            length = self._buffer[1]
            if length > MAX_PAYLOAD:
                self.stats["bad_frames"] += 1
                del self._buffer[:1]
                continue
            if not self._fill(length + 4, deadline, step):
                return None
            frame = bytes(self._buffer[: length + 4])
            try:
                parsed = parse_frame(frame)
            except TiltProtocolError:
                self.stats["bad_frames"] += 1
                del self._buffer[:1]
                continue
            del self._buffer[: length + 4]
            return parsed

    # --------------------------------------------------------------------------- motion
    def _reading(self, payload: bytes) -> tuple[TiltReading, int]:
        motor, axial, state = struct.unpack("<iHB", payload)
        angle, agree = self.drive.fused_deg(motor, axial)
        self.last_counts = motor
        return TiltReading(angle, motor, axial, agree, time.monotonic()), state

    def _fault(self, payload: bytes, step: str) -> DeviceError:
        code, counts = struct.unpack("<Bi", payload)
        what = FAULTS.get(code, f"fault code {code:02X}")
        return DeviceError(f"{self._where(step)}: the controller reported a fault: {what} "
                           f"(at {self.drive.counts_to_deg(counts):.3f}°)")

    def query(self, step: str = "query encoders") -> TiltReading:
        """Ask for an encoder report."""
        self.open()
        self._send(CMD_QUERY, b"", step, flush=True)
        deadline = time.monotonic() + self.timeouts.reply
        while True:
            frame = self.read_frame(deadline, step)
            if frame is None:
                raise DeviceTimeout(f"{self._where(step)}: no encoder report within {self.timeouts.reply:g} s")
            msg_type, payload = frame
            if msg_type == MSG_ENCODER:
                return self._reading(payload)[0]
            if msg_type == MSG_FAULT:
                raise self._fault(payload, step)

    def _travel(self, command: int, target_counts: int, distance_deg: float, step: str) -> TiltReading:
        timeouts = self.timeouts
        payload = struct.pack("<i", target_counts) if command == CMD_MOVE else b""
        self._send(command, payload, step, flush=True)
        start = time.monotonic()
        deadline = start + distance_deg / timeouts.min_speed_deg_s + timeouts.move_margin
        last_heard = start
        arrived = False
        while True:
            now = time.monotonic()
            if now >= deadline:
                where = ("never reported a position" if self.last_counts is None
                         else f"last reported {self.drive.counts_to_deg(self.last_counts):.3f}°")
                raise DeviceTimeout(f"{self._where(step)}: no arrival ACK within {deadline - start:.2f} s ({where}); "
                                    "the drive may have stalled or the unit is not answering")
            frame = self.read_frame(min(deadline, last_heard + timeouts.poll), step)
            if frame is None:
                # A lost ACK or report: ask the controller where it is rather than wait out the deadline.
                self.stats["queries"] += 1
                self._send(CMD_QUERY, b"", step, flush=False)
                last_heard = time.monotonic()
                continue
            last_heard = time.monotonic()
            msg_type, body = frame
            if msg_type == MSG_POSITION:
                self.stats["position_updates"] += 1
                self.last_counts = struct.unpack("<i", body)[0]
            elif msg_type == MSG_ARRIVED:
                acked, acked_target = struct.unpack("<Bi", body)
                arrived = acked == command and (command == CMD_HOME or acked_target == target_counts)
            elif msg_type == MSG_ENCODER:
                reading, state = self._reading(body)
                near = abs(reading.motor_counts - target_counts) <= self.threshold_counts
                if (arrived or state == STATE_IDLE) and near:
                    return reading
            elif msg_type == MSG_FAULT:
                raise self._fault(body, step)

    def home(self) -> TiltReading:
        """Drive to home (0°) and return the encoder report."""
        self.open()
        lo, hi = self.limits_deg
        return self._travel(CMD_HOME, 0, max(abs(lo), abs(hi)), "home")

    def move_to(self, angle_deg: float) -> TiltReading:
        """Move to ``angle_deg`` (within the limits, checked before anything is sent); wait for the ACK and the
        encoder report."""
        lo, hi = self.limits_deg
        validate_tilt(angle_deg)
        if not lo - 1e-9 <= angle_deg <= hi + 1e-9:
            raise InputError(f"tilt angle {angle_deg:g}° is outside this unit's limits {lo:g}° … {hi:g}°")
        self.open()
        target = self.drive.deg_to_counts(angle_deg)
        start = self.drive.counts_to_deg(self.last_counts) if self.last_counts is not None else max(abs(lo), abs(hi))
        distance = abs(angle_deg - start)
        return self._travel(CMD_MOVE, target, distance, f"move to {angle_deg:.3f}°")
