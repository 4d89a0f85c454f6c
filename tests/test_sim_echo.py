"""The simulated scanner's compiled echo pass: hit points, labels and echo strength ρ / 0.1 · |cos α| against
the analytic normals of a sloped plane and of every primitive shape, and its height lookup against the
terrain's."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from terrain_rl.grid import GridSpec
from terrain_rl.sim._echo_kernel import EchoTables
from terrain_rl.sim.presets import generate_terrain
from terrain_rl.sim.primitives import Primitive

SLOPE = 0.3  # the test plane rises 0.3 m per m along x
GRID = GridSpec(origin=(-5.0, -5.0), resolution=0.25, shape=(40, 40))


def _world(primitives=()):
    x, y = GRID.cell_centers()
    height = np.tile(SLOPE * x, (GRID.rows, 1))
    reflectivity = np.full(GRID.shape, 0.2)
    reflectivity[:, 20:] = 0.6  # x ≥ 0
    classes = np.full(GRID.shape, 1, np.int16)
    classes[20:, :] = 2  # y ≥ 0
    return SimpleNamespace(height=height, grid=GRID, reflectivity=reflectivity, surface_classes=classes,
                           primitives=list(primitives))


def _echo(world, origin, direction, dist, target):
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    return EchoTables(world).echoes(np.array([dist], float), np.array([target], np.int32),
                                    np.asarray(origin, float)[None], d[None]), d


def test_the_ground_echo_follows_the_planes_normal_reflectivity_and_class():
    world = _world()
    normal = np.array([-SLOPE, 0.0, 1.0]) / math.hypot(SLOPE, 1.0)
    for hit, reflect, label in (((1.3, -2.2), 0.6, 1), ((-1.7, 0.6), 0.2, 2)):
        z = SLOPE * hit[0]
        origin = np.array([hit[0] - 3.0, hit[1] + 1.0, z + 2.0])
        offset = np.array([hit[0], hit[1], z]) - origin
        (points, labels, strength), d = _echo(world, origin, offset, np.linalg.norm(offset), 0)
        np.testing.assert_allclose(points[0], (hit[0], hit[1], z), atol=1e-12)
        assert labels[0] == label
        assert strength[0] == pytest.approx(reflect / 0.1 * abs(normal @ d), rel=1e-12)


def test_a_ray_that_hits_nothing_has_no_label_and_no_strength():
    (points, labels, strength), _ = _echo(_world(), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), math.inf, -1)
    assert labels[0] == -1 and math.isnan(strength[0])
    np.testing.assert_array_equal(points[0], (0.0, 0.0, 1.0))


def _primitive_case(prim, hit, normal, origin):
    world = _world([prim])
    hit, normal, origin = (np.asarray(v, float) for v in (hit, normal, origin))
    normal = normal / np.linalg.norm(normal)
    (points, labels, strength), d = _echo(world, origin, hit - origin, np.linalg.norm(hit - origin), 1)
    np.testing.assert_allclose(points[0], hit, atol=1e-12)
    assert labels[0] == prim.terrain_class
    assert strength[0] == pytest.approx(prim.reflectivity / 0.1 * abs(normal @ d), rel=1e-9)


def test_a_sphere_echo_uses_its_radial_normal():
    prim = Primitive.sphere((1.0, 0.5, 0.4), 0.4, reflectivity=0.35, terrain_class=5)
    direction = np.array([math.cos(0.6) * math.cos(0.3), math.sin(0.6) * math.cos(0.3), math.sin(0.3)])
    hit = np.array([1.0, 0.5, 0.4]) + 0.4 * direction
    _primitive_case(prim, hit, direction, hit + np.array([-2.0, -0.3, 0.9]))


def test_a_yawed_box_echo_uses_the_normal_of_the_face_it_hits():
    yaw = math.radians(30)
    prim = Primitive.box((0.0, 0.0, 0.5), (0.3, 0.6, 0.5), yaw=yaw, reflectivity=0.5, terrain_class=4)
    face_x = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    face_y = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    hit_x = np.array([0.0, 0.0, 0.5]) + 0.3 * face_x + 0.2 * face_y + np.array([0, 0, 0.1])
    _primitive_case(prim, hit_x, face_x, hit_x + 2.0 * face_x + np.array([0.4, -1.0, 0.5]))
    hit_y = np.array([0.0, 0.0, 0.5]) - 0.6 * face_y + 0.1 * face_x
    _primitive_case(prim, hit_y, -face_y, hit_y - 2.0 * face_y + np.array([1.0, 0.0, 0.3]))
    hit_top = np.array([0.0, 0.0, 1.0]) + 0.1 * face_x - 0.2 * face_y
    _primitive_case(prim, hit_top, (0, 0, 1), hit_top + np.array([-1.5, 0.2, 1.0]))


def test_a_cylinder_echo_tells_its_cap_from_its_side():
    prim = Primitive.upright_cylinder((2.0, -1.0, 0.0), 0.25, 0.8, reflectivity=0.15, terrain_class=6)
    top = np.array([2.1, -0.95, 0.8])
    _primitive_case(prim, top, (0, 0, 1), top + np.array([-2.0, 0.5, 1.2]))
    side_normal = np.array([math.cos(2.0), math.sin(2.0), 0.0])
    side = np.array([2.0, -1.0, 0.3]) + 0.25 * side_normal
    _primitive_case(prim, side, side_normal, side + np.array([-1.0, 2.0, 0.4]))


def test_a_capsule_echo_is_radial_about_its_axis_segment_and_round_at_its_ends():
    prim = Primitive.capsule_between((-1.0, 1.0, 0.5), (1.0, 1.0, 0.5), 0.1, reflectivity=0.4, terrain_class=3)
    # along the side: radial about the x axis
    radial = np.array([0.0, math.sin(0.7), math.cos(0.7)])
    side = np.array([0.3, 1.0, 0.5]) + 0.1 * radial
    _primitive_case(prim, side, radial, side + np.array([0.5, 1.5, 1.0]))
    # past the end: radial about the end point
    end_dir = np.array([math.cos(0.4), 0.0, math.sin(0.4)])
    end = np.array([1.0, 1.0, 0.5]) + 0.1 * end_dir
    _primitive_case(prim, end, end_dir, end + np.array([2.0, 0.3, 0.8]))


def test_the_compiled_height_lookup_is_the_terrains():
    terrain = generate_terrain(4, size_m=8.0, resolution=0.125, preset="lunar")
    tables = terrain.echo_tables
    rng = np.random.default_rng(1)
    x0, x1, y0, y1 = terrain.grid.extent
    xs = np.concatenate([rng.uniform(x0 - 0.2, x1 + 0.2, 400), [x0, x1, x0 + 0.0625, x1 - 0.0625, np.nan]])
    ys = np.concatenate([rng.uniform(y0 - 0.2, y1 + 0.2, 400), [y0, y1, 0.0, 0.0, 0.0]])
    expected = terrain.height_at(xs, ys)
    got = np.array([tables.height_at(x, y) for x, y in zip(xs, ys, strict=True)])
    assert np.isnan(expected).sum() > 20  # the sample reaches past the border
    np.testing.assert_array_equal(got, expected)
