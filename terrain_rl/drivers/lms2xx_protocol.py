"""The SICK LMS2xx byte protocol: checksum, telegrams, command codes and the B0 measured-values frame.

Pure functions and constants, no serial port: :mod:`terrain_rl.drivers.lms2xx` (the serial session) speaks
through them, and the LMS200 emulator (:mod:`terrain_rl.drivers.emulate.lms200`) uses nothing else. The facts
follow SICK's telegram listing (the fact sheet's test vectors are checked byte for byte in
``tests/test_drivers_lms2xx.py``); see ``docs/drivers.md``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from ..errors import DeviceError, InputError
from ..rangeimage import Reason

STX = 0x02
ACK = 0x06
NAK = 0x15
MAX_FRAME = 812
RESPONSE_ADDRESS_BIT = 0x80
NOT_ALLOWED = 0x92

# Operating modes (data of command 20).
MODE_INSTALLATION = 0x00
MODE_STREAM = 0x24
MODE_ON_REQUEST = 0x25
INSTALLATION_PASSWORD = b"SICK_LMS"

#: Baud rate → mode byte of command 20, and the baud word in the status reply.
BAUD_MODES = {38400: 0x40, 19200: 0x41, 9600: 0x42, 500000: 0x48}
BAUD_WORDS = {9600: 0x8067, 19200: 0x8033, 38400: 0x8019, 500000: 0x8001}

# Status reply (B1) offsets, counting the B1 byte as index 0.
STATUS_MODE, STATUS_STATUS, STATUS_ANGLE, STATUS_RESOLUTION, STATUS_BAUD, STATUS_UNITS = 8, 9, 107, 109, 116, 122
STATUS_PAYLOAD_LEN = 154  # B1 byte + 152 data bytes + status byte (the length field)

#: Configuration (74 / 77): 34 data bytes; byte E (data offset 6) is the range unit: 00 cm, 01 mm.
CONFIG_LEN = 34
CONFIG_UNITS_OFFSET = 6
UNITS_CODES = {"cm": 0x00, "mm": 0x01}

# 13-bit range codes that are not distances.
RANGE_MASK = 0x1FFF
FIELD_A_BIT, FIELD_B_BIT, DAZZLE_BIT = 0x2000, 0x4000, 0x8000
CODE_REASONS = {
    0x1FFF: Reason.NO_ECHO,
    0x1FFE: Reason.DAZZLE,
    0x1FFD: Reason.OVERFLOW,
    0x1FFB: Reason.LOW_SNR,
    0x1FFA: Reason.READ_ERROR,
    0x1FF7: Reason.OUT_OF_RANGE,
}
FIRST_CODE = 0x1FF7  # every 13-bit value from here up is a code (unlisted ones count as read errors)
UNIT_SCALE = {0: 0.01, 1: 0.001}  # word A bits 14-15 → metres per count
UNIT_NAMES = {0: "cm", 1: "mm"}


class LMSProtocolError(DeviceError):
    """A frame from (or for) the LMS2xx is malformed: the driver's one error type for bad bytes."""


# ---------------------------------------------------------------------------------------------- checksum
def _crc_tables(max_len: int = MAX_FRAME + 16) -> np.ndarray:
    """``table[k, b]`` = the register contribution of byte value ``b`` shifted ``k`` times.

    The LMS register shifts once per byte (multiply by x modulo x^16 + 0x8005) and XORs in the 16-bit word
    ``prev << 8 | b``. That is linear over GF(2), so the final register is the XOR of each byte's contribution
    after the shifts that follow it: a table lookup per byte that numpy can do for a whole frame at once.
    """
    table = np.empty((max_len, 256), dtype=np.uint32)
    row = np.arange(256, dtype=np.uint32)
    for k in range(max_len):
        table[k] = row
        carry = (row & 0x8000) != 0
        row = (row << 1) & 0xFFFF
        row[carry] ^= 0x8005
    return table


_CRC_TABLE = _crc_tables()


def crc16_reference(data: bytes) -> int:
    """The checksum exactly as the fact sheet states it (one shift per byte); the slow reference."""
    reg = 0
    prev = 0
    for b in data:
        carry = reg & 0x8000
        reg = (reg << 1) & 0xFFFF
        if carry:
            reg ^= 0x8005
        reg ^= (prev << 8) | b
        prev = b
    return reg


def crc16(data) -> int:
    """The LMS2xx checksum of ``data`` (every byte from STX through the last byte before the CRC)."""
    buf = np.frombuffer(bytes(data), dtype=np.uint8)
    n = buf.size
    if n == 0:
        return 0
    if n > _CRC_TABLE.shape[0] - 8:
        return crc16_reference(bytes(data))
    shifts = np.arange(n - 1, -1, -1)
    value = np.bitwise_xor.reduce(_CRC_TABLE[shifts, buf])
    # The high byte of byte i's word is byte i-1: it is shifted 8 more times than the low byte.
    value ^= np.bitwise_xor.reduce(_CRC_TABLE[shifts[1:] + 8, buf[:-1]]) if n > 1 else 0
    return int(value)


# ---------------------------------------------------------------------------------------------- telegrams
@dataclass(frozen=True)
class Telegram:
    """One parsed frame. ``status`` is the trailing status byte of a response (None for a request)."""

    address: int
    command: int
    data: bytes
    status: int | None = None

    @property
    def is_response(self) -> bool:
        return bool(self.address & RESPONSE_ADDRESS_BIT)


def build_telegram(payload: bytes, address: int = 0) -> bytes:
    """Frame ``payload`` (command byte + data, and the status byte of a response) with STX, address, length
    and checksum."""
    payload = bytes(payload)
    if not payload:
        raise InputError("an LMS2xx telegram needs at least a command byte")
    if not 0 <= address <= 0xFF:
        raise InputError(f"LMS2xx address must be a byte, got {address}")
    if len(payload) + 6 > MAX_FRAME:
        raise InputError(f"LMS2xx telegram of {len(payload) + 6} bytes exceeds the {MAX_FRAME}-byte maximum")
    head = bytes([STX, address]) + struct.pack("<H", len(payload)) + payload
    return head + struct.pack("<H", crc16(head))


def parse_telegram(frame) -> Telegram:
    """Parse one whole frame; raise :class:`LMSProtocolError` for anything that is not a valid telegram."""
    try:
        frame = bytes(frame)
    except (TypeError, ValueError) as exc:
        raise LMSProtocolError(f"LMS2xx frame must be bytes, got {type(frame).__name__}") from exc
    if len(frame) < 7:
        raise LMSProtocolError(f"LMS2xx frame too short ({len(frame)} bytes; at least 7)")
    if frame[0] != STX:
        raise LMSProtocolError(f"LMS2xx frame starts with {frame[0]:02X}, not STX 02")
    length = frame[2] | (frame[3] << 8)
    if length + 6 != len(frame):
        raise LMSProtocolError(f"LMS2xx frame length field says {length} payload bytes but the frame has "
                               f"{len(frame) - 6}")
    if len(frame) > MAX_FRAME:
        raise LMSProtocolError(f"LMS2xx frame of {len(frame)} bytes exceeds the {MAX_FRAME}-byte maximum")
    expected = crc16(frame[:-2])
    got = frame[-2] | (frame[-1] << 8)
    if expected != got:
        raise LMSProtocolError(f"LMS2xx frame CRC mismatch (got {got:04X}, computed {expected:04X})")
    address = frame[1]
    payload = frame[4:-2]
    if address & RESPONSE_ADDRESS_BIT:
        if len(payload) < 2:
            raise LMSProtocolError("LMS2xx response has no status byte")
        return Telegram(address, payload[0], payload[1:-1], payload[-1])
    return Telegram(address, payload[0], payload[1:], None)


# ---------------------------------------------------------------------------------------------- B0 scans
@dataclass
class Scan:
    """One planar scan decoded from a B0 frame.

    ``ranges`` in metres (NaN where the value is a code or dazzled), ``reasons`` per sample, the field bits,
    the raw 16-bit words, the unit, and the host time it arrived.
    """

    ranges: np.ndarray
    reasons: np.ndarray
    field_a: np.ndarray
    field_b: np.ndarray
    raw: np.ndarray
    units: str
    partial: int = 0
    interlaced: bool = False
    status: int = 0
    extra: bytes = b""
    received_at: float = 0.0

    def __len__(self) -> int:
        return self.ranges.size


def decode_values(raw: np.ndarray, unit_code: int) -> tuple[np.ndarray, np.ndarray]:
    """Ranges (m) and reasons from raw 16-bit B0 value words in the default measuring mode."""
    raw = np.asarray(raw, dtype=np.uint16)
    value = raw & RANGE_MASK
    reasons = np.zeros(raw.shape, dtype=np.uint8)
    codes = value >= FIRST_CODE
    if codes.any():
        reasons[codes] = Reason.READ_ERROR
        for code, reason in CODE_REASONS.items():
            reasons[value == code] = reason
    reasons[(raw & DAZZLE_BIT) != 0] = Reason.DAZZLE
    ranges = value.astype(np.float64) * UNIT_SCALE[unit_code]
    ranges[reasons != Reason.OK] = np.nan
    return ranges, reasons


def parse_b0(telegram: Telegram, received_at: float = 0.0) -> Scan:
    """Decode a B0 telegram into a :class:`Scan`; raise :class:`LMSProtocolError` if it is inconsistent."""
    if telegram.command != 0xB0:
        raise LMSProtocolError(f"expected a B0 measured-values reply, got {telegram.command:02X}")
    data = telegram.data
    if len(data) < 2:
        raise LMSProtocolError("B0 reply too short for its word A")
    word_a = data[0] | (data[1] << 8)
    count = word_a & 0x3FF
    unit_code = (word_a >> 14) & 0x3
    if unit_code not in UNIT_SCALE:
        raise LMSProtocolError(f"B0 reply has unknown unit code {unit_code} in word A")
    end = 2 + 2 * count
    if len(data) < end:
        raise LMSProtocolError(f"B0 reply announces {count} values but carries only {(len(data) - 2) // 2}")
    raw = np.frombuffer(data, dtype="<u2", count=count, offset=2).astype(np.uint16)
    ranges, reasons = decode_values(raw, unit_code)
    return Scan(
        ranges=ranges, reasons=reasons, field_a=(raw & FIELD_A_BIT) != 0, field_b=(raw & FIELD_B_BIT) != 0,
        raw=raw, units=UNIT_NAMES[unit_code], partial=(word_a >> 11) & 0x3, interlaced=bool(word_a & 0x2000),
        status=telegram.status or 0, extra=bytes(data[end:]), received_at=received_at,
    )


def encode_b0(raw_values, unit_code: int = 1, status: int = 0x10, address: int = 0x80) -> bytes:
    """A B0 frame for raw value words (used by the emulator and the tests)."""
    raw = np.asarray(raw_values, dtype="<u2")
    # build_telegram refuses more than a frame's worth (401 values), well inside word A's 10-bit count
    word_a = raw.size | (unit_code << 14)
    payload = b"\xb0" + struct.pack("<H", word_a) + raw.tobytes() + bytes([status])
    return build_telegram(payload, address)


def frame_bytes(values: int) -> int:
    """Bytes on the wire of a B0 frame with ``values`` values (372 for 181, 732 for 361, 812 for 401)."""
    return 4 + 1 + 2 + 2 * values + 1 + 2


def transmit_time_s(n_bytes: int, baud: int) -> float:
    """Seconds to send ``n_bytes`` at ``baud`` (8N1: 10 bits per byte)."""
    return n_bytes * 10.0 / baud
