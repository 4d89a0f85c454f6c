"""The acquisition sequence through both emulators: same points as the simulator's direct scan, interlacing,
the append-only line record, the timing model, the paper's geometry, and the ``scan`` command."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_rl.cli import main
from terrain_rl.drivers import lms2xx as L
from terrain_rl.drivers import lms2xx_protocol as P
from terrain_rl.drivers import tilt as T
from terrain_rl.drivers.acquisition import LineRecorder, load_partial, modelled_scan_time, read_record
from terrain_rl.drivers.emulate import FlatGround, emulated_scan, quantise
from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.rangeimage import Mount, RangeImage, Reason, ScanPlan, paper_points, to_points
from terrain_rl.sim.lidar import LidarErrorModel, SimulatedLidar
from terrain_rl.sim.presets import generate_terrain

# Published mirror times, independent of the code's MIRROR_TURN_S, each with the tolerance its rounding allows.
# SICK fact sheet (docs lms2xx-protocol.md, "Scan timing"): a line takes 13.32 ms at 1°, 26.64 ms at 0.5° and
# 53.28 ms at 0.25°, given to 0.01 ms. The paper: 90 lines at 1° take "a minimum of 1.2 seconds", at full
# precision "4.8 seconds", given to 0.1 s.
FACT_SHEET_LINE_S = {1.0: 13.32e-3, 0.5: 26.64e-3, 0.25: 53.28e-3}
FACT_SHEET_TOL_S = 0.005e-3
PAPER_90_LINES_S = {1.0: 1.2, 0.25: 4.8}
PAPER_TOL_S = 0.05
# Deadlines far above the few ms the emulators need to answer, so that no timeout fires in a clean scan even on
# a loaded machine (0.5 s for the ACK was once too short on a clean clone's CI run beside other work: one retry).
PATIENT = {"lms_timeouts": L.LMSTimeouts(ack=3.0, reply=5.0, probe=3.0),
           "tilt_timeouts": T.TiltTimeouts(reply=5.0, poll=1.0)}


@pytest.fixture(scope="module")
def office_scan(tmp_path_factory):
    folder = tmp_path_factory.mktemp("office")
    office = SimulatedLidar(generate_terrain(0, preset="office"), seed=0)
    return emulated_scan(ScanPlan.paper_default(), office, seed=0, out_dir=folder, **PATIENT), folder


def test_full_90_line_acquisition_gives_the_simulators_points(office_scan):
    image, _ = office_scan
    plan = ScanPlan.paper_default()
    assert image.shape == (90, 101) and image.meta["lines_missing"] == 0
    # The simulator's direct measurement, line by line at the encoder-reported angles, from a fresh seed.
    sim = SimulatedLidar(generate_terrain(0, preset="office"), seed=0)
    direct = [sim.measure_line(t, image.beam_angles) for t in image.tilt_angles]
    reference = RangeImage(np.array([d[0] for d in direct]), np.array([d[1] for d in direct]), image.beam_angles,
                           image.tilt_angles, image.timestamps, labels=np.array([d[2] for d in direct]))
    np.testing.assert_array_equal(image.reasons, reference.reasons)
    np.testing.assert_array_equal(to_points(image), to_points(reference))
    np.testing.assert_array_equal(image.labels, reference.labels)
    # The encoder angles are the plan's within the controller's arrival threshold (8 counts ≈ 0.011°).
    np.testing.assert_allclose(np.rad2deg(image.tilt_angles), plan.tilt_angles_deg(), atol=8 / 737.5)
    assert image.valid.sum() > 5000


def test_emulated_scan_matches_the_simulators_own_scan_without_noise():
    plan = ScanPlan(lines=30, tilt_start_deg=-60, tilt_end_deg=0)
    sim = SimulatedLidar(generate_terrain(1, preset="office"), errors=LidarErrorModel(noise_sigma=0.0), seed=1)
    direct = sim.scan(plan)
    sim_again = SimulatedLidar(generate_terrain(1, preset="office"), errors=LidarErrorModel(noise_sigma=0.0), seed=1)
    image = emulated_scan(plan, sim_again, seed=1)
    both = image.valid & direct.valid
    assert both.sum() > 0.9 * direct.valid.sum()
    # Only the encoder's stopping error (≤ 0.006°) separates them: millimetres on nearby surfaces.
    diff = np.abs(image.ranges - direct.ranges)[both]
    assert np.median(diff) <= 0.002 and np.percentile(diff, 90) <= 0.01


def test_interlaced_plan_gives_two_merged_passes(tmp_path):
    plan = ScanPlan(lines=8, tilt_start_deg=-50, tilt_end_deg=-10, fov_deg=180, resolution_deg=0.5,
                    interlaced=True, units="cm")
    image = emulated_scan(plan, FlatGround(), seed=2, out_dir=tmp_path)
    assert image.shape == (16, 361) and np.all(np.diff(image.tilt_angles) > 0)
    assert image.meta["lines_captured"] == 16 and image.meta["lms_baud"] == 38400
    # cm quantisation: every range is a whole number of centimetres.
    ok = image.valid
    np.testing.assert_allclose(np.round(image.ranges[ok] * 100), image.ranges[ok] * 100, atol=1e-9)
    flat = to_points(image)
    np.testing.assert_allclose(flat[:, 2], 0.0, atol=0.006)  # flat ground, within half a centimetre


def test_record_is_append_only_and_a_torn_tail_is_ignored(tmp_path):
    plan = ScanPlan(lines=4, tilt_start_deg=-40, tilt_end_deg=-10)
    beams = plan.beam_angles_deg().size
    path = tmp_path / "scan.lines"
    header = {"plan": plan.to_dict(), "beam_angles": np.deg2rad(plan.beam_angles_deg()).tolist(),
              "mount": Mount().to_dict()}
    with LineRecorder(path, header) as rec:
        for i in (0, 2):
            ranges = np.full(beams, 1.5 + i)
            rec.append(0, i, np.deg2rad(-40 + 10 * i), 0.1 * i, ranges, np.zeros(beams, np.uint8))
    size = path.stat().st_size
    with open(path, "ab") as f:
        f.write(b"LN\x00\x03\x00" + bytes(20))  # power lost half way through line 3
    _, records = read_record(path)
    assert [r[1] for r in records] == [0, 2]
    image = load_partial(path)
    assert image.meta["lines_captured"] == 2 and (image.reasons[[1, 3]] == Reason.MISSING).all()
    np.testing.assert_array_equal(image.ranges[2], 3.5)
    assert path.stat().st_size == size + 25
    with pytest.raises(FileFormatError, match="not a terrain_rl line record"):
        read_record(_write(tmp_path / "x", b"junk" * 4))
    with pytest.raises(FileFormatError, match="no such"):
        read_record(tmp_path / "missing.lines")


def _write(path, data):
    path.write_bytes(data)
    return path


def test_resume_refuses_a_different_plan(tmp_path):
    emulated_scan(ScanPlan(lines=3, tilt_start_deg=-30, tilt_end_deg=-10), FlatGround(), out_dir=tmp_path)
    with pytest.raises(InputError, match="different scan plan"):
        emulated_scan(ScanPlan(lines=4, tilt_start_deg=-30, tilt_end_deg=-10), FlatGround(), out_dir=tmp_path,
                      resume=True)


def test_a_clean_scan_needs_no_second_try_and_its_time_covers_every_line(office_scan):
    image, _ = office_scan
    lms, tilt = image.meta["lms_stats"], image.meta["tilt_stats"]
    # Counted, not timed: no timeout fired, nothing was resent, no frame was bad or needed a resync.
    assert lms["retries"] == lms["naks"] == lms["crc_errors"] == lms["resyncs"] == 0
    assert tilt["queries"] == tilt["bad_frames"] == 0
    # The measured duration spans every line's time stamp, and the stamps increase line by line.
    stamps = image.timestamps
    assert 0 < stamps[0] and np.all(np.diff(stamps) > 0) and stamps[-1] <= image.meta["timing"]["measured_s"]


@pytest.mark.parametrize("resolution", [1.0, 0.25])
def test_modelled_mirror_time_is_the_published_one(resolution):
    model = modelled_scan_time(ScanPlan(resolution_deg=resolution), 500000)
    assert model["lines"] == 90
    assert model["mirror_s"] == pytest.approx(90 * FACT_SHEET_LINE_S[resolution], abs=90 * FACT_SHEET_TOL_S)
    assert model["mirror_s"] == pytest.approx(PAPER_90_LINES_S[resolution], abs=PAPER_TOL_S)


def test_modelled_transmit_time_and_the_measured_scans_model(office_scan):
    image, _ = office_scan
    timing = image.meta["timing"]
    slow = modelled_scan_time(ScanPlan.paper_default(), 9600)
    # Per line: the 8-byte 30 01 request, the ACK and a B0 frame of 101 values (STX, address, 2 length bytes,
    # B0, word A, 202 value bytes, status, 2 CRC bytes = 212), 10 bits a byte.
    assert slow["transmit_s"] == pytest.approx(90 * (8 + 1 + 212) * 10 / 9600)
    paper = modelled_scan_time(ScanPlan.paper_default(), 500000)
    assert timing["modelled"]["baud"] == 38400 and timing["modelled"]["total_s"] > paper["total_s"]


def test_to_points_is_the_papers_rotation_about_the_tilt_axis():
    rng = np.random.default_rng(0)
    beams = np.deg2rad(np.arange(40, 141, 1.0))
    tilt = np.deg2rad(rng.uniform(-75, 15, 7))
    ranges = rng.uniform(0.5, 8, (7, beams.size))
    mount = Mount(top_height=1.2, pivot_below_top=0.1, pivot_forward=0.3, scan_offset=(0.0, 0.05, 0.02))
    image = RangeImage(ranges, np.zeros(ranges.shape, np.uint8), beams, tilt, np.arange(7.0), mount=mount)
    np.testing.assert_allclose(to_points(image), paper_points(image), atol=1e-12)
    default = RangeImage(ranges, np.zeros(ranges.shape, np.uint8), beams, tilt, np.arange(7.0))
    pivot = to_points(default)[0] - ranges[0, 0] * np.array(
        [np.sin(beams[0]) * np.cos(tilt[0]), -np.cos(beams[0]), np.sin(beams[0]) * np.sin(tilt[0])])
    np.testing.assert_allclose(pivot, [8.3 * 0.0254, 0.0, 1.0 - 4.0 * 0.0254], atol=1e-12)


def test_scan_command_with_emulators_writes_a_range_image(tmp_path, capsys):
    out = tmp_path / "scan.npz"
    code = main(["scan", "--emulate", "--preset", "office", "--seed", "0", "--lines", "12", "-o", str(out)])
    assert code == 0
    image = RangeImage.load(out)
    assert image.shape == (12, 101) and image.meta["lines_missing"] == 0
    assert (tmp_path / "scan.npz.lines").exists()
    assert "12 lines" in capsys.readouterr().out


def test_scan_command_reports_a_missing_port_as_one_line(tmp_path, capsys):
    code = main(["scan", "--lms", str(tmp_path / "no-such-tty"), "--tilt", str(tmp_path / "nor-this"),
                 "-o", str(tmp_path / "s.npz")])
    err = capsys.readouterr().err
    assert code == 2 and "LMS200 on" in err and "cannot open the port" in err and err.count("\n") == 1


def test_emulated_b0_uses_the_documented_codes():
    ranges = np.array([1.0, np.nan, np.nan, 9.0])
    reasons = np.array([Reason.OK, Reason.NO_ECHO, Reason.DAZZLE, Reason.OK], dtype=np.uint8)
    decoded, why = P.decode_values(quantise(ranges, reasons, "mm"), 1)
    assert list(why) == [Reason.OK, Reason.NO_ECHO, Reason.DAZZLE, Reason.OUT_OF_RANGE] and decoded[0] == 1.0


def test_realtime_emulation_spends_the_modelled_device_time():
    plan = ScanPlan(lines=3, tilt_start_deg=-20, tilt_end_deg=-10)
    image = emulated_scan(plan, FlatGround(), seed=4, realtime=True)
    timing = image.meta["timing"]
    model = timing["modelled"]
    # Every line waits a mirror turn and the frame's transmit time at 38400 Bd; travel adds more.
    assert timing["measured_s"] >= model["mirror_s"] + model["transmit_s"]
    assert image.meta["lines_missing"] == 0
