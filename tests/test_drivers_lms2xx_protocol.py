"""The LMS2xx byte protocol's edges, from the fact sheet (shared/docs/lms2xx-protocol.md, copied as figures here)."""

import struct

import numpy as np
import pytest

from terrain_rl.drivers import lms2xx_protocol as P
from terrain_rl.errors import InputError


def test_reply_sizes_are_the_fact_sheets():
    # "31 — status → B1 (154-byte payload)"; "77 needs installation mode and 34 data bytes"
    assert P.STATUS_PAYLOAD_LEN == 154 and P.CONFIG_LEN == 34


@pytest.mark.parametrize("data", [b"", *[bytes([b]) for b in range(256)], b"\x02\x00"])
def test_the_fast_crc_is_the_fact_sheets_for_empty_and_one_byte_inputs(data):
    assert P.crc16(data) == P.crc16_reference(data)
    assert P.crc16(b"") == 0


def test_every_address_byte_frames_and_nothing_else():
    for address, payload in ((0x00, b"\x31"), (0x7F, b"\x31"), (0x80, b"\xb1\x10"), (0xFF, b"\xb1\x10")):
        assert P.parse_telegram(P.build_telegram(payload, address)).address == address
    for bad in (-1, 0x100):
        with pytest.raises(InputError, match="address"):
            P.build_telegram(b"\x31", bad)


def test_a_response_without_its_status_byte_is_refused():
    # a response (address bit 0x80) carries command, data, then the status byte: one byte is too few
    head = bytes([P.STX, 0x80]) + struct.pack("<H", 1) + b"\xb1"
    with pytest.raises(P.LMSProtocolError, match="no status byte"):
        P.parse_telegram(head + struct.pack("<H", P.crc16(head)))
    head = bytes([P.STX, 0x80]) + struct.pack("<H", 2) + b"\xb1\x10"
    telegram = P.parse_telegram(head + struct.pack("<H", P.crc16(head)))
    assert telegram.command == 0xB1 and telegram.data == b"" and telegram.status == 0x10


def _b0(data: bytes, status: int = 0x10) -> bytes:
    return P.build_telegram(b"\xb0" + data + bytes([status]), 0x80)


def test_a_b0_reply_shorter_than_its_count_is_refused_and_extra_bytes_are_kept():
    word_a = 3 | (1 << 14)  # three values, mm
    values = struct.pack("<3H", 1000, 2500, 123)
    for carried in (4, 5):  # two whole values, with and without half of a third: "2" either way, and nothing after
        with pytest.raises(P.LMSProtocolError, match="announces 3 values but carries only 2$"):
            P.parse_b0(P.parse_telegram(_b0(struct.pack("<H", word_a) + values[:carried])))
    scan = P.parse_b0(P.parse_telegram(_b0(struct.pack("<H", word_a) + values + b"\x07\x09")))
    np.testing.assert_allclose(scan.ranges, [1.0, 2.5, 0.123], rtol=0, atol=1e-12)
    assert scan.extra == b"\x07\x09" and len(scan) == 3


def test_encode_b0_writes_millimetres_by_default_and_at_most_a_frames_worth():
    scan = P.parse_b0(P.parse_telegram(P.encode_b0([1000, 2500])))
    assert scan.units == "mm"
    np.testing.assert_allclose(scan.ranges, [1.0, 2.5], rtol=0, atol=1e-12)
    # the largest frame is 812 bytes (401 values at 0.25°); one value more is refused by name
    assert len(P.parse_b0(P.parse_telegram(P.encode_b0(np.zeros(401, np.uint16))))) == 401
    with pytest.raises(InputError, match="812-byte maximum"):
        P.encode_b0(np.zeros(402, np.uint16))


def test_the_protocol_constants_are_the_fact_sheets():
    # Values as SICK's telegram listing gives them (the fact sheet's "Frame", "Handshake", "Commands", "B0" parts).
    assert (P.STX, P.ACK, P.NAK, P.MAX_FRAME, P.RESPONSE_ADDRESS_BIT, P.NOT_ALLOWED) == (0x02, 0x06, 0x15, 812, 0x80,
                                                                                        0x92)
    assert (P.MODE_INSTALLATION, P.MODE_STREAM, P.MODE_ON_REQUEST) == (0x00, 0x24, 0x25)
    assert P.INSTALLATION_PASSWORD == bytes.fromhex("5349434B5F4C4D53")
    assert P.BAUD_MODES == {38400: 0x40, 19200: 0x41, 9600: 0x42, 500000: 0x48}
    assert P.BAUD_WORDS == {9600: 0x8067, 19200: 0x8033, 38400: 0x8019, 500000: 0x8001}
    assert (P.STATUS_MODE, P.STATUS_STATUS, P.STATUS_ANGLE, P.STATUS_RESOLUTION, P.STATUS_BAUD,
            P.STATUS_UNITS) == (8, 9, 107, 109, 116, 122)
    assert P.CONFIG_UNITS_OFFSET == 6 and P.UNITS_CODES == {"cm": 0x00, "mm": 0x01}
    assert (P.FIELD_A_BIT, P.FIELD_B_BIT, P.DAZZLE_BIT, P.RANGE_MASK) == (0x2000, 0x4000, 0x8000, 0x1FFF)
    assert {code: reason.name for code, reason in P.CODE_REASONS.items()} == {
        0x1FFF: "NO_ECHO", 0x1FFE: "DAZZLE", 0x1FFD: "OVERFLOW", 0x1FFB: "LOW_SNR", 0x1FFA: "READ_ERROR",
        0x1FF7: "OUT_OF_RANGE"}
    assert P.UNIT_SCALE == {0: 0.01, 1: 0.001} and P.UNIT_NAMES == {0: "cm", 1: "mm"}


def test_the_lowest_code_is_a_code_and_the_value_below_it_a_range():
    scan = P.parse_b0(P.parse_telegram(P.encode_b0([0x1FF6, 0x1FF7, 0x1FF9])))
    assert np.isfinite(scan.ranges[0]) and scan.ranges[0] == pytest.approx(0x1FF6 / 1000)
    assert np.isnan(scan.ranges[1:]).all()


def test_a_b0_too_short_names_how_many_values_it_carries():
    word_a = 5 | (1 << 14)
    with pytest.raises(P.LMSProtocolError, match="carries only 3"):
        P.parse_b0(P.parse_telegram(_b0(struct.pack("<H", word_a) + b"\x00\x01" * 3 + b"\x00")))


def test_an_oversized_frame_is_refused_with_its_size():
    with pytest.raises(InputError, match="telegram of 813 bytes"):
        P.build_telegram(b"\x30" * 807)


@pytest.mark.parametrize("partial, interlaced", [(0, False), (1, False), (2, True), (3, True), (3, False)])
def test_word_a_carries_the_partial_scan_number_and_the_interlaced_bit(partial, interlaced):
    # fact sheet, B0: word A bits 0–9 N, bits 11–12 the partial-scan number, bit 13 partial/interlaced, 14–15 units
    word_a = 3 | (partial << 11) | (int(interlaced) << 13) | (1 << 14)
    scan = P.parse_b0(P.parse_telegram(_b0(struct.pack("<H", word_a) + struct.pack("<3H", 1000, 2500, 123))))
    assert (scan.partial, scan.interlaced, scan.units, len(scan)) == (partial, interlaced, "mm", 3)
    np.testing.assert_allclose(scan.ranges, [1.0, 2.5, 0.123], rtol=0, atol=1e-12)


def test_a_b0_reply_of_word_a_alone_is_an_empty_scan_and_a_zero_status_is_kept():
    scan = P.parse_b0(P.parse_telegram(_b0(struct.pack("<H", 1 << 14), status=0x00)))
    assert len(scan) == 0 and scan.units == "mm" and scan.status == 0 and scan.extra == b""
    with pytest.raises(P.LMSProtocolError, match="word A"):
        P.parse_b0(P.parse_telegram(_b0(b"\x00")))


def test_the_fast_crc_equals_the_reference_past_the_end_of_its_table():
    # frames up to the table's reach use the table, longer ones the shift-by-shift reference: both agree
    rows = P._crc_tables().shape[0]
    data = np.random.default_rng(0).integers(0, 256, rows + 12, dtype=np.uint8).tobytes()
    for n in range(rows - 12, rows + 12):
        assert P.crc16(data[:n]) == P.crc16_reference(data[:n]), n


def test_a_frame_too_short_to_hold_a_command_or_starting_wrong_is_refused_by_what_it_holds():
    head = bytes([P.STX, 0x00]) + struct.pack("<H", 0)  # no command byte: six bytes with a good CRC
    with pytest.raises(P.LMSProtocolError, match=r"too short \(6 bytes; at least 7\)"):
        P.parse_telegram(head + struct.pack("<H", P.crc16(head)))
    with pytest.raises(P.LMSProtocolError, match="starts with 55, not STX"):
        P.parse_telegram(b"\x55\x00\x01\x00\x31\x15\x12")
    with pytest.raises(P.LMSProtocolError, match="says 1 payload bytes but the frame has 2"):
        P.parse_telegram(b"\x02\x00\x01\x00\x31\x00\x15\x12")


def test_the_first_code_value_is_a_code_even_alone_and_the_value_below_it_a_range():
    # fact sheet: "1FF7 above maximum range"; every value from there up is a code, an unlisted one a read error
    for raw, reason in ((0x1FF7, P.Reason.OUT_OF_RANGE), (0x1FF8, P.Reason.READ_ERROR), (0x1FFE, P.Reason.DAZZLE)):
        ranges, reasons = P.decode_values(np.array([raw]), 1)  # alone: no other code in the scan
        assert reasons.tolist() == [reason] and np.isnan(ranges[0]), hex(raw)
    ranges, reasons = P.decode_values(np.array([0x1FF6]), 1)
    assert reasons.tolist() == [P.Reason.OK] and ranges[0] == pytest.approx(8.182, abs=1e-12)


@pytest.mark.parametrize("frame", ["a string", [300, 2], 3.5], ids=["str", "byte out of range", "float"])
def test_a_frame_that_is_not_bytes_is_refused_as_a_protocol_error(frame):
    with pytest.raises(P.LMSProtocolError, match="frame must be bytes"):
        P.parse_telegram(frame)


def test_a_scan_made_by_hand_and_a_b0_parsed_without_a_time_are_whole_clear_scans_at_time_zero():
    scan = P.Scan(ranges=np.zeros(2), reasons=np.zeros(2, np.uint8), field_a=np.zeros(2, bool),
                  field_b=np.zeros(2, bool), raw=np.zeros(2, np.uint16), units="mm")
    assert (scan.partial, scan.interlaced, scan.status, scan.extra, scan.received_at) == (0, False, 0, b"", 0.0)
    assert P.parse_b0(P.parse_telegram(P.encode_b0([1000]))).received_at == 0.0
