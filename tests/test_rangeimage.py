import numpy as np
import pytest

from terrain_rl import FileFormatError, InputError, Mount, RangeImage, Reason
from terrain_rl.rangeimage import INCH, ScanPlan, beam_angles_deg, sensor_rays, validate_tilt, validate_variant

# The SICK fact sheet's line times (docs lms2xx-protocol.md, "Scan timing"): one mirror turn, 13.32 ms, at 1°;
# 2 turns (26.64 ms) at 0.5°; 4 (53.28 ms) at 0.25°. Given to 0.01 ms, so they hold to ± 0.005 ms.
FACT_SHEET_LINE_S = {1.0: 13.32e-3, 0.5: 26.64e-3, 0.25: 53.28e-3}
FACT_SHEET_TOL_S = 0.005e-3


def _image(lines=4, beams=5):
    ranges = np.full((lines, beams), 2.0)
    ranges[0, 0] = np.nan
    reasons = np.zeros((lines, beams), np.uint8)
    reasons[0, 0] = Reason.NO_ECHO
    beam_angles = np.radians(np.linspace(40, 140, beams))
    tilt_angles = np.radians(np.linspace(-30, -10, lines))
    return RangeImage(ranges, reasons, beam_angles, tilt_angles, np.arange(lines) * FACT_SHEET_LINE_S[1.0],
                      labels=np.zeros((lines, beams), np.int16), meta={"source": "test"})


def test_paper_mount_geometry():
    mount = Mount()
    np.testing.assert_allclose(mount.pivot, [8.3 * INCH, 0, 1.0 - 4.0 * INCH])
    origins, dirs = sensor_rays(mount, np.radians([0.0, 90.0, 180.0]), np.radians([0.0, -90.0 + 1e-9]))
    np.testing.assert_allclose(dirs[0], [[0, -1, 0], [1, 0, 0], [0, 1, 0]], atol=1e-12)  # right, ahead, left
    np.testing.assert_allclose(dirs[1, 1], [0, 0, -1], atol=1e-8)  # tilted fully down looks at the ground
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0)
    # The paper's rotation about the lateral axis leaves the lateral beams unchanged.
    np.testing.assert_allclose(dirs[1, 0], [0, -1, 0], atol=1e-12)


def test_scan_offset_rotates_with_the_tilt():
    mount = Mount(scan_offset=(0.0, 0.1, 0.0))
    origins, _ = sensor_rays(mount, np.radians([90.0]), np.radians([0.0, 90.0]))
    np.testing.assert_allclose(origins[0] - mount.pivot, [0.1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(origins[1] - mount.pivot, [0, 0, 0.1], atol=1e-12)


def test_variants_and_limits():
    assert beam_angles_deg(100, 1.0).tolist()[0] == 40.0 and len(beam_angles_deg(100, 0.25)) == 401
    assert len(beam_angles_deg(180, 0.5)) == 361
    with pytest.raises(InputError, match="180/0.25|allowed pairs"):
        validate_variant(180, 0.25)
    with pytest.raises(InputError, match=r"-75° … 15°"):
        validate_tilt([-80.0])
    with pytest.raises(InputError, match="outside"):
        ScanPlan(tilt_end_deg=20)
    with pytest.raises(InputError, match="units"):
        ScanPlan(units="inch")
    for resolution, line_s in FACT_SHEET_LINE_S.items():
        assert ScanPlan(resolution_deg=resolution).line_period_s == pytest.approx(line_s, abs=FACT_SHEET_TOL_S)
    plan = ScanPlan.paper_interlaced()
    assert plan.line_period_s == pytest.approx(FACT_SHEET_LINE_S[0.5], abs=FACT_SHEET_TOL_S)
    second = plan.tilt_angles_deg(second_pass=True)
    assert np.all(second >= -75) and np.all(second <= 15)
    assert second[0] - plan.tilt_angles_deg()[0] == pytest.approx(plan.tilt_step_deg / 2)


def test_range_image_validation():
    image = _image()
    with pytest.raises(InputError, match="reasons must be OK exactly where ranges are finite"):
        RangeImage(image.ranges, np.zeros_like(image.reasons), image.beam_angles, image.tilt_angles, image.timestamps)
    with pytest.raises(InputError, match="beam_angles"):
        RangeImage(image.ranges, image.reasons, image.beam_angles[:-1], image.tilt_angles, image.timestamps)


def test_save_load_roundtrip_and_bad_files(tmp_path):
    image = _image()
    image.save(tmp_path / "scan.npz")
    loaded = RangeImage.load(tmp_path / "scan.npz")
    np.testing.assert_array_equal(loaded.ranges, image.ranges)
    np.testing.assert_array_equal(loaded.reasons, image.reasons)
    np.testing.assert_array_equal(loaded.labels, image.labels)
    assert loaded.mount == image.mount and loaded.meta == {"source": "test"}
    np.savez(tmp_path / "other.npz", x=np.zeros(2))
    with pytest.raises(FileFormatError, match="not a terrain_rl range image"):
        RangeImage.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(FileFormatError, match="corrupt"):
        RangeImage.load(tmp_path / "junk.npz")
