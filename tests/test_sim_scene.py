"""The MuJoCo scene: the ray caster agrees with mj_multiRay, the rover is invisible to rays, and it drives."""

import math

import mujoco
import numpy as np
import pytest

from terrain_rl.rangeimage import Mount, ScanPlan, sensor_rays
from terrain_rl.sim.presets import generate_terrain
from terrain_rl.sim.scene import ACTUATORS, RAY_GROUPS, ROVER_GROUP, build_scene


@pytest.fixture(scope="module")
def scene():
    # a small field: heightfield, vegetation spheres, a wire (capsule), posts (cylinders), rocks; some of the
    # showcase lies past the 6.4 m map, which exercises primitives outside the heightfield
    return build_scene(generate_terrain(7, size_m=6.4, preset="field"))


def _compare(scene, origin, dirs):
    ours, target = scene.terrain.cast_rays(origin, dirs)
    dist, geom = scene.multi_ray(origin, dirs)
    theirs = scene.target_of_geom(geom)
    hit_ours, hit_theirs = np.isfinite(ours), geom >= 0
    both = hit_ours & hit_theirs
    return ours, target, dist, theirs, hit_ours, hit_theirs, both


def test_caster_agrees_with_mj_multiray_on_a_scan(scene):
    plan = ScanPlan(lines=60, fov_deg=180, resolution_deg=1.0)
    origins, directions = sensor_rays(Mount(), np.radians(plan.beam_angles_deg()), np.radians(plan.tilt_angles_deg()))
    origin = scene.site_pos("lidar")
    ours, target, dist, theirs, hit_ours, hit_theirs, both = _compare(scene, origin, directions.reshape(-1, 3))
    assert np.count_nonzero(hit_ours != hit_theirs) <= 1
    assert np.percentile(np.abs(ours[both] - dist[both]), 99) <= 1e-6
    assert np.mean(target[both] == theirs[both]) > 0.999
    assert {0} < set(np.unique(target[both]).tolist())  # primitives were hit too
    assert not np.any(theirs == -2)  # the rover never shows up


def test_caster_agrees_from_random_origins_including_outside_the_field(scene):
    rng = np.random.default_rng(0)
    for _ in range(3):
        origin = np.array([*rng.uniform(-5.0, 5.0, 2), rng.uniform(0.3, 2.0)])
        if abs(origin[0]) < 3.1 and abs(origin[1]) < 3.1:
            origin[2] = scene.terrain.height_at(origin[0], origin[1]) + rng.uniform(0.2, 1.5)
        dirs = rng.normal(size=(3000, 3))
        dirs[:, 2] = -np.abs(dirs[:, 2]) * rng.uniform(0.05, 1.0, 3000)
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        ours, target, dist, theirs, hit_ours, hit_theirs, both = _compare(scene, origin, dirs)
        # rover geoms are excluded by group; rays through where it stands may hit nothing else
        assert np.count_nonzero(hit_ours != hit_theirs) <= 1
        assert np.percentile(np.abs(ours[both] - dist[both]), 99) <= 1e-6


def test_rover_geoms_are_in_their_own_group_and_the_sensor_site_is_at_the_mount(scene):
    model = scene.model
    assert set(np.asarray(model.geom_group)[scene.rover_geoms]) == {ROVER_GROUP}
    assert RAY_GROUPS[ROVER_GROUP] == 0
    ground = scene.terrain.height_at(0.0, 0.0)
    np.testing.assert_allclose(scene.site_pos("lidar_top")[2] - ground, 1.0 + 0.01, atol=1e-9)
    np.testing.assert_allclose(scene.site_pos("lidar") - np.array([0, 0, ground + 0.01]), Mount().pivot, atol=1e-9)
    names = tuple(model.actuator(i).name for i in range(model.nu))
    assert names == ACTUATORS
    assert model.body_subtreemass[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "rover")] == pytest.approx(
        scene.rover.mass)
    # without the group filter the rays start inside the scanner's own housing and hit it
    n = 5
    geomid = np.zeros(n, np.int32)
    dist = np.zeros(n)
    dirs = np.tile([1.0, 0.0, -0.2], n)
    mujoco.mj_multiRay(model, scene.data, scene.site_pos("lidar"), dirs, None, 1, -1, geomid, dist, None, n, 100.0)
    assert np.all(scene.target_of_geom(geomid) == -2)


def test_rover_drives_on_the_heightfield():
    scene = build_scene(generate_terrain(3, size_m=12.8, preset="lunar"))
    model, data = scene.model, scene.data
    for _ in range(int(0.5 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    x0, y0, _ = scene.rover_pose()
    data.ctrl[:4] = 2.5  # rad/s on 0.2 m wheels
    data.ctrl[4] = math.radians(-30)
    for _ in range(int(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    x1, y1, yaw = scene.rover_pose()
    # wheel rims at 2.5 rad/s × 0.2 m = 0.5 m/s: at most 1.5 m in 3 s (no wheel outruns its rim), and most of
    # it (wheel slip and a tilt on uneven ground cost a little), straight ahead
    assert 0.8 * 1.5 < x1 - x0 <= 1.5 * 1.02 and abs(y1 - y0) < 0.2 and abs(yaw) < 0.2
    base_z = data.qpos[2]
    assert abs(base_z - scene.terrain.height_at(x1 - 0.6, y1)) < 0.1  # on the ground, not sunk, not flying
    wheel_geoms = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{w}_tyre") for w in ACTUATORS[:4]}
    pairs = {(c.geom1, c.geom2) for c in data.contact[:data.ncon]}
    assert any(scene.terrain_geom in pair and (pair[0] in wheel_geoms or pair[1] in wheel_geoms) for pair in pairs)
    tilt = data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "tilt")]]
    assert tilt == pytest.approx(math.radians(-30), abs=0.05)


def test_caster_agrees_for_rays_from_below_the_base(scene):
    rng = np.random.default_rng(1)
    origin = np.array([0.4, -0.2, scene.terrain.heightfield.pos[2] - 1.0])
    dirs = rng.normal(size=(2000, 3))
    dirs[:, 2] = np.abs(dirs[:, 2]) + 0.05
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ours, target, dist, theirs, hit_ours, hit_theirs, both = _compare(scene, origin, dirs)
    assert both.sum() > 1000
    assert np.count_nonzero(hit_ours != hit_theirs) == 0
    assert np.max(np.abs(ours[both] - dist[both])) <= 1e-9
