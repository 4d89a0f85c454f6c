import heapq
import math

import numpy as np
import pytest
from planning_helpers import make_map, random_map

from terrain_rl.errors import InputError
from terrain_rl.planning import Inflation, Planner, PlanStatus, plan_path, traversal_cost
from terrain_rl.planning.costvalues import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION


def dijkstra(costs, start, goal):
    """Independent 8-connected Dijkstra with MCP_Geometric's edge cost, in cell units."""
    rows, cols = costs.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return d
        if d > dist[(r, c)]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr or dc) and 0 <= nr < rows and 0 <= nc < cols and np.isfinite(costs[nr, nc]):
                    nd = d + math.hypot(dr, dc) * (costs[r, c] + costs[nr, nc]) / 2
                    if nd < dist.get((nr, nc), math.inf):
                        dist[(nr, nc)] = nd
                        heapq.heappush(heap, (nd, (nr, nc)))
    return math.inf


def test_free_straight_path_costs_its_length():
    cost_map = make_map(np.zeros((10, 30)), np.ones((10, 30)))
    result = plan_path(cost_map, (0.05, 0.55), (2.95, 0.55))
    assert result.success and result.status is PlanStatus.OK
    assert result.length == pytest.approx(2.9)
    assert result.cost == pytest.approx(2.9)
    assert np.allclose(result.path[0], (0.05, 0.55)) and np.allclose(result.path[-1], (2.95, 0.55))


def test_cost_weight_multiplies_the_distance():
    cost_map = make_map(np.full((5, 20), 0.5), np.ones((5, 20)))
    result = plan_path(cost_map, (0.05, 0.25), (1.95, 0.25), weight=4.0)
    assert result.cost == pytest.approx(1.9 * (1 + 4.0 * 0.5))


def test_path_avoids_lethal_wall_and_matches_an_independent_dijkstra():
    passable = np.ones((30, 30))
    passable[0:25, 15] = 0
    cost_map = make_map(np.zeros((30, 30)), passable)
    result = plan_path(cost_map, (0.55, 0.55), (2.55, 0.55))
    assert result.success
    assert not np.any(passable[result.cells[:, 0], result.cells[:, 1]] == 0)
    assert result.cells[:, 0].max() >= 25  # went around the wall's end
    costs = traversal_cost(cost_map)
    assert result.cost == pytest.approx(dijkstra(costs, (5, 5), (5, 25)) * 0.1, rel=1e-9)


def test_random_maps_match_independent_dijkstra():
    for seed in range(3):
        cost_map = random_map(shape=(25, 25), seed=seed, lethal=0.15, unknown=0.0, origin=(0.0, 0.0))
        cost_map.layers["passable"][0, 0] = cost_map.layers["passable"][-1, -1] = 1
        cost_map.layers["cost"][0, 0] = cost_map.layers["cost"][-1, -1] = 0.2
        planner = Planner(cost_map, weight=3.0)
        result = planner.plan((0.05, 0.05), (2.45, 2.45))
        reference = dijkstra(planner.costs, (0, 0), (24, 24)) * 0.1
        if math.isinf(reference):
            assert result.status is PlanStatus.NO_PATH
        else:
            assert result.cost == pytest.approx(reference, rel=1e-9)


@pytest.mark.parametrize("start, goal, status", [
    ((-1.0, 0.5), (1.5, 0.5), PlanStatus.START_OFF_MAP),
    ((0.5, 0.5), (1.5, 9.5), PlanStatus.GOAL_OFF_MAP),
    ((1.05, 0.5), (1.5, 0.5), PlanStatus.START_BLOCKED),
    ((0.5, 0.5), (1.05, 0.25), PlanStatus.GOAL_BLOCKED),
    ((0.5, 0.5), (1.5, 0.5), PlanStatus.NO_PATH),
])
def test_failures_say_why(start, goal, status):
    passable = np.ones((10, 20))
    passable[:, 10] = 0  # a full wall
    result = plan_path(make_map(np.zeros((10, 20)), passable), start, goal)
    assert not result.success and result.status is status
    assert result.path.shape == (0, 2) and math.isinf(result.cost)
    assert result.message and result.to_dict()["status"] == status.value


def test_a_goal_the_rover_does_not_fit_beside_is_reached_from_the_nearest_cell_within_the_tolerance():
    # a rock (lethal 3 × 3 block) with the goal on its edge, cells of 0.1 m: the inflated goal cell is blocked
    passable = np.ones((20, 30))
    passable[9:12, 19:22] = 0
    cost_map = make_map(np.zeros((20, 30)), passable)
    start, goal = (0.55, 1.05), (1.85, 1.05)  # the goal cell (10, 18) touches the rock
    inflation = Inflation(inflation_radius=0.3, inscribed_radius=0.25, cost_scaling_factor=10.0)
    planner = Planner(cost_map, inflation=inflation)
    assert planner.plan(start, goal).status is PlanStatus.GOAL_BLOCKED
    tight = planner.plan(start, goal, goal_tolerance=0.05)  # no free cell centre that near
    assert tight.status is PlanStatus.GOAL_BLOCKED and "0.05 m" in tight.message
    reached = planner.plan(start, goal, goal_tolerance=0.4)
    assert reached.success and "from the goal" in reached.message
    end = reached.path[-1]
    # the cell centre nearest the goal that lies ≥ 0.25 m (the inscribed radius) from every rock cell's centre
    x, y = cost_map.grid.cell_centers()
    cx, cy = np.meshgrid(x, y)
    rock = np.column_stack([cx[passable == 0], cy[passable == 0]])
    clear = np.min(np.hypot(cx.ravel()[:, None] - rock[:, 0], cy.ravel()[:, None] - rock[:, 1]), axis=1) > 0.25
    nearest = np.min(np.hypot(cx.ravel() - goal[0], cy.ravel() - goal[1])[clear])
    assert math.hypot(end[0] - goal[0], end[1] - goal[1]) == pytest.approx(nearest, abs=1e-9)
    assert reached.path[-1][0] < 1.85 and np.isfinite(planner.costs[tuple(reached.cells[-1])])
    # a reachable goal is planned to exactly, tolerance or not
    free_goal = (1.05, 0.25)
    assert np.allclose(planner.plan(start, free_goal, goal_tolerance=0.4).path[-1], free_goal, atol=0.05 + 1e-9)
    # a goal behind a full wall: none of the cells near it can be reached either
    walled = passable.copy()
    walled[:, 15] = 0
    blocked = Planner(make_map(np.zeros((20, 30)), walled)).plan(start, (2.55, 1.05), goal_tolerance=0.4)
    assert blocked.status is PlanStatus.NO_PATH and "0.4 m" in blocked.message
    for bad in (-0.1, math.nan, "near"):
        with pytest.raises(InputError, match="goal_tolerance"):
            planner.plan(start, goal, goal_tolerance=bad)


def test_unknown_policies():
    passable = np.ones((10, 20))
    passable[:, 10] = np.nan  # a band of unknown cells
    cost = np.where(np.isnan(passable), np.nan, 0.0)
    cost_map = make_map(cost, passable)
    start, goal = (0.55, 0.55), (1.55, 0.55)
    assert plan_path(cost_map, start, goal, unknown="lethal").status is PlanStatus.NO_PATH
    free = plan_path(cost_map, start, goal, unknown="free")
    fixed = plan_path(cost_map, start, goal, unknown=0.5, weight=2.0)
    assert free.cost == pytest.approx(1.0)
    # crossing one unknown cell: half a cell in, half a cell out at 1 + 2 · 0.5
    assert fixed.cost == pytest.approx(0.9 + 0.1 * 2.0)
    with pytest.raises(InputError):
        plan_path(cost_map, start, goal, unknown="maybe")
    with pytest.raises(InputError):
        plan_path(cost_map, start, goal, unknown=1.5)


def test_bad_inputs_raise_input_errors():
    cost_map = make_map(np.zeros((5, 5)), np.ones((5, 5)))
    for bad in ((np.nan, 0.1), (0.1,), "x", (0.1, 0.2, 0.3)):
        with pytest.raises(InputError):
            plan_path(cost_map, bad, (0.2, 0.2))
    with pytest.raises(InputError):
        plan_path(cost_map, (0.1, 0.1), (0.2, 0.2), weight=-1)
    with pytest.raises(InputError):
        plan_path("map.npz", (0.1, 0.1), (0.2, 0.2))


def nav2_reference_inflation(values, resolution, inflation):
    """Brute force over every (cell, lethal cell) pair with Nav2's computeCost and update rule."""
    rows, cols = values.shape
    lethal = np.argwhere(values == LETHAL_OBSTACLE)
    out = values.copy()
    radius_cells = math.ceil(inflation.inflation_radius / resolution)
    for r in range(rows):
        for c in range(cols):
            if lethal.size == 0:
                continue
            d = float(np.min(np.hypot(lethal[:, 0] - r, lethal[:, 1] - c)))
            if d > radius_cells:
                continue
            if d == 0:
                cost = 254
            elif d * resolution <= inflation.inscribed_radius:
                cost = 253
            else:
                factor = math.exp(-1.0 * inflation.cost_scaling_factor * (d * resolution - inflation.inscribed_radius))
                cost = int(252 * factor)
            old = int(values[r, c])
            if old == NO_INFORMATION:
                out[r, c] = cost if cost >= INSCRIBED_INFLATED_OBSTACLE else NO_INFORMATION
            else:
                out[r, c] = max(old, cost)
    return out


def test_inflation_matches_nav2_rules_cell_by_cell():
    rng = np.random.default_rng(3)
    values = rng.integers(0, 60, size=(24, 31)).astype(np.uint8)
    values[rng.random(values.shape) < 0.03] = LETHAL_OBSTACLE
    values[rng.random(values.shape) < 0.1] = NO_INFORMATION
    inflation = Inflation(inflation_radius=0.55, cost_scaling_factor=10.0, inscribed_radius=0.2)
    assert np.array_equal(inflation.apply(values, 0.05), nav2_reference_inflation(values, 0.05, inflation))


def test_inflation_costs_by_hand():
    values = np.zeros((1, 12), dtype=np.uint8)
    values[0, 0] = LETHAL_OBSTACLE
    inflation = Inflation(inflation_radius=0.5, cost_scaling_factor=10.0, inscribed_radius=0.2)
    out = inflation.apply(values, 0.1)
    # d = 0 → 254; d · 0.1 ≤ 0.2 → 253; then int(252 · exp(−10 (0.1 d − 0.2))); beyond ceil(0.5/0.1) = 5 → 0
    expected = [254, 253, 253, int(252 * math.exp(-1.0)), int(252 * math.exp(-2.0)), int(252 * math.exp(-3.0)),
                0, 0, 0, 0, 0, 0]
    assert out[0].tolist() == expected
    assert expected[3:6] == [92, 34, 12]


def test_inflation_keeps_the_planner_off_obstacles():
    passable = np.ones((40, 40))
    passable[10:30, 20] = 0
    cost_map = make_map(np.zeros((40, 40)), passable)
    inflation = Inflation(inflation_radius=0.6, inscribed_radius=0.25)
    result = plan_path(cost_map, (0.5, 2.0), (3.5, 2.0), inflation=inflation)
    assert result.success
    lethal = np.argwhere(passable == 0)
    clearance = min(np.min(np.hypot(lethal[:, 0] - r, lethal[:, 1] - c)) for r, c in result.cells) * 0.1
    assert clearance > 0.25
    point = plan_path(cost_map, (0.5, 2.0), (3.5, 2.0))
    assert point.cost < result.cost
    blocked = plan_path(cost_map, (1.85, 2.0), (3.5, 2.0), inflation=inflation)
    assert blocked.status is PlanStatus.START_BLOCKED and "inscribed" in blocked.message


def test_inflation_from_rover_uses_its_footprint():
    from terrain_rl.rover import K10

    inflation = Inflation.from_rover()
    assert inflation.inscribed_radius == K10.inscribed_radius
    assert inflation.inflation_radius == K10.circumscribed_radius
    with pytest.raises(InputError):
        Inflation(inflation_radius=-1.0)


def test_planner_reuses_its_cost_field():
    cost_map = random_map(shape=(60, 60), seed=5, lethal=0.05, unknown=0.0, origin=(0.0, 0.0))
    cost_map.layers["passable"][:3, :3] = 1
    cost_map.layers["passable"][-3:, -3:] = 1
    cost_map.layers["cost"][:3, :3] = 0
    cost_map.layers["cost"][-3:, -3:] = 0
    planner = Planner(cost_map)
    first = planner.plan((0.05, 0.05), (5.95, 5.95))
    again = planner.plan((0.05, 0.05), (5.95, 5.95))
    assert first.success and first.cost == again.cost
    assert first.cost == pytest.approx(plan_path(cost_map, (0.05, 0.05), (5.95, 5.95)).cost)
