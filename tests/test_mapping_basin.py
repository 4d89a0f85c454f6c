"""Basins: a seen cell's depth below the level water poured on it would stand at before it spilled (a crater of
any width), flooded over the whole map, also when the map is decided again around a scan."""

import dataclasses
import math

import numpy as np
import pytest
from basin_definitions import depth_with_obstacles, spill_levels_by_definition

from terrain_rl.errors import InputError
from terrain_rl.grid import GridSpec
from terrain_rl.mapping import TerrainMap, map_cost_method
from terrain_rl.mapping.terrain_map import BASIN_DEPTH_FACTOR
from terrain_rl.rover import K10

RES = 0.25
NO_OBSTACLE = np.full((40, 40), np.nan)  # no first-stage call: nothing holds water but the ground
FLOOR_DEPTH = -0.2
RIM = 0.05


def crater_height(x, y, floor_radius, centre):
    """A crater with a flat floor ``FLOOR_DEPTH`` deep, a wall rising 1 m out to a rim ``RIM`` above the ground,
    and an outer slope back down to the ground over 0.5 m: every slope under the rover's limit and every cell's
    rise under a step, so only its depth below the rim makes the floor a hazard."""
    r = np.hypot(x - centre[0], y - centre[1]) - floor_radius
    wall = FLOOR_DEPTH + (RIM - FLOOR_DEPTH) * np.clip(r, 0.0, 1.0)
    outer = RIM * np.clip(1.0 - (r - 1.25) / 0.5, 0.0, 1.0)
    return np.where(r < 1.25, wall, outer)


def lattice(rows, cols):
    """x and y of 3 × 3 survey points inside each of the 0.25 m cells (rows[i], cols[i]) of a grid at the origin."""
    u = (np.arange(3) + 0.5) / 3 * RES
    x = cols[:, None] * RES + np.tile(u, 3)[None, :]
    y = rows[:, None] * RES + np.repeat(u, 3)[None, :]
    return x.ravel(), y.ravel()


def crater_map(cells=40, floor_radius=1.5, unseen=None, rover=K10):
    """A survey (3 × 3 points a cell) of a crater in the middle of a ``cells`` × ``cells`` grid of 0.25 m cells;
    ``unseen(x, y)`` picks the cells left without points."""
    grid = GridSpec(origin=(0.0, 0.0), resolution=RES, shape=(cells, cells))
    centre = (cells * RES / 2, cells * RES / 2)
    xc, yc = grid.cell_centers()
    keep = np.ones(grid.shape, bool) if unseen is None else ~unseen(*np.meshgrid(xc, yc))
    x, y = lattice(*np.nonzero(keep))
    tmap = TerrainMap(grid, rover)
    tmap.integrate_survey(np.column_stack([x, y, crater_height(x, y, floor_radius, centre)]))
    return tmap, (cells // 2, cells // 2)


def east_wedge(x, y):
    return (np.abs(np.arctan2(y - 5.0, x - 5.0)) < 0.3) & (np.hypot(x - 5.0, y - 5.0) > 1.3)


def east_side(x, y):
    return x > 6.6  # the crater's east wall and rim and all the ground beyond, out to the map's edge


def test_a_crater_wider_than_the_depression_rule_reaches_is_lethal_on_its_whole_floor():
    tmap, centre = crater_map()
    layers, _ = tmap.decision_layers(map_cost_method(K10))
    assert layers["depression"][centre] < K10.max_step  # the ground within 1 m of the middle is all floor
    assert RIM - FLOOR_DEPTH - 0.02 < layers["basin"][centre] <= RIM - FLOOR_DEPTH
    floor = np.hypot(*np.meshgrid(np.arange(40) - 19.5, np.arange(40) - 19.5)) * RES < 1.4
    assert (layers["passable"][floor] == 0).all()
    assert (layers["passable"][:4, :] == 1).all() and (layers["basin"][:4, :] == 0).all()  # the ground outside


def test_a_floor_is_lethal_once_it_lies_a_quarter_deeper_than_a_step_below_its_rim():
    tmap, centre = crater_map()
    depth = tmap.basin(NO_OBSTACLE)[centre]
    for max_step, lethal in ((depth / BASIN_DEPTH_FACTOR - 0.005, True), (depth / BASIN_DEPTH_FACTOR + 0.005, False)):
        rover = dataclasses.replace(K10, max_step=max_step)
        tmap, _ = crater_map(rover=rover)
        layers, _ = tmap.decision_layers(map_cost_method(rover))
        assert layers["passable"][centre] == (0 if lethal else 1), max_step


@pytest.mark.parametrize("gap", [east_wedge, east_side])
def test_a_crater_not_yet_seen_all_round_holds_no_water(gap):
    # no points and no rays east of the floor's edge, out to the map's edge: the floor may drain there
    tmap, centre = crater_map(unseen=gap)
    layers, _ = tmap.decision_layers(map_cost_method(K10))
    assert layers["basin"][centre] < 0.03  # at most the wall's rise to where the unknown begins
    assert layers["passable"][centre] == 1


@pytest.mark.parametrize("gap", [east_wedge, east_side])
def test_a_swept_gap_in_the_rim_is_a_wall_at_the_rays_height(gap):
    tmap, centre = crater_map(unseen=gap)
    # beams from 3 m above the crater's middle passed over the gap and gave no echo
    angles = np.linspace(-1.2, 1.2, 3000)
    far = np.column_stack([5.0 + 6.0 * np.cos(angles), 5.0 + 6.0 * np.sin(angles), np.full(angles.size, 1.0)])
    origin = (5.0, 5.0, 3.0)
    tmap.integrate(np.array([[5.1, 5.1, FLOOR_DEPTH]]), origin, misses=far)
    xx, yy = np.meshgrid(*tmap.grid.cell_centers())
    near = gap(xx, yy) & (np.hypot(xx - 5.0, yy - 5.0) < 3.5)
    assert (tmap.visibility()[near] == 1).all()
    layers, _ = tmap.decision_layers(map_cost_method(K10))
    assert RIM - FLOOR_DEPTH - 0.02 < layers["basin"][centre] <= RIM - FLOOR_DEPTH
    assert layers["passable"][centre] == 0


def test_a_plane_holds_no_water_at_any_tilt():
    grid = GridSpec(origin=(0.0, 0.0), resolution=RES, shape=(30, 30))
    rng = np.random.default_rng(3)
    for tilt in (0.0, 5.0, 19.0):
        x, y = rng.uniform(0.0, 7.5, (2, 20_000))
        direction = rng.uniform(0, 2 * math.pi)
        z = math.tan(math.radians(tilt)) * (x * math.cos(direction) + y * math.sin(direction))
        tmap = TerrainMap(grid, K10)
        tmap.integrate_survey(np.column_stack([x, y, z]))
        assert np.nanmax(tmap.basin(np.full(grid.shape, np.nan))) < 1e-12


def test_a_crater_closed_far_from_the_change_is_decided_again_in_the_returned_box():
    # a crater's floor 10 m across, its only way out an unseen wedge; a survey of the wedge closes the crater
    # more than twice the second stage's reach from the floor's middle, which must then be called lethal there
    def wedge(x, y):
        return (np.abs(np.arctan2(y - 9.0, x - 9.0)) < 0.3) & (np.hypot(x - 9.0, y - 9.0) > 4.9)

    tmap, centre = crater_map(cells=72, floor_radius=5.0, unseen=wedge)
    method = map_cost_method(K10)
    whole, _ = tmap.decision_layers(method)
    assert whole["passable"][centre] == 1
    _, _, first = tmap._surface_decision(method)
    surface = (first["passable"].copy(), first["cost"].copy(),
               tmap.basin(first["passable"]) > BASIN_DEPTH_FACTOR * K10.max_step)
    tmap.take_changes()
    gap = wedge(*np.meshgrid(*tmap.grid.cell_centers()))
    rows, cols = np.nonzero(gap)
    assert cols.min() - centre[1] > 2 * tmap._hazard_reach()
    x, y = lattice(rows, cols)
    tmap.integrate_survey(np.column_stack([x, y, crater_height(x, y, 5.0, (9.0, 9.0))]))
    box, update = tmap.update_decision(method, tmap.take_changes(), surface)
    whole, _ = tmap.decision_layers(method)
    assert whole["passable"][centre] == 0
    assert box[0].start <= centre[0] < box[0].stop and box[1].start <= centre[1] < box[1].stop
    np.testing.assert_array_equal(update["passable"], whole["passable"][box])
    np.testing.assert_array_equal(surface[2], tmap.basin(surface[0]) > BASIN_DEPTH_FACTOR * K10.max_step)


@pytest.mark.parametrize("seed", range(4))
def test_the_maps_basin_is_its_surfaces_depth_below_the_spill_level(seed):
    # seen cells at their mean height, swept ones at the rays' bound, the rest unknown, anywhere on the grid
    rng = np.random.default_rng(seed)
    grid = GridSpec(origin=(0.0, 0.0), resolution=RES, shape=(14, 16))
    tmap = TerrainMap(grid, K10)
    r0, c0 = rng.integers(0, 5, 2)
    r1, c1 = r0 + rng.integers(5, 9), c0 + rng.integers(9, 11)
    keep = rng.random((r1 - r0, c1 - c0)) < 0.8
    pit = ((r1 - r0) // 2, (c1 - c0) // 2)
    keep[pit[0] - 1:pit[0] + 2, pit[1] - 1:pit[1] + 2] = True  # a pit, known all round, so some cell holds water
    keep[pit[0] - 2:pit[0] + 3, pit[1] - 2:pit[1] + 5] = True  # seen: the block of obstacles below and round it
    rows, cols = np.nonzero(keep)
    x = (cols + c0 + rng.uniform(0.1, 0.9, cols.size)) * RES
    y = (rows + r0 + rng.uniform(0.1, 0.9, rows.size)) * RES
    z = rng.normal(0.0, 0.2, x.size) - np.where((rows == pit[0]) & (cols == pit[1]), 1.0, 0.0)
    tmap.integrate(np.column_stack([x, y, z]), (float(x.mean()), float(y.mean()), 2.0),
                   misses=np.array([[float(x.max()) + 1.0, float(y.min()), 1.5]]))
    stats = tmap.stats()
    seen = stats.count > 0
    surface = np.where(seen, stats.mean[..., 2], tmap._upper_bound())
    assert (~seen & np.isfinite(surface)).any() and not np.isfinite(surface[0]).all()  # swept cells, unknown ones
    level = spill_levels_by_definition(surface)
    expected = np.where(seen, level - surface, np.nan)
    np.testing.assert_allclose(tmap.basin(np.full(grid.shape, np.nan)), expected, rtol=0, atol=1e-12)
    assert (expected > 0).any()
    # with obstacles (lethal cells), a draw of them at each of several densities, and a solid 3 × 3 block beside
    # the pit whose middle has no ground beside it
    inside_mattered = False
    for density in (0.15, 0.3, 0.5):
        obstacle = seen & (rng.random(grid.shape) < density)
        obstacle[r0 + pit[0] - 1:r0 + pit[0] + 2, c0 + pit[1] + 1:c0 + pit[1] + 4] = True
        obstacle[r0 + pit[0] - 1:r0 + pit[0] + 2, c0 + pit[1] - 1:c0 + pit[1] + 1] = False  # the pit is ground
        passable = np.where(obstacle, 0.0, np.where(seen, 1.0, np.nan))
        expected = depth_with_obstacles(surface, seen, obstacle)
        np.testing.assert_allclose(tmap.basin(passable), expected, rtol=0, atol=1e-12)
        with_holes = depth_with_obstacles(surface, seen, obstacle, inside_unknown=True)
        inside_mattered |= not np.array_equal(np.isnan(expected), np.isnan(with_holes)) or bool(
            np.nanmax(np.abs(expected - with_holes)) > 0)
    assert inside_mattered  # some draw where an obstacle's inside taken as unknown would let water out


def test_a_closed_room_is_no_pit_but_a_crater_in_it_is():
    # walls 1.8 m high all round a 7 m floor, seen whole: the water would stand at the walls' lowest top, but it
    # is a wall that holds it, not ground, so the floor is no basin; a crater in that floor still is one
    grid = GridSpec(origin=(0.0, 0.0), resolution=RES, shape=(36, 36))
    rng = np.random.default_rng(1)
    points = []
    for r in range(2, 34):
        for c in range(2, 34):
            x, y = c * RES + rng.uniform(0.02, 0.23, 9), r * RES + rng.uniform(0.02, 0.23, 9)
            if r in (2, 33) or c in (2, 33):
                z = rng.uniform(0.0, 1.8, 9)
            else:
                z = crater_height(x, y, 1.0, (4.5, 4.5))
            points.append(np.column_stack([x, y, z]))
    tmap = TerrainMap(grid, K10)
    tmap.integrate_survey(np.concatenate(points))
    layers, _ = tmap.decision_layers(map_cost_method(K10))
    assert (layers["passable"][[2, 33], 2:34] == 0).all()  # the walls
    inside = np.zeros(grid.shape, bool)
    inside[3:33, 3:33] = True
    away = np.zeros(grid.shape, bool)  # the floor three cells or more from the walls (their own rules' reach)
    away[6:30, 6:30] = True
    xx, yy = np.meshgrid(*grid.cell_centers())
    crater = np.hypot(xx - 4.5, yy - 4.5) < 2.6
    assert (layers["basin"][inside & ~crater] == 0).all()
    assert (layers["passable"][away & ~crater] == 1).all()
    assert (layers["passable"][np.hypot(xx - 4.5, yy - 4.5) < 0.9] == 0).all()  # the crater's floor


@pytest.mark.parametrize("shape", [(40, 39), (1600,), (40, 40, 1)])
def test_a_passable_layer_off_the_maps_grid_is_refused(shape):
    tmap, _ = crater_map()
    with pytest.raises(InputError, match=r"shape \(40, 40\)"):
        tmap.basin(np.ones(shape))


def test_a_boulder_on_a_craters_floor_lets_no_water_out():
    # a block 6 cells across on the floor, lethal in every cell: the cells inside it have no ground beside them,
    # yet they are no way out into unseen ground, so the floor around the block is still a basin
    grid = GridSpec(origin=(0.0, 0.0), resolution=RES, shape=(48, 48))
    rows, cols = np.nonzero(np.ones(grid.shape, bool))
    x, y = lattice(rows, cols)
    z = crater_height(x, y, 2.5, (6.0, 6.0))
    block = np.repeat((np.abs(rows - 23.5) < 3) & (np.abs(cols - 23.5) < 3), 9)
    z[block] += np.random.default_rng(2).uniform(0.0, 0.8, block.sum())
    tmap = TerrainMap(grid, K10)
    tmap.integrate_survey(np.column_stack([x, y, z]))
    layers, _ = tmap.decision_layers(map_cost_method(K10))
    assert (layers["passable"][21:27, 21:27] == 0).all()  # the block, inside included
    index = np.abs(np.arange(48) - 23.5)
    floor = (np.hypot(*np.meshgrid(index, index)) * RES < 2.4) & (np.maximum.outer(index, index) > 6)
    assert floor.sum() > 100  # the floor more than 3 cells from the block (the other rules' reach)
    assert (layers["basin"][floor] > BASIN_DEPTH_FACTOR * K10.max_step).all()
    assert (layers["passable"][floor] == 0).all()
