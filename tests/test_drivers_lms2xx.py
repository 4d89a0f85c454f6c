"""LMS2xx protocol: every fact-sheet test vector byte for byte, B0 decoding, fuzzing, and the driver against
the emulator on a real pseudo-terminal."""

from __future__ import annotations

import struct

import numpy as np
import pytest
import serial
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from terrain_rl.drivers import lms2xx as L
from terrain_rl.drivers import lms2xx_protocol as P
from terrain_rl.drivers.emulate import FlatGround, LMS200Emulator, quantise
from terrain_rl.errors import DeviceError, InputError
from terrain_rl.rangeimage import Mount, Reason, sensor_rays

# The fact sheet's vectors (SICK telegram listing 8007954, cross-checked), copied here: (payload, frame).
REQUEST_VECTORS = {
    "status request 31": (b"\x31", "02 00 01 00 31 15 12"),
    "request values 30 01": (b"\x30\x01", "02 00 02 00 30 01 31 18"),
    "mode 25": (b"\x20\x25", "02 00 02 00 20 25 35 08"),
    "mode 24": (b"\x20\x24", "02 00 02 00 20 24 34 08"),
    "installation mode + password": (b"\x20\x00SICK_LMS", "02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 BE C5"),
    "variant 100/1": (b"\x3b\x64\x00\x64\x00", "02 00 05 00 3B 64 00 64 00 1D 0F"),
    "variant 180/0.5": (b"\x3b\xb4\x00\x32\x00", "02 00 05 00 3B B4 00 32 00 3B 1F"),
    "baud 38400": (b"\x20\x40", "02 00 02 00 20 40 50 08"),
    "baud 19200": (b"\x20\x41", "02 00 02 00 20 41 51 08"),
    "baud 9600": (b"\x20\x42", "02 00 02 00 20 42 52 08"),
    "baud 500k": (b"\x20\x48", "02 00 02 00 20 48 58 08"),
    "variant 180/1": (b"\x3b\xb4\x00\x64\x00", "02 00 05 00 3B B4 00 64 00 97 49"),
    "type 3A": (b"\x3a", "02 00 01 00 3A 1E 12"),
    "errors 32": (b"\x32", "02 00 01 00 32 16 12"),
    "reset 10": (b"\x10", "02 00 01 00 10 34 12"),
}
RESPONSE_VECTORS = {
    "A0 OK": (0xA0, b"\x00", 0x10, "02 80 03 00 A0 00 10 16 0A"),
    "A0 refused": (0xA0, b"\x01", 0x10, "02 80 03 00 A0 01 10 14 0B"),
    "BB OK 180/0.5": (0xBB, b"\x01\xb4\x00\x32\x00", 0x10, "02 80 07 00 BB 01 B4 00 32 00 10 03 9D"),
    "not allowed 92": (0x92, b"", 0x10, "02 80 02 00 92 10 7F 33"),
    "B0 mm": (0xB0, bytes.fromhex("0540E803C409FF1FFE1F7B20"), 0x10,
              "02 80 0E 00 B0 05 40 E8 03 C4 09 FF 1F FE 1F 7B 20 10 76 B1"),
}
B0_VECTOR = bytes.fromhex("02 80 0E 00 B0 05 40 E8 03 C4 09 FF 1F FE 1F 7B 20 10 76 B1")

# Deadlines far above the few ms the emulator needs to answer (even with both cores of a 2-core machine busy),
# so only a probe at a rate the emulator does not listen at can time out.
PATIENT = L.LMSTimeouts(ack=0.5, reply=1.0, mode_switch=3.0, config_write=3.0, probe=0.5, baud_settle=0.01)


@pytest.mark.parametrize("name", sorted(REQUEST_VECTORS))
def test_request_vectors_byte_for_byte(name):
    payload, expected = REQUEST_VECTORS[name]
    frame = P.build_telegram(payload)
    assert frame == bytes.fromhex(expected)
    assert P.crc16(frame[:-2]) == P.crc16_reference(frame[:-2]) == struct.unpack("<H", frame[-2:])[0]
    telegram = P.parse_telegram(frame)
    assert (telegram.address, telegram.command, telegram.data, telegram.status) == (0, payload[0], payload[1:], None)


@pytest.mark.parametrize("name", sorted(RESPONSE_VECTORS))
def test_response_vectors_byte_for_byte(name):
    code, data, status, expected = RESPONSE_VECTORS[name]
    frame = bytes.fromhex(expected)
    assert P.build_telegram(bytes([code]) + data + bytes([status]), address=0x80) == frame
    telegram = P.parse_telegram(frame)
    assert telegram.is_response and telegram.command == code and telegram.data == data and telegram.status == status


def test_b0_vector_decodes_ranges_reasons_and_field_bits():
    scan = P.parse_b0(P.parse_telegram(B0_VECTOR))
    assert scan.units == "mm" and len(scan) == 5 and scan.status == 0x10
    np.testing.assert_array_equal(scan.raw, [1000, 2500, 0x1FFF, 0x1FFE, 0x207B])
    np.testing.assert_allclose(scan.ranges[[0, 1, 4]], [1.0, 2.5, 0.123])
    assert np.isnan(scan.ranges[2]) and np.isnan(scan.ranges[3])
    assert list(scan.reasons) == [Reason.OK, Reason.OK, Reason.NO_ECHO, Reason.DAZZLE, Reason.OK]
    assert list(scan.field_a) == [False, False, False, False, True] and not scan.field_b.any()
    assert P.encode_b0(scan.raw, unit_code=1) == B0_VECTOR


def test_all_range_codes_dazzle_bit_and_cm_units():
    raw = [0x1FFF, 0x1FFE, 0x1FFD, 0x1FFB, 0x1FFA, 0x1FF7, 0x1FF9, 0x8000 | 500, 0x4000 | 250, 123]
    scan = P.parse_b0(P.parse_telegram(P.encode_b0(raw, unit_code=0)))
    assert scan.units == "cm"
    assert list(scan.reasons) == [Reason.NO_ECHO, Reason.DAZZLE, Reason.OVERFLOW, Reason.LOW_SNR,
                                  Reason.READ_ERROR, Reason.OUT_OF_RANGE, Reason.READ_ERROR, Reason.DAZZLE,
                                  Reason.OK, Reason.OK]
    np.testing.assert_allclose(scan.ranges[-2:], [2.5, 1.23])
    assert scan.field_b[-2] and np.isnan(scan.ranges[:8]).all()


def test_frame_sizes_match_the_fact_sheet():
    assert [P.frame_bytes(n) for n in (181, 361, 401)] == [372, 732, 812]
    assert len(P.encode_b0(np.zeros(401))) == 812
    assert round(P.transmit_time_s(372, 38400) * 1000) == 97


def test_bad_frames_raise_the_driver_error():
    frame = bytearray(B0_VECTOR)
    frame[-1] ^= 1
    with pytest.raises(P.LMSProtocolError, match="CRC"):
        P.parse_telegram(frame)
    with pytest.raises(P.LMSProtocolError, match="length"):
        P.parse_telegram(B0_VECTOR[:-1])
    with pytest.raises(P.LMSProtocolError, match="STX"):
        P.parse_telegram(b"\x03" + B0_VECTOR[1:])
    with pytest.raises(InputError):
        P.build_telegram(b"")
    assert issubclass(P.LMSProtocolError, DeviceError)


def _mutations():
    valid = [bytes.fromhex(v[1]) for v in REQUEST_VECTORS.values()] + [bytes.fromhex(v[3]) for v in
                                                                      RESPONSE_VECTORS.values()]
    return st.tuples(st.sampled_from(valid), st.lists(st.tuples(st.integers(0, 900), st.integers(0, 255),
                                                                st.sampled_from(["set", "del", "ins"])),
                                                      max_size=4))


def _parse_all(data: bytes):
    try:
        telegram = P.parse_telegram(data)
        if telegram.command == 0xB0:
            P.parse_b0(telegram)
    except P.LMSProtocolError:
        pass


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=900))
def test_fuzz_random_frames_raise_only_the_driver_error(data):
    _parse_all(data)
    _parse_all(b"\x02\x80" + data)


@settings(max_examples=400, deadline=None)
@given(_mutations())
def test_fuzz_mutated_frames_raise_only_the_driver_error(case):
    frame, edits = case
    frame = bytearray(frame)
    for pos, value, how in edits:
        pos = pos % (len(frame) + 1)
        if how == "set" and pos < len(frame):
            frame[pos] = value
        elif how == "del" and pos < len(frame):
            del frame[pos]
        else:
            frame.insert(pos, value)
    _parse_all(bytes(frame))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 0xFFFF), min_size=1, max_size=401), st.integers(0, 1))
def test_fuzz_b0_round_trip_and_fast_crc_matches_reference(values, unit):
    frame = P.encode_b0(values, unit_code=unit)
    assert P.crc16(frame[:-2]) == P.crc16_reference(frame[:-2])
    scan = P.parse_b0(P.parse_telegram(frame))
    np.testing.assert_array_equal(scan.raw, values)
    assert np.array_equal(np.isfinite(scan.ranges), scan.reasons == Reason.OK)


def test_loop_url_reads_a_response_frame_with_resync():
    port = serial.serial_for_url("loop://", timeout=0.05)
    driver = L.LMS2xx("loop://", timeouts=PATIENT)
    driver.serial = port
    try:
        port.write(b"\x02\x00garbage\x02\x80\x03" + B0_VECTOR)  # noise and a false start before the frame
        import time

        telegram = driver.read_frame(time.monotonic() + 5.0)  # the bytes are there: returns at once
        assert telegram is not None and telegram.command == 0xB0
        assert driver.stats["resyncs"] >= 1
        assert driver.read_frame(time.monotonic() + 0.1) is None  # nothing more: returns on time, no hang
    finally:
        port.close()


def test_quantise_rounds_like_numpy_and_marks_beyond_max():
    ranges = np.array([1.0005, 1.0015, 8.2, 70.0, np.nan])
    reasons = np.array([0, 0, 0, 0, Reason.NO_ECHO], dtype=np.uint8)
    mm = quantise(ranges, reasons, "mm")
    np.testing.assert_array_equal(mm, [np.round(1000.5), np.round(1001.5), 0x1FF7, 0x1FF7, 0x1FFF])
    assert quantise(ranges, reasons, "cm")[3] == 7000


# ------------------------------------------------------------------------------------- driver ↔ emulator
@pytest.fixture
def emulator():
    with LMS200Emulator(FlatGround(), lambda: np.deg2rad(-30.0)) as emu:
        yield emu


def test_initialise_detects_baud_switches_rate_variant_and_writes_units_once(emulator):
    with L.LMS2xx(emulator.path, timeouts=PATIENT) as lms:
        status = lms.initialise(baud=38400, fov_deg=100, resolution_deg=0.5, units="mm")
        assert lms.baud == 38400 and emulator.baud == 38400
        assert (status.mode, status.fov_deg, status.resolution_deg, status.baud, status.units) == (
            0x25, 100, 0.5, 38400, "mm")
        assert lms.type_string == "LMS200;30106"
        assert emulator.config_writes == 1
        assert lms.set_units("mm") is False and emulator.config_writes == 1  # unchanged: no EEPROM write
        scan = lms.read_scan()
        assert len(scan) == 201 and scan.units == "mm"
        origins, directions = sensor_rays(Mount(), emulator.beam_angles_rad(), [np.deg2rad(-30.0)])
        expected, reasons, _ = FlatGround().measure_rays(np.repeat(origins, 201, axis=0), directions[0], units="mm")
        np.testing.assert_array_equal(scan.ranges, P.decode_values(quantise(expected, reasons, "mm"), 1)[0])
        assert np.isfinite(scan.ranges).sum() > 100
    assert emulator.baud == 9600 and emulator.mode == P.MODE_ON_REQUEST  # close() restored the defaults


@pytest.mark.parametrize("start_baud", [19200, 38400])
def test_detect_baud_finds_a_device_left_at_another_rate(start_baud):
    with LMS200Emulator(FlatGround(), baud=start_baud) as emu, L.LMS2xx(emu.path, timeouts=PATIENT) as lms:
        assert lms.detect_baud() == start_baud
        assert lms.status().baud == start_baud


def test_stream_yields_scans_and_returns_to_mode_25(emulator):
    with L.LMS2xx(emulator.path, timeouts=PATIENT) as lms:
        lms.initialise(baud=38400, fov_deg=180, resolution_deg=1.0, units="cm")
        stream = lms.stream()
        scans = [next(stream) for _ in range(5)]
        stream.close()
        assert emulator.mode == P.MODE_ON_REQUEST and emulator.scans_sent >= 5
        assert all(len(s) == 181 and s.units == "cm" for s in scans)
        assert len(lms.read_scan()) == 181  # on-request mode works again after streaming


class RecordingScene:
    """A scene that writes down the rays it is asked about and answers with the ranges and reasons it was given."""

    def __init__(self, ranges, reasons):
        self.ranges, self.reasons = ranges, reasons
        self.asked = []

    def measure_rays(self, origins, directions, *, units):
        self.asked.append((np.array(origins), np.array(directions), units))
        return self.ranges.copy(), self.reasons.copy(), np.full(self.ranges.shape, -1, dtype=np.int16)


def test_the_emulator_asks_its_scene_for_the_rays_of_the_line_and_sends_the_answer_as_b0_codes():
    mount = Mount(top_height=1.2, pivot_below_top=0.1, pivot_forward=0.3, scan_offset=(0.01, 0.05, 0.02))
    tilt = np.deg2rad(-20.0)
    ranges = np.linspace(0.5, 8.0, 101)
    reasons = np.zeros(101, dtype=np.uint8)
    for i, reason in ((3, Reason.NO_ECHO), (4, Reason.DAZZLE), (5, Reason.OUT_OF_RANGE), (6, Reason.LOW_SNR)):
        ranges[i], reasons[i] = np.nan, reason
    ranges[7] = 8.5  # an echo beyond the 8.182 m of mm mode
    scene = RecordingScene(ranges, reasons)
    with LMS200Emulator(scene, lambda: tilt, mount=mount) as emu, L.LMS2xx(emu.path, timeouts=PATIENT) as lms:
        lms.initialise(baud=38400, fov_deg=100, resolution_deg=1.0, units="mm")
        scan, again = lms.read_scan(), lms.read_scan()
    # One question per pose, about the line's rays from the emulator's mount, in the configured unit.
    assert len(scene.asked) == 1
    origins, directions, units = scene.asked[0]
    want_origins, want_directions = sensor_rays(mount, np.deg2rad(np.arange(40.0, 141.0)), [tilt])
    np.testing.assert_array_equal(origins, np.repeat(want_origins, 101, axis=0))
    np.testing.assert_array_equal(directions, want_directions[0])
    assert units == "mm"
    # The fact sheet's codes: 1FFF no echo, 1FFE dazzle, 1FF7 above maximum range, 1FFB signal/noise too small.
    assert [int(v) for v in scan.raw[3:8]] == [0x1FFF, 0x1FFE, 0x1FF7, 0x1FFB, 0x1FF7]
    ok = np.r_[0:3, 8:101]
    np.testing.assert_array_equal(scan.raw[ok], np.round(ranges[ok] * 1000))
    np.testing.assert_array_equal(again.raw, scan.raw)


def test_not_allowed_and_refused_variant_raise_clear_errors(emulator):
    with L.LMS2xx(emulator.path, timeouts=PATIENT) as lms:
        lms.detect_baud()
        with pytest.raises(InputError, match="no 100° field of view at 0.3"):
            lms.set_variant(100, 0.3)
        with pytest.raises(DeviceError, match=r"LMS200 on .*command not allowed"):
            lms.request(b"\x77" + bytes(34), "write configuration outside installation mode")
