import json

import numpy as np
import pytest

from terrain_rl import FileFormatError, InputError, Mount, RangeImage, Reason
from terrain_rl.rangeimage import (
    INCH,
    Pose,
    ScanPlan,
    beam_angles_deg,
    interlace,
    sensor_rays,
    to_points,
    validate_tilt,
    validate_variant,
    world_points,
)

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
    # a negative range would put a point behind the scanner; a NaN angle every point of its line nowhere
    ranges = image.ranges.copy()
    ranges[tuple(np.argwhere(np.isfinite(ranges))[0])] = -2.0
    with pytest.raises(InputError, match="1 ranges are negative.*-2 m"):
        RangeImage(ranges, image.reasons, image.beam_angles, image.tilt_angles, image.timestamps)
    tilts = image.tilt_angles.copy()
    tilts[1] = np.nan
    with pytest.raises(InputError, match="tilt_angles must be finite"):
        RangeImage(image.ranges, image.reasons, image.beam_angles, tilts, image.timestamps)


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


def _elementary(axis: int, angle: float) -> np.ndarray:
    """The rotation by ``angle`` about coordinate axis ``axis`` (0 = x, 1 = y, 2 = z), right-handed."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3  # cyclic, so every rotation is right-handed
    out = np.eye(3)
    out[i, i], out[i, j], out[j, i], out[j, j] = c, -s, s, c
    return out


def test_pose_is_ros_roll_pitch_yaw_about_fixed_axes(rng):
    pose = Pose(1.5, -2.0, 0.25, roll=0.1, pitch=-0.3, yaw=2.0)
    expected = _elementary(2, 2.0) @ _elementary(1, -0.3) @ _elementary(0, 0.1)  # Rz · Ry · Rx
    np.testing.assert_allclose(pose.rotation, expected, rtol=0, atol=1e-15)
    points = rng.uniform(-5, 5, (20, 3))
    np.testing.assert_allclose(pose.to_world(points), points @ expected.T + [1.5, -2.0, 0.25], rtol=0, atol=1e-13)
    # forward (x) of a rover yawed by 90° points along the world's +y; pitching down by 90° points x to -z…
    np.testing.assert_allclose(Pose(yaw=np.pi / 2).rotation @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(Pose(pitch=np.pi / 2).rotation @ [1, 0, 0], [0, 0, -1], atol=1e-15)
    # …and a level pose's rotation is the plain yaw rotation, to the bit (simulated scans keep their points)
    c, s = np.cos(0.7), np.sin(0.7)
    assert np.array_equal(Pose(yaw=0.7).rotation, [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    assert pose.to_list() == [1.5, -2.0, 0.25, 0.1, -0.3, 2.0]


@pytest.mark.parametrize("kwargs", [{"x": np.nan}, {"yaw": np.inf}, {"z": "high"}, {"roll": None}, {"y": True}])
def test_pose_refuses_what_is_not_a_finite_number(kwargs):
    with pytest.raises(InputError, match=f"pose {next(iter(kwargs))} must be a finite number"):
        Pose(**kwargs)


def test_pose_field_saves_loads_and_is_checked(tmp_path):
    image = _image()
    assert image.pose is None  # a hardware scan does not know where it is
    image.save(tmp_path / "unplaced.npz")
    assert RangeImage.load(tmp_path / "unplaced.npz").pose is None
    image.pose = Pose(3.0, 4.0, 0.5, yaw=-1.0)
    image.save(tmp_path / "placed.npz")
    loaded = RangeImage.load(tmp_path / "placed.npz")
    assert loaded.pose == image.pose and loaded.meta == {"source": "test"}
    with pytest.raises(InputError, match="pose must be a Pose"):
        RangeImage(image.ranges, image.reasons, image.beam_angles, image.tilt_angles, image.timestamps,
                   pose=(3.0, 4.0, 0.5, -1.0))


def test_version_1_files_with_the_pose_in_their_metadata_still_load(tmp_path):
    # what RangeImage.save wrote before the pose was a field: meta["pose"] = [x, y, z, yaw], also in each
    # interlaced pass's metadata
    image = _image()
    old_pose = {"pose": [3.0, 4.0, 0.5, -1.0], "pose_fields": ["x", "y", "z", "yaw"]}
    meta = {"source": "simulator", **old_pose, "interlaced": [{"pass": 1, **old_pose}, {"pass": 2, **old_pose}]}
    np.savez_compressed(tmp_path / "v1.npz", format=np.array("terrain_rl.range_image"), version=np.array(1),
                        ranges=image.ranges, reasons=image.reasons, beam_angles=image.beam_angles,
                        tilt_angles=image.tilt_angles, timestamps=image.timestamps,
                        mount=np.array(json.dumps(image.mount.to_dict())), meta=np.array(json.dumps(meta)))
    loaded = RangeImage.load(tmp_path / "v1.npz")
    assert loaded.pose == Pose(3.0, 4.0, 0.5, yaw=-1.0)
    assert loaded.meta == {"source": "simulator", "interlaced": [{"pass": 1}, {"pass": 2}]}
    np.testing.assert_array_equal(loaded.ranges, image.ranges)
    # a newer format than this terrain_rl reads is refused by name
    np.savez_compressed(tmp_path / "v9.npz", format=np.array("terrain_rl.range_image"), version=np.array(9))
    with pytest.raises(FileFormatError, match="version 9 is newer"):
        RangeImage.load(tmp_path / "v9.npz")


def test_world_points_and_interlace_use_the_pose():
    image = _image()
    with pytest.raises(InputError, match="no pose"):
        world_points(image)
    image.pose = Pose(10.0, -4.0, 1.0, yaw=np.pi / 2)
    base, labels = to_points(image, return_labels=True)
    world, world_labels = world_points(image, return_labels=True)
    # yawed by 90°: base x → world y, base y → world −x
    np.testing.assert_allclose(world, np.stack([10.0 - base[:, 1], -4.0 + base[:, 0], 1.0 + base[:, 2]], 1),
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(world_labels, labels)
    second = _image()
    with pytest.raises(InputError, match="same pose"):
        interlace(image, second)
    second.pose = image.pose
    assert interlace(image, second).pose == image.pose
