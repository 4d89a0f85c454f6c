"""Procedural terrains: determinism, ground truth of every hazard class, point labels, bad input."""

import math

import numpy as np
import pytest

from terrain_rl.classes import HazardKind, TerrainClass
from terrain_rl.errors import InputError
from terrain_rl.rover import K10, RoverProfile
from terrain_rl.sim.presets import CLEAR_RADIUS, PRESETS, flat_terrain, generate_terrain
from terrain_rl.sim.primitives import Primitive


@pytest.fixture(scope="module")
def terrains():
    return {preset: generate_terrain(3, preset=preset) for preset in PRESETS}


def test_same_seed_same_terrain_and_other_seed_differs():
    a = generate_terrain(11, size_m=8.0, preset="field")
    b = generate_terrain(11, size_m=8.0, preset="field")
    c = generate_terrain(12, size_m=8.0, preset="field")
    assert np.array_equal(a.height, b.height)
    assert np.array_equal(a.classes, b.classes)
    assert [p.to_dict() for p in a.primitives] == [p.to_dict() for p in b.primitives]
    assert not np.array_equal(a.height, c.height)


def test_grid_layout_and_start(terrains):
    t = terrains["lunar"]
    assert t.grid.shape == (400, 400) and t.grid.origin == (-10.0, -10.0) and t.grid.resolution == 0.05
    assert t.height.shape == t.classes.shape == t.grid.shape and t.height.dtype == np.float64
    assert t.start == (0.0, 0.0, 0.0)
    kind, lethal = t.hazards()
    xc, yc = t.grid.cell_centers()
    X, Y = np.meshgrid(xc, yc)
    assert not lethal[np.hypot(X, Y) < CLEAR_RADIUS - 0.5].any()  # the start is drivable


def test_height_is_exactly_the_mujoco_heightfield(terrains):
    t = terrains["lunar"]
    hf = t.heightfield
    assert hf.data.dtype == np.float32 and hf.data.min() == 0.0 and hf.data.max() == 1.0
    assert np.array_equal(t.height, hf.pos[2] + hf.data.astype(np.float64) * hf.size[2])


def test_height_at_interpolates_cell_centres(terrains):
    t = terrains["field"]
    xc, yc = t.grid.cell_centers()
    assert t.height_at(xc[37], yc[120]) == pytest.approx(t.height[120, 37], abs=1e-12)
    mid = t.height_at((xc[37] + xc[38]) / 2, yc[120])
    assert mid == pytest.approx((t.height[120, 37] + t.height[120, 38]) / 2, abs=1e-12)
    assert math.isnan(t.height_at(50.0, 0.0))


def test_height_at_one_point_is_the_arrays_value_exactly(terrains):
    # the physics env asks for one point at a time; that path must not drift from the vectorised one
    t = terrains["lunar"]
    rng = np.random.default_rng(5)
    x0, y0 = t.grid.origin
    side = t.grid.shape[1] * t.grid.resolution
    x = np.concatenate([rng.uniform(x0 - 1.0, x0 + side + 1.0, 400), [x0, x0 + side, x0 + 0.01, np.nan, np.inf]])
    y = np.concatenate([rng.uniform(y0 - 1.0, y0 + side + 1.0, 400), [y0, y0 + side, y0 + side - 0.01, 0.0, 0.0]])
    many = t.height_at(x, y)
    one = np.array([t.height_at(float(a), float(b)) for a, b in zip(x, y, strict=True)])
    assert np.isnan(many).sum() > 20 and np.isfinite(many).sum() > 200
    np.testing.assert_array_equal(one, many)


@pytest.mark.parametrize("kind, preset", [
    (HazardKind.STEP, "lunar"), (HazardKind.DITCH, "lunar"), (HazardKind.BELLY, "lunar"),
    (HazardKind.SLOPE, "field"), (HazardKind.ENTANGLE, "field"), (HazardKind.BELLY, "field"),
    (HazardKind.DITCH, "field"), (HazardKind.STEP, "office"),
])
def test_every_hazard_class_appears_in_the_ground_truth(terrains, kind, preset):
    hazard, lethal = terrains[preset].hazards(K10)
    assert np.count_nonzero(hazard == kind) > 10
    assert np.array_equal(lethal, hazard != HazardKind.NONE)


def test_hazards_follow_the_rover_profile(terrains):
    t = terrains["lunar"]
    k10, _ = t.hazards(K10)
    climber, _ = t.hazards(RoverProfile(max_step=0.5, clearance=0.6, max_slope=math.radians(40)))
    assert np.count_nonzero(climber == HazardKind.STEP) < np.count_nonzero(k10 == HazardKind.STEP)
    assert np.count_nonzero(climber == HazardKind.BELLY) < np.count_nonzero(k10 == HazardKind.BELLY)
    assert np.count_nonzero(climber == HazardKind.SLOPE) < np.count_nonzero(k10 == HazardKind.SLOPE)


def test_classes_cover_the_building_blocks(terrains):
    assert {TerrainClass.SMOOTH, TerrainClass.ROCK, TerrainClass.DITCH} <= set(np.unique(terrains["lunar"].classes))
    field = set(np.unique(terrains["field"].classes))
    assert {TerrainClass.VEGETATION, TerrainClass.LINEAR, TerrainClass.SLOPE, TerrainClass.ROUGH} <= field
    office = terrains["office"]
    names = {p.name for p in office.primitives}
    assert {"wall", "door", "person.head", "person.leg"} <= names
    assert TerrainClass.ROUGH in set(np.unique(office.classes))  # the cloth


def test_volumetric_things_are_primitives(terrains):
    field = terrains["field"]
    shapes = {(p.name, p.shape) for p in field.primitives}
    assert ("vegetation", "sphere") in shapes and ("wire", "capsule") in shapes and ("branch", "capsule") in shapes
    assert sum(p.name == "vegetation" for p in field.primitives) > 100


def test_label_points():
    box = Primitive.box((2.0, 0.0, 0.3), (0.2, 0.2, 0.3), terrain_class=int(TerrainClass.ROCK))
    wire = Primitive.capsule_between((1.0, -1.0, 0.6), (1.0, 1.0, 0.6), 0.01,
                                     terrain_class=int(TerrainClass.LINEAR), hazard=int(HazardKind.ENTANGLE))
    t = flat_terrain(size_m=6.0, primitives=[box, wire])
    points = np.array([[2.0, 0.0, 0.6],   # top of the box
                       [1.0, 0.5, 0.61],  # on the wire
                       [-1.0, 0.0, 0.0],  # floor
                       [-1.0, 0.0, 1.5],  # in the air
                       [9.0, 0.0, 0.0]])  # off the map
    labels = t.label_points(points)
    assert labels.dtype == np.int16
    assert labels.tolist() == [TerrainClass.ROCK, TerrainClass.LINEAR, TerrainClass.SMOOTH,
                               TerrainClass.UNKNOWN, TerrainClass.UNKNOWN]


@pytest.mark.parametrize("size, resolution, match", [
    (0.0, 0.05, "size_m must be a positive"), (-3, 0.05, "size_m must be a positive"),
    (10.0, 0.0, "resolution must be a positive"), (0.2, 0.05, "at least 8"),
])
def test_bad_terrain_sizes_name_the_allowed_range(size, resolution, match):
    with pytest.raises(InputError, match=match):
        generate_terrain(0, size_m=size, resolution=resolution)


def test_unknown_preset_and_small_office():
    with pytest.raises(InputError, match="lunar, field, office"):
        generate_terrain(0, preset="mars")
    with pytest.raises(InputError, match="size_m ≥ 6"):
        generate_terrain(0, size_m=4.0, preset="office")


def test_negative_clearance_is_refused():
    with pytest.raises(InputError, match="clearance must be ≥ 0"):
        RoverProfile(clearance=-0.1)
    with pytest.raises(InputError, match="RoverProfile"):
        generate_terrain(0, size_m=4.0).hazards(profile="K10")
