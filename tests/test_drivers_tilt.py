"""Tilt unit: frames and checksum, counts ↔ degrees, limits enforced before sending, moves through the emulator."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from terrain_rl.drivers import tilt as T
from terrain_rl.drivers.emulate import TiltEmulator
from terrain_rl.errors import InputError

FAST = T.TiltTimeouts(reply=0.3, move_margin=0.5, poll=0.1)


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
    with TiltEmulator(seed=1) as emu, T.TiltUnit(emu.path, timeouts=FAST) as unit:
        home = unit.home()
        assert abs(home.motor_counts) <= unit.threshold_counts
        for target in (-75.0, -31.5, 15.0):
            reading = unit.move_to(target)
            assert abs(reading.angle_deg - target) <= unit.threshold_counts / 737.5
            assert reading.encoders_agree and reading.motor_counts == emu.counts
            assert reading.angle_deg == pytest.approx(np.rad2deg(emu.angle_rad), abs=1e-12)
        assert emu.moves == 4


def test_realtime_motion_sends_position_updates_and_takes_travel_time():
    import time

    with TiltEmulator(speed_deg_s=75.0, realtime=True) as emu, T.TiltUnit(emu.path, timeouts=FAST) as unit:
        unit.home()
        start = time.monotonic()
        unit.move_to(-15.0)
        elapsed = time.monotonic() - start
        assert 0.15 <= elapsed < 0.6  # 15° at 75 °/s = 0.2 s
        assert unit.stats["position_updates"] >= 5


@pytest.mark.parametrize("angle", [-75.5, 15.01, float("nan"), 90.0])
def test_limits_are_enforced_before_anything_is_sent(angle):
    with TiltEmulator() as emu, T.TiltUnit(emu.path, timeouts=FAST) as unit:
        with pytest.raises(InputError, match="tilt angle|finite"):
            unit.move_to(angle)
        assert emu.moves == 0 and emu.replies == 0


def test_narrower_configured_limits_are_enforced_too():
    with TiltEmulator() as emu, T.TiltUnit(emu.path, timeouts=FAST, limits_deg=(-40.0, 0.0)) as unit:
        with pytest.raises(InputError, match="-40"):
            unit.move_to(-50.0)
        assert emu.moves == 0


def test_query_returns_the_encoder_report():
    with TiltEmulator(start_deg=-20.0) as emu, T.TiltUnit(emu.path, timeouts=FAST) as unit:
        reading = unit.query()
        assert reading.motor_counts == emu.counts == T.TiltDrive().deg_to_counts(-20.0)
