"""Shortcut smoothing of planned paths (Planner.plan(smooth=True))."""

import math

import numpy as np
import pytest
from planning_helpers import make_map, random_map

from terrain_rl.planning import Inflation, Planner
from terrain_rl.planning._shortcut import segment_cost, shortcut


def test_smoothed_path_across_open_ground_is_the_straight_line():
    # 8-connected, (0.05, 0.05) → (2.95, 1.25) is a diagonal leg and a straight one: 12 √2 + 17 cells
    cost_map = make_map(np.zeros((20, 40)), np.ones((20, 40)))
    planner = Planner(cost_map)
    grid = planner.plan((0.05, 0.05), (2.95, 1.25))
    smooth = planner.plan((0.05, 0.05), (2.95, 1.25), smooth=True)
    straight = math.hypot(2.9, 1.2)
    assert grid.length == pytest.approx((12 * math.sqrt(2) + 17) * 0.1)
    assert smooth.length == pytest.approx(straight, abs=1e-12)
    assert smooth.cost == pytest.approx(straight, abs=1e-12)  # free ground costs 1 per metre
    assert len(smooth.corners) == 2
    assert np.allclose(smooth.path[0], (0.05, 0.05)) and np.allclose(smooth.path[-1], (2.95, 1.25))
    steps = np.hypot(*np.diff(smooth.path, axis=0).T)
    assert steps.max() <= 0.1 + 1e-12  # sampled at most one cell apart, for a follower's lookahead


def test_segment_cost_weighs_each_cell_by_the_length_inside_it():
    costs = np.array([[1.0, 2.0, 3.0, 4.0]])
    clear = np.ones(costs.shape, bool)
    # centre of cell 0 to the centre of cell 3: half of cell 0, cells 1 and 2 whole, half of cell 3
    assert segment_cost(costs, clear, 0.5, 0.5, 3.5, 0.5) == pytest.approx(0.5 * 1 + 2 + 3 + 0.5 * 4)
    # a diagonal through a 2 × 2 block: √2 / 2 of it in each of its two cells
    block = np.array([[1.0, 5.0], [7.0, 3.0]])
    assert segment_cost(block, np.ones((2, 2), bool), 0.5, 0.5, 1.5, 1.5) == pytest.approx(
        math.sqrt(2) / 2 * (1 + 3))
    costs[0, 2] = np.inf
    assert segment_cost(costs, clear, 0.5, 0.5, 3.5, 0.5) == math.inf


@pytest.mark.parametrize("seed", (0, 1, 5, 6, 8, 9))  # random maps on which a path exists
def test_smoothed_path_never_costs_more_and_stays_on_passable_cells(seed):
    cost_map = random_map(shape=(40, 60), seed=seed, lethal=0.04, unknown=0.0)
    inflation = Inflation(inflation_radius=0.35, inscribed_radius=0.15, cost_scaling_factor=10.0)
    planner = Planner(cost_map, inflation=inflation)
    start, goal = (-1.95, 3.05), (3.85, 6.85)
    grid = planner.plan(start, goal)
    smooth = planner.plan(start, goal, smooth=True)
    assert grid.success and smooth.success
    assert smooth.cost <= grid.cost * (1 + 1e-9)
    assert smooth.length <= grid.length * (1 + 1e-9)
    # every point of the polyline, finely sampled, lies on a cell the search could enter
    dense = np.concatenate([a + (b - a) * np.linspace(0, 1, 50)[:, None]
                            for a, b in zip(smooth.corners[:-1], smooth.corners[1:], strict=True)])
    rows, cols, inside = cost_map.grid.world_to_cell(dense[:, 0], dense[:, 1])
    assert inside.all() and np.isfinite(planner.costs[rows, cols]).all()


def test_legs_come_no_nearer_an_obstacle_than_the_cell_centres_the_search_may_use():
    # a leg between two centres of the path runs through cells off their centres, up to half a cell's diagonal
    # nearer an obstacle; between its end cells it may cross only cells whose neighbours are usable too, which
    # keeps it at least as far from every lethal cell as the nearest usable cell centre
    rng = np.random.default_rng(0)
    inscribed = 0.25
    nearest_usable = math.hypot(0.2, 0.2)  # on 0.1 m cells: (2, 1) cells away is within 0.25 m, (2, 2) is not
    gaps = []
    for _ in range(240):
        passable = np.ones((24, 24))
        for _ in range(3):
            r0, c0 = rng.integers(4, 18, 2)
            passable[r0:r0 + rng.integers(1, 4), c0:c0 + rng.integers(1, 4)] = 0.0
        cost_map = make_map(np.zeros((24, 24)), passable)
        planner = Planner(cost_map, inflation=Inflation(inflation_radius=0.3, inscribed_radius=inscribed,
                                                        cost_scaling_factor=50.0))
        start, goal = tuple(rng.uniform(0.05, 2.35, 2)), tuple(rng.uniform(0.05, 2.35, 2))
        result = planner.plan(start, goal, smooth=True)
        if not result.success:
            continue
        lethal = np.column_stack(cost_map.grid.cell_to_world(*np.nonzero(passable == 0)))
        for a, b in zip(result.corners[:-1], result.corners[1:], strict=True):
            span = math.hypot(*(b - a))
            t = np.linspace(0, 1, 300)
            inner = (t * span > 0.1 * math.sqrt(2) / 2) & ((1 - t) * span > 0.1 * math.sqrt(2) / 2)
            points = a + (b - a) * t[inner, None]
            if len(points):
                gaps.append(np.min(np.hypot(points[:, None, 0] - lethal[None, :, 0],
                                            points[:, None, 1] - lethal[None, :, 1])))
    assert len(gaps) > 200
    assert min(gaps) >= nearest_usable - 1e-9


def test_the_shortcut_never_crosses_a_cell_that_is_not_clear():
    costs = np.ones((5, 12))
    cells = np.array([[2, c] for c in range(12)], dtype=np.int64)
    clear = np.ones(costs.shape, bool)
    keep, total = shortcut(costs, clear, cells)
    assert keep.tolist() == [0, 11] and total == pytest.approx(11.0)
    clear[2, 6] = False  # a leg may end on its centre (the search's path runs there) but not pass through it
    keep, total = shortcut(costs, clear, cells)
    assert keep.tolist() == [0, 6, 11] and total == pytest.approx(11.0)
