"""The fault matrix: every injected fault ends in a proven recovery or a clear error naming device and step.

All through real pseudo-terminals. A SIGALRM guard fails any test that would hang.

Outcomes are asserted by counting (the requests the emulator saw, the retries and queries the driver made), not
by wall-clock windows. A timeout that must fire is made certain by a reply that never comes (or is withheld until
the driver has resent); a timeout that must not fire is many times longer than the emulator needs to answer:
a few milliseconds even with both cores of a 2-core machine busy.
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from terrain_rl.drivers import lms2xx as L
from terrain_rl.drivers import tilt as T
from terrain_rl.drivers.acquisition import load_partial
from terrain_rl.drivers.emulate import FlatGround, LMS200Emulator, TiltEmulator, emulated_scan
from terrain_rl.errors import DeviceError, DeviceTimeout
from terrain_rl.rangeimage import Reason, ScanPlan

# Wherever an answer must come in time: 0.5 s for an ACK the emulator sends within ~6 ms under load.
LMS_PATIENT = L.LMSTimeouts(ack=0.5, reply=1.0, mode_switch=3.0, config_write=3.0, probe=0.5, baud_settle=0.01)
TILT_PATIENT = T.TiltTimeouts(reply=2.0, move_margin=1.0, poll=0.3)
# Short timeouts only where no good answer can come at all, so their length cannot change the outcome.
LMS_GIVE_UP_FAST = replace(LMS_PATIENT, ack=0.2, reply=0.4, probe=0.15)
TILT_GIVE_UP_FAST = T.TiltTimeouts(reply=0.3, move_margin=0.5, poll=0.1)
TILT_RAD = np.deg2rad(-40.0)


@pytest.fixture(autouse=True)
def no_hang():
    def fail(signum, frame):
        raise AssertionError("test hung: a read without a timeout")

    previous = signal.signal(signal.SIGALRM, fail)
    signal.alarm(30)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


@pytest.fixture
def lms():
    """An initialised driver at 38400 Bd in mm against an emulator looking at flat ground."""
    with LMS200Emulator(FlatGround(), lambda: TILT_RAD) as emu, L.LMS2xx(emu.path, timeouts=LMS_PATIENT) as driver:
        driver.initialise(baud=38400, fov_deg=100, resolution_deg=1.0, units="mm")
        clean = driver.read_scan()
        driver.stats.update(retries=0, naks=0, crc_errors=0, resyncs=0)
        yield emu, driver, clean


def _eventually(predicate, limit_s=10.0):
    """Whether ``predicate`` holds now or becomes true while the emulator's thread catches up (a bound, not a
    measurement: it returns as soon as it holds)."""
    deadline = time.monotonic() + limit_s
    while not predicate():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.005)
    return True


def _same(scan, clean):
    np.testing.assert_array_equal(scan.raw, clean.raw)
    np.testing.assert_array_equal(scan.reasons, clean.reasons)


# ----------------------------------------------------------------------------- LMS200: recoveries
@pytest.mark.parametrize("fault, params, retries", [
    ("crc", {}, 1),  # corrupted CRC → discarded, request retried
    ("garble", {"index": 40}, 1),  # a flipped byte → CRC mismatch → retried
    ("drop", {"index": 60}, 1),  # a lost frame byte → short frame, reply timeout → retried
    ("drop", {"index": 0}, 0),  # the lost byte is the ACK → the frame itself is taken as the ACK
    ("split", {"delay": 0.012}, 0),  # frame in pieces with gaps up to 14 ms → reassembled
    ("nak", {}, 1),  # NAK → wait 30 ms, resend
    ("slow", {"until_resent": True}, 1),  # no ACK until the driver resends → resent once; the late answer is used
    ("slow", {"delay": 0.1}, 0),  # slower than the fact sheet's 60 ms, 5× within the configured ACK timeout
    ("silence", {"count": 2}, 2),  # two requests missed (mirror turn) → third try answers
])
def test_lms_fault_recovers(lms, fault, params, retries):
    emu, driver, clean = lms
    scans_before = emu.requests[0x30]
    emu.inject(fault, on=0x30, **params)
    scan = driver.read_scan()
    _same(scan, clean)
    assert emu.log[-1] == fault
    assert driver.stats["retries"] == retries
    # The emulator saw exactly the resends counted (the last may still be on its way when the late answer is used).
    assert _eventually(lambda: emu.requests[0x30] - scans_before == retries + 1)
    assert driver.stats["crc_errors"] == (1 if fault in ("crc", "garble") else 0)
    assert driver.stats["naks"] == (1 if fault == "nak" else 0)


def test_lms_noise_and_a_false_frame_start_resync(lms):
    emu, driver, clean = lms
    emu.inject("noise", on=0x30)  # ACK, junk with "02 80 10 00" (a false header), then the real frame
    _same(driver.read_scan(), clean)
    assert driver.stats["resyncs"] >= 1 and driver.stats["retries"] == 0 and emu.requests[0x30] == 2


# ----------------------------------------------------------------------------- LMS200: clear errors
@pytest.mark.parametrize("fault, params, error, pattern", [
    ("crc", {"count": None}, DeviceTimeout, r"LMS200 on .*read scan \(30 01\).*bad CRC"),
    ("nak", {"count": None}, DeviceError, r"LMS200 on .*read scan \(30 01\).*NAK"),
    ("silence", {"count": None}, DeviceTimeout, r"LMS200 on .*read scan \(30 01\).*no ACK"),
    ("slow", {"count": None}, DeviceTimeout, r"LMS200 on .*read scan \(30 01\).*no ACK"),  # held until it gave up
    ("baud", {"rate": 9600}, DeviceTimeout, r"LMS200 on .*read scan.*38400 Bd.*baud rate"),
])
def test_lms_fault_gives_a_clear_error(lms, fault, params, error, pattern):
    emu, driver, _ = lms
    driver.timeouts = LMS_GIVE_UP_FAST  # no good answer can come in time, however short the timeouts
    scans_before = emu.requests[0x30]
    hold = threading.Event()  # a slow reply is held until the driver has given up (closing ends it too)
    emu.inject(fault, on=0x30, hold=hold, **params)
    with pytest.raises(error, match=pattern):
        driver.read_scan()
    seen = emu.requests[0x30] - scans_before
    hold.set()
    assert driver.stats["retries"] == 3  # the fact sheet's "retry a request up to 3 times", all used
    # Held, the emulator answers nothing after the first request; at the wrong rate the resends are garbage to it.
    assert seen == (1 if fault in ("slow", "baud") else 4)


def test_wrong_baud_at_start_is_detected_and_recovered():
    with LMS200Emulator(FlatGround(), baud=19200) as emu, L.LMS2xx(emu.path, timeouts=LMS_PATIENT) as driver:
        status = driver.initialise(baud=38400, units="mm")
        assert status.baud == 38400 and emu.baud == 38400


def test_no_device_at_any_rate_is_a_clear_error():
    with LMS200Emulator(FlatGround()) as emu, L.LMS2xx(emu.path, timeouts=LMS_GIVE_UP_FAST) as driver:
        emu.inject("silence", count=None)
        with pytest.raises(DeviceTimeout, match=r"LMS200 on .*detect baud rate.*9600, 38400, 19200, 500000"):
            driver.initialise()
        assert emu.requests[0x31] == 1  # only the 9600 Bd probe reaches it; the other rates are garbage to it


def test_lms_vanishing_is_a_clear_error(lms):
    emu, driver, _ = lms
    emu.vanish()
    with pytest.raises(DeviceError, match=r"LMS200 on .*read scan \(30 01\).*vanished"):
        driver.read_scan()


# ----------------------------------------------------------------------------- tilt unit
@pytest.fixture
def tilt():
    with TiltEmulator(seed=3) as emu, T.TiltUnit(emu.path, timeouts=TILT_PATIENT) as unit:
        unit.home()
        yield emu, unit


@pytest.mark.parametrize("fault, params", [
    ("crc", {}),  # the ACK frame's checksum is broken → dropped; the encoder report that follows completes it
    ("garble", {"index": 3}),
    ("drop", {"index": 2}),
    ("silence", {}),  # ACK and report lost → the host queries the encoder after the poll interval
])
def test_tilt_fault_recovers(tilt, fault, params):
    emu, unit = tilt
    emu.inject(fault, on=T.CMD_MOVE, **params)
    reading = unit.move_to(-20.0)
    assert abs(reading.angle_deg + 20.0) <= unit.threshold_counts / 737.5
    assert reading.motor_counts == emu.counts
    assert emu.log[-1] == fault
    # Only a lost encoder report needs the host to ask: exactly once, after the poll interval of silence.
    assert unit.stats["queries"] == (1 if fault == "silence" else 0)
    assert emu.moves == 2  # home and this move: nothing was sent twice


def test_tilt_stall_times_out_with_the_last_position(tilt):
    emu, unit = tilt
    unit.timeouts = TILT_GIVE_UP_FAST  # the drive never arrives, so a short deadline cannot change the outcome
    emu.inject("stall", on=T.CMD_MOVE)
    pattern = r"tilt unit on .*move to -60.000°: no arrival ACK.*last reported -(29.99|30.00)"
    with pytest.raises(DeviceTimeout, match=pattern):
        unit.move_to(-60.0)


def test_tilt_silent_to_everything_times_out(tilt):
    emu, unit = tilt
    unit.timeouts = TILT_GIVE_UP_FAST
    emu.inject("silence", count=None)
    with pytest.raises(DeviceTimeout, match=r"tilt unit on .*move to -10.000°: no arrival ACK"):
        unit.move_to(-10.0)


def test_tilt_controller_fault_is_reported(tilt):
    emu, unit = tilt
    emu.inject("fault", on=T.CMD_MOVE, code=0x05)
    with pytest.raises(DeviceError, match=r"tilt unit on .*move to -5.000°.*over-current"):
        unit.move_to(-5.0)


def test_tilt_vanishing_is_a_clear_error(tilt):
    emu, unit = tilt
    emu.vanish()
    with pytest.raises(DeviceError, match=r"tilt unit on .*move to -5.000°.*vanished"):
        unit.move_to(-5.0)


# ----------------------------------------------------------------------------- mid-scan: no line lost
PLAN = ScanPlan(lines=20, tilt_start_deg=-60.0, tilt_end_deg=0.0)


@pytest.mark.parametrize("device, fault", [
    ("lms", {"kind": "vanish", "on": 0x30, "skip": 12}),
    ("tilt", {"kind": "vanish", "on": T.CMD_MOVE, "skip": 12}),  # 12 moves, then gone
    ("tilt", {"kind": "stall", "on": T.CMD_MOVE, "skip": 12}),
    ("lms", {"kind": "silence", "on": 0x30, "skip": 12, "count": None}),
])
def test_interrupted_scan_keeps_every_captured_line_and_resumes(tmp_path, device, fault):
    faults = {"lms_faults": [fault]} if device == "lms" else {"tilt_faults": [fault]}
    with pytest.raises(DeviceError, match=r"12 of 20 lines are saved in .*scan\.lines") as info:
        emulated_scan(PLAN, FlatGround(), seed=5, out_dir=tmp_path, lms_timeouts=LMS_PATIENT,
                      tilt_timeouts=TILT_PATIENT, **faults)
    assert ("LMS200" if device == "lms" else "tilt unit") in str(info.value)
    partial = load_partial(tmp_path / "scan.lines")
    assert partial.meta["lines_captured"] == 12 and partial.meta["lines_missing"] == 8
    assert (partial.reasons[12:] == Reason.MISSING).all() and np.isnan(partial.timestamps[12:]).all()
    assert partial.valid[:12].sum() > 0 and np.all(np.diff(partial.timestamps[:12]) > 0)

    resumed = emulated_scan(PLAN, FlatGround(), seed=6, out_dir=tmp_path, resume=True,
                            lms_timeouts=LMS_PATIENT, tilt_timeouts=TILT_PATIENT)
    assert resumed.meta["lines_missing"] == 0
    np.testing.assert_array_equal(resumed.ranges[:12], partial.ranges[:12])
    np.testing.assert_array_equal(resumed.tilt_angles[:12], partial.tilt_angles[:12])
    assert resumed.valid[12:].sum() > 0
