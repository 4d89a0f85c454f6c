"""The simulated tilting LMS200: analytic ranges, a box where it is, occlusion shadows, the error model,
timing, labels and bad input."""

import math

import numpy as np
import pytest

from terrain_rl import build_costmap
from terrain_rl.classes import TerrainClass
from terrain_rl.errors import InputError
from terrain_rl.rangeimage import Mount, Pose, RangeImage, Reason, ScanPlan, sensor_rays, to_points, world_points
from terrain_rl.sim.lidar import LidarErrorModel, SimulatedLidar
from terrain_rl.sim.presets import flat_terrain, generate_terrain
from terrain_rl.sim.primitives import Primitive

EXACT = LidarErrorModel.exact()
# The SICK fact sheet (docs lms2xx-protocol.md, "Scan timing"): a 0.5° line interlaces 2 mirror turns, 26.64 ms,
# given to 0.01 ms; independent of the code's MIRROR_TURN_S.
FACT_SHEET_HALF_DEGREE_LINE_S = 26.64e-3
FACT_SHEET_TOL_S = 0.005e-3


def test_flat_ground_gives_the_analytic_ranges():
    terrain = flat_terrain(size_m=40.0, resolution=0.1, height=0.25)
    plan = ScanPlan(lines=30, tilt_start_deg=-75, tilt_end_deg=-10, fov_deg=100, resolution_deg=1.0)
    image = SimulatedLidar(terrain, errors=EXACT).scan(plan)
    origins, directions = sensor_rays(Mount(), image.beam_angles, image.tilt_angles)
    height = origins[:, 2][:, None]  # the base frame sits on the ground
    expected = height / -directions[..., 2]
    assert np.all(image.valid)
    np.testing.assert_allclose(image.ranges, expected, rtol=0, atol=1e-9)
    points = to_points(image)
    np.testing.assert_allclose(points[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(world_points(image)[:, 2], 0.25, atol=1e-9)


def test_noise_and_quantisation_follow_the_datasheet():
    terrain = flat_terrain(size_m=30.0, resolution=0.1)
    plan = ScanPlan(lines=40, tilt_start_deg=-60, tilt_end_deg=-20)
    exact = SimulatedLidar(terrain, errors=EXACT).scan(plan)
    noisy = SimulatedLidar(terrain, seed=5).scan(plan)
    ok = noisy.valid & exact.valid
    error = noisy.ranges[ok] - exact.ranges[ok]
    assert abs(error.mean()) < 0.001 and 0.004 < error.std() < 0.006
    np.testing.assert_allclose(noisy.ranges[ok] * 1000, np.round(noisy.ranges[ok] * 1000), atol=1e-6)
    coarse = SimulatedLidar(terrain, seed=5).scan(ScanPlan(lines=40, tilt_start_deg=-60, tilt_end_deg=-20,
                                                          units="cm"))
    finite = coarse.ranges[coarse.valid]
    np.testing.assert_allclose(finite * 100, np.round(finite * 100), atol=1e-6)


def test_maximum_range_in_mm_mode():
    terrain = flat_terrain(size_m=60.0, resolution=0.2)
    image = SimulatedLidar(terrain, errors=LidarErrorModel(dropouts=False), seed=0).scan(
        ScanPlan(lines=20, tilt_start_deg=-20, tilt_end_deg=-2))
    assert np.nanmax(image.ranges) <= 8.182
    assert np.count_nonzero(image.reasons == Reason.OUT_OF_RANGE) > 0
    up = SimulatedLidar(terrain, seed=0).measure_line(math.radians(10), np.radians([60.0, 90.0, 120.0]))
    assert up[1].tolist() == [Reason.NO_ECHO] * 3 and np.all(np.isnan(up[0])) and up[2].tolist() == [-1] * 3


def test_same_seed_same_scan():
    terrain = generate_terrain(2, size_m=10.0)
    plan = ScanPlan(lines=20)
    a = SimulatedLidar(terrain, seed=9).scan(plan)
    b = SimulatedLidar(terrain, seed=9).scan(plan)
    c = SimulatedLidar(terrain, seed=10).scan(plan)
    np.testing.assert_array_equal(a.ranges, b.ranges)
    assert not np.array_equal(a.ranges, c.ranges, equal_nan=True)


def _box_scene(center=(3.0, 0.4), half=(0.15, 0.15, 0.25)):
    box = Primitive.box((center[0], center[1], half[2]), half, terrain_class=int(TerrainClass.ROCK))
    return flat_terrain(size_m=16.0, resolution=0.05, primitives=[box]), box


def test_a_box_appears_where_it_is_in_the_cost_map():
    terrain, box = _box_scene()
    image = SimulatedLidar(terrain, seed=1).scan(ScanPlan(lines=120, tilt_start_deg=-60, tilt_end_deg=0,
                                                          resolution_deg=0.5))
    points, labels = to_points(image, return_labels=True)
    on_box = labels == TerrainClass.ROCK
    assert on_box.sum() > 100
    np.testing.assert_allclose(points[on_box, :2].mean(axis=0), (2.9, 0.4), atol=0.08)  # the faces we see
    cost = build_costmap(points, resolution=0.1)
    tall = cost["elevation"] > 0.3
    xs, ys = cost.grid.cell_centers()
    X, Y = np.meshgrid(xs, ys)
    assert tall.any()
    assert np.all((np.abs(X[tall] - 3.0) < 0.3) & (np.abs(Y[tall] - 0.4) < 0.3))
    row, col, _ = cost.grid.world_to_cell(3.0, 0.4)
    assert cost.passable[row, col] == 0


def test_occlusion_shadow_behind_a_rock_is_empty_not_fake_ground():
    terrain, box = _box_scene(center=(3.0, 0.0), half=(0.2, 0.3, 0.25))
    image = SimulatedLidar(terrain, seed=1).scan(ScanPlan(lines=120, tilt_start_deg=-60, tilt_end_deg=0,
                                                          resolution_deg=0.5))
    points = to_points(image)
    # sensor 0.9 m up, box top 0.5 m, back face at 3.2 m: the ground is hidden out to ~7 m behind it
    shadow = (points[:, 0] > 3.3) & (points[:, 0] < 6.0) & (np.abs(points[:, 1]) < 0.15)
    assert not shadow.any()
    cost = build_costmap(points, resolution=0.1)
    for x in (3.6, 4.5, 5.5):
        row, col, inside = cost.grid.world_to_cell(x, 0.0)
        assert inside
        assert cost["certainty"][row, col] == 0
        assert np.isnan(cost.passable[row, col])


def test_interlaced_scan_timing_and_merge():
    terrain = generate_terrain(1, size_m=10.0, preset="office", resolution=0.05)
    plan = ScanPlan(lines=30, tilt_end_deg=0.0, fov_deg=180, resolution_deg=0.5, interlaced=True)
    image = SimulatedLidar(terrain, seed=2).scan(plan)
    assert image.shape == (60, 361)
    assert np.all(np.diff(image.tilt_angles) > 0)
    period = FACT_SHEET_HALF_DEGREE_LINE_S
    first = np.arange(30) * period
    second = 30 * period + np.arange(30) * period
    tol = 60 * FACT_SHEET_TOL_S  # the published rounding, accumulated over 60 lines: 0.3 ms, ≪ one line
    np.testing.assert_allclose(np.sort(image.timestamps), np.sort(np.concatenate([first, second])), rtol=0, atol=tol)
    np.testing.assert_allclose(image.timestamps[::2], first, rtol=0, atol=tol)
    assert image.labels is not None and image.meta["source"] == "simulator"
    assert plan.line_period_s == pytest.approx(period, abs=FACT_SHEET_TOL_S)


def test_dark_cloth_drops_out_as_no_echo():
    office = generate_terrain(3, preset="office")
    image = SimulatedLidar(office, seed=0).scan(ScanPlan.paper_interlaced())
    cloth = image.labels == TerrainClass.ROUGH
    floor = image.labels == TerrainClass.SMOOTH
    assert cloth.sum() > 50
    cloth_drop = np.mean(image.reasons[cloth] == Reason.NO_ECHO)
    floor_drop = np.mean(image.reasons[floor] == Reason.NO_ECHO)
    assert cloth_drop > 0.05 and cloth_drop > 10 * floor_drop
    assert np.all(np.isnan(image.ranges[image.reasons == Reason.NO_ECHO]))


def test_labels_match_what_the_beams_hit():
    field = generate_terrain(3, preset="field")
    image = SimulatedLidar(field, seed=0).scan(ScanPlan(lines=180, resolution_deg=0.5, units="cm"))
    points, labels = world_points(image, return_labels=True)
    seen = set(np.unique(labels).tolist())
    assert {TerrainClass.VEGETATION, TerrainClass.LINEAR, TerrainClass.ROCK, TerrainClass.SLOPE} <= seen
    relabelled = field.label_points(points, tolerance=0.05)
    assert np.mean(relabelled == labels) > 0.97  # noise moves a few points off thin wires and leaves


def test_measure_line_is_a_line_source():
    terrain = generate_terrain(4, size_m=10.0)
    lidar = SimulatedLidar(terrain, seed=3)
    beams = np.radians(np.arange(40.0, 141.0, 1.0))
    ranges, reasons, labels = lidar.measure_line(math.radians(-30), beams)
    assert ranges.shape == reasons.shape == labels.shape == (101,)
    assert reasons.dtype == np.uint8 and labels.dtype == np.int16
    assert np.array_equal(np.isfinite(ranges), reasons == Reason.OK)
    exact, _ = lidar.exact_ranges(math.radians(-30), beams)
    ok = reasons == Reason.OK
    assert np.max(np.abs(ranges[ok] - exact[0, ok])) < 0.03


def test_measure_rays_answers_the_rays_of_a_line_as_measure_line_does():
    # The LMS200 emulator's scene protocol: base-frame rays in, the same error model, to the bit (same seed).
    terrain = generate_terrain(4, size_m=10.0)
    beams = np.radians(np.arange(40.0, 141.0, 1.0))
    tilt = math.radians(-30)
    by_line = SimulatedLidar(terrain, seed=3).measure_line(tilt, beams, units="cm")
    origins, directions = sensor_rays(Mount(), beams, [tilt])
    # The rays say where the scanner is: the lidar's own mount plays no part.
    elsewhere = SimulatedLidar(terrain, mount=Mount(top_height=2.0), seed=3)
    by_ray = elsewhere.measure_rays(np.repeat(origins, beams.size, axis=0), directions[0], units="cm")
    for a, b in zip(by_line, by_ray, strict=True):
        np.testing.assert_array_equal(a, b)
    assert (by_ray[1] == Reason.OK).sum() > 50 and by_ray[1].dtype == np.uint8 and by_ray[2].dtype == np.int16


def test_measure_rays_refuses_malformed_rays():
    lidar = SimulatedLidar(flat_terrain(size_m=4.0))
    origins, directions = np.zeros((2, 3)) + [0.2, 0.0, 0.9], np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        lidar.measure_rays(origins[:, :2], directions[:, :2])
    with pytest.raises(InputError, match="unit vectors"):
        lidar.measure_rays(origins, 2 * directions)
    with pytest.raises(InputError, match="units"):
        lidar.measure_rays(origins, directions, units="inch")


def test_simulated_image_round_trips_through_npz(tmp_path):
    terrain = generate_terrain(5, size_m=8.0)
    image = SimulatedLidar(terrain, seed=1).scan(ScanPlan(lines=10))
    image.save(tmp_path / "scan.npz")
    back = RangeImage.load(tmp_path / "scan.npz")
    np.testing.assert_array_equal(back.ranges, image.ranges)
    np.testing.assert_array_equal(back.labels, image.labels)
    # the pose is the terrain's start, standing on the ground; it is a field, no longer metadata
    x, y, yaw = terrain.start
    assert back.pose == image.pose == Pose(x, y, terrain.height_at(x, y), yaw=yaw)
    assert "pose" not in image.meta


def test_the_lidar_takes_a_pose_and_every_scan_carries_it():
    terrain = flat_terrain(size_m=4.0, height=0.25)
    pose = Pose(0.5, -0.5, 0.25, yaw=0.3)
    lidar = SimulatedLidar(terrain, pose=pose, errors=EXACT)
    assert lidar.pose == pose == SimulatedLidar(terrain, pose=(0.5, -0.5, 0.3)).pose
    interlaced = lidar.scan(ScanPlan(lines=6, tilt_start_deg=-60, tilt_end_deg=-30, interlaced=True))
    assert interlaced.pose == pose
    np.testing.assert_allclose(world_points(interlaced)[:, 2], 0.25, atol=1e-9)
    # a chassis pitched nose-down and rolled (standing on a rock): its rays still meet the flat ground, at other
    # places than a level scanner's, and the points in the world are on the ground all the same
    tipped = Pose(0.5, -0.5, 0.35, roll=0.08, pitch=0.12, yaw=0.3)
    scan = SimulatedLidar(terrain, pose=tipped, errors=EXACT).scan(ScanPlan(lines=6, tilt_start_deg=-60,
                                                                           tilt_end_deg=-30))
    assert scan.pose == tipped
    points = world_points(scan)
    np.testing.assert_allclose(points[:, 2], 0.25, atol=1e-9)
    level = SimulatedLidar(terrain, pose=Pose(0.5, -0.5, 0.35, yaw=0.3), errors=EXACT).scan(
        ScanPlan(lines=6, tilt_start_deg=-60, tilt_end_deg=-30))
    both = scan.valid & level.valid
    assert both.sum() > 100 and np.abs(scan.ranges[both] - level.ranges[both]).max() > 0.1


@pytest.mark.parametrize("kwargs, match", [
    ({"tilt_start_deg": -80.0}, "-75° … 15°"),
    ({"tilt_end_deg": 20.0}, "-75° … 15°"),
    ({"fov_deg": 180, "resolution_deg": 0.25}, "allowed pairs are 180°/1°, 180°/0.5°, 100°/1°"),
    ({"fov_deg": 90, "resolution_deg": 1.0}, "allowed pairs"),
])
def test_bad_scan_plans_name_the_allowed_range(kwargs, match):
    with pytest.raises(InputError, match=match):
        ScanPlan(**kwargs)


def test_measure_line_refuses_an_out_of_range_tilt():
    lidar = SimulatedLidar(flat_terrain(size_m=4.0))
    with pytest.raises(InputError, match="-75° … 15°"):
        lidar.measure_line(math.radians(-76), np.radians([90.0]))
    with pytest.raises(InputError, match="units"):
        lidar.measure_line(0.0, np.radians([90.0]), units="inch")
    with pytest.raises(InputError, match="outside the terrain"):
        SimulatedLidar(flat_terrain(size_m=4.0), pose=(10.0, 0.0, 0.0))


def test_the_compiled_error_model_is_the_datasheets_formulas():
    from terrain_rl.sim._error_kernel import error_kernel

    rng = np.random.default_rng(2)
    n = 4000
    dist = rng.uniform(0.1, 40.0, n)
    dist[rng.random(n) < 0.2] = np.inf  # rays that hit nothing
    strength = rng.uniform(0.0, 3.0, n)
    hit = np.isfinite(dist)
    noise = rng.normal(0.0, 0.005, n)
    jitter = rng.standard_normal(int(hit.sum()))
    ranges, reasons = np.empty(n), np.empty(n, np.uint8)
    error_kernel(dist, strength, noise, jitter, 0.001, True, 30.0, 0.05, 8.182, ranges, reasons)
    # written out from the LMS200 description: Gaussian error, the mm unit, the reach of a diffuse target at
    # 10 % (30 m) scaled by sqrt(strength) with a 5 % threshold jitter (one draw per hit, in ray order), 8.182 m
    measured = np.maximum(np.round((dist + noise) / 0.001) * 0.001, 0.0)
    reach = np.full(n, np.inf)
    reach[hit] = 30.0 * np.sqrt(strength[hit]) * (1.0 + 0.05 * jitter)
    detected = hit & (dist <= reach)
    ok = detected & (measured <= 8.182)
    np.testing.assert_array_equal(reasons, np.where(ok, Reason.OK, np.where(detected, Reason.OUT_OF_RANGE,
                                                                            Reason.NO_ECHO)))
    np.testing.assert_array_equal(ranges[ok], measured[ok])
    assert np.isnan(ranges[~ok]).all()
    assert 0 < (hit & ~detected).sum() and 0 < (detected & ~ok).sum() and ok.sum() > 100
