"""The compiled A* backend against skimage's MCP_Geometric and scipy's Dijkstra on an explicit graph."""

import math

import numpy as np
import pytest
from planning_helpers import make_map, random_map
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from terrain_rl.errors import InputError
from terrain_rl.planning import Inflation, Planner, PlanStatus, plan_path
from terrain_rl.planning._astar import astar, pad_costs

MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]


def explicit_graph(costs):
    """The 8-connected graph with MCP_Geometric's edge cost ℓ · (c_a + c_b) / 2, as a sparse matrix."""
    rows, cols = costs.shape
    index = np.arange(costs.size).reshape(costs.shape)
    sources, targets, weights = [], [], []
    for dr, dc in MOVES:
        a = (slice(max(0, -dr), rows - max(0, dr)), slice(max(0, -dc), cols - max(0, dc)))
        b = (slice(max(0, dr), rows - max(0, -dr)), slice(max(0, dc), cols - max(0, -dc)))
        ok = np.isfinite(costs[a]) & np.isfinite(costs[b])
        sources.append(index[a][ok])
        targets.append(index[b][ok])
        weights.append(math.hypot(dr, dc) * (costs[a][ok] + costs[b][ok]) / 2)
    return coo_matrix((np.concatenate(weights), (np.concatenate(sources), np.concatenate(targets))),
                      shape=(costs.size, costs.size)).tocsr()


def passable_cells(planner, rng, count):
    cells = np.argwhere(np.isfinite(planner.costs))
    return cells[rng.choice(len(cells), size=count, replace=False)]


def check_path(planner, result, start, goal):
    """The path joins start and goal by 8-neighbour steps through passable cells and costs what it says."""
    cells = result.cells
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    steps = np.diff(cells, axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1)
    costs = planner.costs[cells[:, 0], cells[:, 1]]
    assert np.isfinite(costs).all()
    walked = np.sum(np.hypot(steps[:, 0], steps[:, 1]) * (costs[:-1] + costs[1:]) / 2) * planner.grid.resolution
    assert result.cost == pytest.approx(walked, rel=1e-12)


@pytest.mark.parametrize("unknown, inflation", [
    ("lethal", None),
    ("free", None),
    (0.3, None),
    ("lethal", Inflation(inflation_radius=0.3, inscribed_radius=0.1)),
])
@pytest.mark.parametrize("seed", range(4))
def test_astar_cost_equals_mcp_and_scipy_dijkstra(seed, unknown, inflation):
    rng = np.random.default_rng(seed)
    # inflation widens every lethal cell, so fewer of them keep the map connected
    lethal = 0.12 if inflation is None else 0.03
    cost_map = random_map(shape=(31 + seed, 47 - seed), seed=seed, lethal=lethal, unknown=0.12)
    weight = float(rng.uniform(0.5, 8.0))
    astar_planner = Planner(cost_map, weight=weight, unknown=unknown, inflation=inflation)
    mcp_planner = Planner(cost_map, weight=weight, unknown=unknown, inflation=inflation, backend="mcp")
    assert astar_planner.backend == "astar" and np.array_equal(astar_planner.costs, mcp_planner.costs)
    graph = explicit_graph(astar_planner.costs)
    cols = cost_map.grid.cols
    reached = 0
    for start, goal in passable_cells(astar_planner, rng, 16).reshape(8, 2, 2):
        start_xy = cost_map.grid.cell_to_world(start[0], start[1])
        goal_xy = cost_map.grid.cell_to_world(goal[0], goal[1])
        fast = astar_planner.plan(start_xy, goal_xy)
        slow = mcp_planner.plan(start_xy, goal_xy)
        reference = dijkstra(graph, indices=start[0] * cols + start[1])[goal[0] * cols + goal[1]]
        if math.isinf(reference):
            assert fast.status is PlanStatus.NO_PATH and slow.status is PlanStatus.NO_PATH
            continue
        reached += 1
        assert fast.success and slow.success
        assert fast.cost == pytest.approx(reference * cost_map.grid.resolution, rel=1e-9)
        assert fast.cost == pytest.approx(slow.cost, rel=1e-9)
        check_path(astar_planner, fast, start, goal)
    assert reached >= 4  # the maps are meant to be mostly connected


def test_heuristic_narrows_the_search_and_dijkstra_mode_agrees():
    costs = np.ones((120, 120))
    costs[20:100, 60] = np.inf
    padded = pad_costs(costs)
    informed, cells, expanded = astar(padded, 60, 5, 60, 115, 1.0)
    plain, plain_cells, plain_expanded = astar(padded, 60, 5, 60, 115, 0.0)
    assert informed == pytest.approx(plain, rel=1e-12)
    assert expanded < plain_expanded / 3
    assert tuple(cells[0]) == (60, 5) and tuple(cells[-1]) == (60, 115)
    reference = dijkstra(explicit_graph(costs), indices=60 * 120 + 5)[60 * 120 + 115]
    assert informed == pytest.approx(reference, rel=1e-12)


def test_heap_growth_keeps_the_result():
    rng = np.random.default_rng(11)
    costs = 1.0 + 4.0 * rng.random((90, 70))
    costs[rng.random(costs.shape) < 0.15] = np.inf
    costs[0, 0] = costs[-1, -1] = 1.0
    padded = pad_costs(costs)
    roomy = astar(padded, 0, 0, 89, 69, 1.0)
    cramped = astar(padded, 0, 0, 89, 69, 1.0, 8)  # too small for one expansion: grows many times
    assert roomy[0] == cramped[0] and np.array_equal(roomy[1], cramped[1]) and roomy[2] == cramped[2]
    reference = dijkstra(explicit_graph(costs), indices=0)[-1]
    assert roomy[0] == pytest.approx(reference, rel=1e-12)


def test_start_equals_goal_and_no_path():
    passable = np.ones((8, 12))
    passable[:, 6] = 0
    cost_map = make_map(np.zeros((8, 12)), passable)
    for backend in ("astar", "mcp"):
        same = plan_path(cost_map, (0.25, 0.25), (0.25, 0.25), backend=backend)
        assert same.success and same.cost == 0.0 and same.length == 0.0 and same.cells.tolist() == [[2, 2]]
        cut = plan_path(cost_map, (0.25, 0.25), (1.05, 0.25), backend=backend)
        assert cut.status is PlanStatus.NO_PATH and math.isinf(cut.cost)


def test_corner_gaps_are_passable_in_both_backends():
    # Two lethal cells touching at a corner: the diagonal between them is allowed (as in MCP and NavFn).
    passable = np.ones((2, 2))
    passable[0, 1] = passable[1, 0] = 0
    cost_map = make_map(np.zeros((2, 2)), passable)
    for backend in ("astar", "mcp"):
        result = plan_path(cost_map, (0.05, 0.05), (0.15, 0.15), backend=backend)
        assert result.cost == pytest.approx(0.1 * math.sqrt(2), rel=1e-12)


def test_unknown_backend_is_an_input_error():
    cost_map = make_map(np.zeros((4, 4)), np.ones((4, 4)))
    with pytest.raises(InputError, match="backend"):
        Planner(cost_map, backend="dijkstra")
    with pytest.raises(InputError, match="backend"):
        plan_path(cost_map, (0.05, 0.05), (0.35, 0.35), backend="MCP")
