"""Tilt unit: frames and checksum, counts ↔ degrees, limits enforced before sending, moves through the emulator."""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest

from terrain_rl.drivers import tilt as T
from terrain_rl.drivers.emulate import TiltEmulator
from terrain_rl.errors import InputError

# Every answer here must come in time: deadlines far above the few ms the emulator needs, even under load.
PATIENT = T.TiltTimeouts(reply=2.0, move_margin=1.0, poll=0.3)
# The paper's drive and top speed, independent of the code: 500 counts/rev through 531:1, 75 °/s.
COUNTS_PER_DEG = 500 * 531 / 360
TOP_SPEED_DEG_S = 75.0


def test_crc8_check_value_and_frame_layout():
    assert T.crc8(b"123456789") == 0xF4  # the CRC-8 (poly 07) catalogue check value
    frame = T.build_frame(T.CMD_MOVE, struct.pack("<i", -22125))
    assert frame[0] == T.SYNC and frame[1] == 4 and frame[2] == T.CMD_MOVE and len(frame) == 8
    assert frame[-1] == T.crc8(frame[1:-1])
    assert T.parse_frame(frame) == (T.CMD_MOVE, struct.pack("<i", -22125))
    assert T.build_frame(T.CMD_HOME) == bytes([0xA5, 0x00, 0x01, T.crc8(b"\x00\x01")])


@pytest.mark.parametrize("mutate", ["checksum", "length", "type", "sync"])
def test_bad_frames_are_rejected(mutate):
    frame = bytearray(T.build_frame(T.MSG_ENCODER, struct.pack("<iHB", 100, 5, 0)))
    if mutate == "checksum":
        frame[-1] ^= 0xFF
    elif mutate == "length":
        frame[1] = 3
    elif mutate == "type":
        frame[2] = 0x55
        frame[-1] = T.crc8(frame[1:-1])
    else:
        frame[0] = 0x5A
    with pytest.raises(T.TiltProtocolError):
        T.parse_frame(bytes(frame))


def test_counts_degrees_from_the_paper_drive():
    drive = T.TiltDrive()
    assert drive.counts_per_deg == pytest.approx(500 * 531 / 360)  # 737.5 counts per degree
    assert drive.deg_to_counts(-75.0) == round(-75 * 737.5)
    assert drive.counts_to_deg(drive.deg_to_counts(12.3456)) == pytest.approx(12.3456, abs=1 / 737.5)
    assert 1 / drive.counts_per_deg < 0.01  # resolves the paper's ~0.01° positioning
    assert drive.axial_to_deg(drive.deg_to_axial(-30.0)) == pytest.approx(-30.0, abs=360 / 4096)
    angle, agree = drive.fused_deg(drive.deg_to_counts(-30.0), drive.deg_to_axial(-30.0))
    assert agree and angle == drive.counts_to_deg(drive.deg_to_counts(-30.0))
    # A slipped motor count (2° off) disagrees with the axial encoder, which then wins.
    angle, agree = drive.fused_deg(drive.deg_to_counts(-28.0), drive.deg_to_axial(-30.0))
    assert not agree and angle == pytest.approx(-30.0, abs=360 / 4096)


def test_home_and_move_report_encoder_angles_near_the_target():
    with TiltEmulator(seed=1) as emu, T.TiltUnit(emu.path, timeouts=PATIENT) as unit:
        home = unit.home()
        assert abs(home.motor_counts) <= unit.threshold_counts
        for target in (-75.0, -31.5, 15.0):
            reading = unit.move_to(target)
            assert abs(reading.angle_deg - target) <= unit.threshold_counts / 737.5
            assert reading.encoders_agree and reading.motor_counts == emu.counts
            assert reading.angle_deg == pytest.approx(np.rad2deg(emu.angle_rad), abs=1e-12)
        assert emu.moves == 4


@pytest.mark.parametrize("realtime", [False, True])
def test_motion_follows_the_top_speed_with_position_updates_on_the_way(realtime):
    """The emulator's motion model, checked on its own clock (simulated, or measured in realtime): every position
    update lies on the 75 °/s trajectory and the ACK comes once the travel is covered, however loaded the host."""
    with TiltEmulator(speed_deg_s=TOP_SPEED_DEG_S, realtime=realtime) as emu, \
            T.TiltUnit(emu.path, timeouts=PATIENT) as unit:
        unit.home()
        start, updates_before = emu.counts, unit.stats["position_updates"]
        began = time.monotonic()
        reading = unit.move_to(-45.0)
        waited_s = time.monotonic() - began
    final = reading.motor_counts
    travel_s = abs(final - start) / COUNTS_PER_DEG / TOP_SPEED_DEG_S  # 45° at 75 °/s: 0.6 s
    assert travel_s == pytest.approx(0.6, abs=0.001)
    log = emu.position_log
    assert unit.stats["position_updates"] - updates_before == len(log)  # the host got every update sent
    assert len(log) >= (5 if realtime else 3)
    times = np.array([t for t, _ in log])
    counts = np.array([c for _, c in log])
    assert np.all((times >= 0) & (times < travel_s)) and np.all(np.diff(times) > 0)
    on_trajectory = start + np.sign(final - start) * TOP_SPEED_DEG_S * COUNTS_PER_DEG * times
    np.testing.assert_allclose(counts, on_trajectory, atol=0.5 + 1e-6)  # within the rounding to whole counts
    assert emu.arrival_s >= travel_s
    if realtime:
        assert waited_s >= travel_s  # and the host really waited out the travel (load can only add to it)


@pytest.mark.parametrize("angle", [-75.5, 15.01, float("nan"), 90.0])
def test_limits_are_enforced_before_anything_is_sent(angle):
    with TiltEmulator() as emu, T.TiltUnit(emu.path, timeouts=PATIENT) as unit:
        with pytest.raises(InputError, match="tilt angle|finite"):
            unit.move_to(angle)
        assert emu.moves == 0 and emu.replies == 0


def test_narrower_configured_limits_are_enforced_too():
    with TiltEmulator() as emu, T.TiltUnit(emu.path, timeouts=PATIENT, limits_deg=(-40.0, 0.0)) as unit:
        with pytest.raises(InputError, match="-40"):
            unit.move_to(-50.0)
        assert emu.moves == 0


def test_query_returns_the_encoder_report():
    with TiltEmulator(start_deg=-20.0) as emu, T.TiltUnit(emu.path, timeouts=PATIENT) as unit:
        reading = unit.query()
        assert reading.motor_counts == emu.counts == T.TiltDrive().deg_to_counts(-20.0)
