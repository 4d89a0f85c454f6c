"""The basin kernels against their definitions, called directly (no map around them): the spill level's
priority flood, and the basin over a map's cell statistics with obstacles that hold no water."""

import numpy as np
import pytest
from basin_definitions import depth_with_obstacles, spill_levels_by_definition

from terrain_rl.mapping._kernels import _heap_pop, _heap_push, basin_kernel, spill_level_kernel


@pytest.mark.parametrize("seed", range(4))
def test_the_floods_heap_gives_back_what_it_holds_lowest_first(seed):
    # pushes and pops interleaved, many ties: each pop is one of the lowest entries then held, each entry once
    rng = np.random.default_rng(seed)
    levels, cells = np.empty(300), np.empty(300, np.int64)
    size, held = 0, []
    for cell, level in enumerate(rng.integers(0, 12, 300).astype(float)):
        size = _heap_push(levels, cells, size, level, cell)
        held.append((level, cell))
        while size and (rng.random() < 0.4 or cell == 299):
            popped = (levels[0], cells[0])
            size = _heap_pop(levels, cells, size)
            assert popped in held and popped[0] == min(held)[0], (popped, min(held))
            held.remove(popped)
            assert size == len(held)
    assert held == []


def random_surface(rng, largest):
    """A random grid up to ``largest`` cells a side: few distinct heights half the time, so ties between the
    flood's front and a cell's own height are common."""
    shape = (int(rng.integers(1, largest + 1)), int(rng.integers(1, largest + 1)))
    return rng.integers(0, 6, shape).astype(float) * 0.1 if rng.random() < 0.5 else rng.normal(size=shape)


@pytest.mark.parametrize("seed", range(6))
def test_the_spill_level_is_the_lowest_highest_point_of_any_way_out(seed):
    rng = np.random.default_rng(seed)
    for _ in range(40):
        surface = random_surface(rng, 10)
        surface[rng.random(surface.shape) < 0.15] = np.nan
        level = np.empty(surface.shape)
        spill_level_kernel(surface, level)
        np.testing.assert_array_equal(level, spill_levels_by_definition(surface))


def test_a_bowl_holds_water_to_its_lowest_rim_cell_and_a_notch_lets_it_out():
    surface = np.full((7, 7), 1.0)
    surface[1:6, 1:6] = 0.0  # a 5 × 5 floor inside a rim 1.0 high
    surface[0, 3] = 0.4  # the rim's lowest point
    level = np.empty(surface.shape)
    spill_level_kernel(surface, level)
    assert (level[1:6, 1:6] == 0.4).all()
    surface[6, 6] = np.nan  # a corner nobody has seen: the floor's corner cell beside it is an outlet
    spill_level_kernel(surface, level)
    assert (level[1:6, 1:6] == 0.0).all()


def kernel_basin(surface, seen, obstacle):
    """basin_kernel on a map's flattened statistics: seen cells at ``surface`` (their mean height), swept ones
    at it as their upper bound, unknown ones (NaN) with none."""
    rows, cols = surface.shape
    count = np.where(seen, 3, 0).reshape(-1).astype(np.int64)
    mean = np.zeros((rows * cols, 3))
    mean[:, 2] = np.where(seen, surface, 0.0).reshape(-1)
    upper = np.where(~seen & np.isfinite(surface), surface, np.inf).reshape(-1)
    out = np.empty((rows, cols))
    basin_kernel(count, mean, upper, np.ascontiguousarray(obstacle.reshape(-1)), rows, cols, out)
    return out


@pytest.mark.parametrize("seed", range(8))
def test_the_basin_is_the_depth_below_the_spill_level_with_obstacles_standing_at_the_ground_beside_them(seed):
    rng = np.random.default_rng(seed)
    for _ in range(30):
        surface = random_surface(rng, 12)
        shape = surface.shape
        state = rng.random(shape)  # seen, swept (an upper bound only) or unknown
        seen = state < 0.7
        surface[state > 0.9] = np.nan
        obstacle = rng.random(shape) < rng.choice([0.1, 0.3, 0.6])
        if min(shape) >= 5 and rng.random() < 0.5:  # a solid block: an inside with no ground beside it
            r, c = rng.integers(0, shape[0] - 2), rng.integers(0, shape[1] - 2)
            obstacle[r:r + 3, c:c + 3] = True
        expected = depth_with_obstacles(surface, seen, obstacle)
        np.testing.assert_allclose(kernel_basin(surface, seen, obstacle), expected, rtol=0, atol=1e-12)


def test_a_boulders_inside_stands_at_the_floor_and_lets_no_water_out():
    surface = np.full((9, 11), 1.0)  # a rim 1.0 high round a floor at 0
    surface[1:8, 1:10] = 0.0
    obstacle = np.zeros(surface.shape, bool)
    obstacle[2:7, 3:8] = True  # a 5 × 5 boulder on the floor
    surface[2:7, 3:8] = 2.0
    seen = np.ones(surface.shape, bool)
    depth = kernel_basin(surface, seen, obstacle)
    assert (depth[obstacle] == 0).all()
    floor = ~obstacle & (surface == 0.0)
    assert (depth[floor] == 1.0).all()
    surface[0, 5] = 0.3  # a notch in the rim lets the floor's water out down to it
    assert (kernel_basin(surface, seen, obstacle)[floor] == 0.3).all()


def test_a_thick_wall_between_a_floor_and_unseen_ground_lets_its_water_out():
    surface = np.full((7, 12), 1.0)  # a rim 1.0 high round everything
    surface[1:6, 1:6] = 0.0  # a floor, closed to the east by a wall three cells thick
    obstacle = np.zeros(surface.shape, bool)
    obstacle[1:6, 6:9] = True
    surface[1:6, 6:9] = 3.0
    surface[1:6, 9:11] = np.nan  # nobody has seen behind the wall
    seen = np.isfinite(surface)
    depth = kernel_basin(surface, seen, obstacle)
    assert (depth[1:6, 1:6] == 0.0).all()  # the wall holds no water: the floor may drain into the unseen ground
    surface[1:6, 9:11] = 1.0  # the ground behind it seen, as high as the rim
    seen = np.isfinite(surface)
    assert (kernel_basin(surface, seen, obstacle)[1:6, 1:6] == 1.0).all()


def test_an_obstacle_whose_blob_touches_no_known_ground_is_unknown():
    surface = np.full((5, 5), np.nan)
    surface[2, 2] = 0.5
    obstacle = np.zeros(surface.shape, bool)
    obstacle[2, 2] = True  # a lethal cell seen alone among unknown ones
    seen = np.isfinite(surface)
    depth = kernel_basin(surface, seen, obstacle)
    assert depth[2, 2] == 0.0 and np.isnan(depth[~seen]).all()
