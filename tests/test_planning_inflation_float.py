"""Inflation on float cost (what the planner uses), against a grid worked by hand, and its agreement with the
uint8 form Nav2 reads."""

import math

import numpy as np
import pytest
from planning_helpers import make_map

from terrain_rl.errors import InputError
from terrain_rl.planning import Inflation, traversal_cost

INFLATION = Inflation(inflation_radius=0.3, cost_scaling_factor=10.0, inscribed_radius=0.1)
RES = 0.1


def decay(d_cells):
    """exp(−10 · (d · 0.1 m − 0.1 m)) for a distance of d cells."""
    return math.exp(-10.0 * (d_cells * RES - 0.1))


def hand_grid():
    """5 × 5, one lethal cell in the middle, cost 0.2, one cell of cost 0.5 and one unknown corner."""
    cost = np.full((5, 5), 0.2)
    lethal = np.zeros((5, 5), dtype=bool)
    lethal[2, 2] = True
    cost[2, 2] = 1.0
    cost[2, 0] = 0.5
    cost[0, 0] = np.nan
    return cost, lethal


def expected(inflate_unknown=False):
    d1, d2 = decay(math.sqrt(2)), decay(2.0)  # 0.6609, 0.3679
    d5, d8 = decay(math.sqrt(5)), decay(math.sqrt(8))  # 0.2905, 0.1607
    corner = d8 if inflate_unknown else np.nan
    return np.array([
        [corner, d5, d2, d5, 0.2],   # the corners at √8 cells: 0.1607 < 0.2 keeps 0.2
        [d5, d1, np.nan, d1, d5],    # the four neighbours at 1 cell (0.1 m ≤ the inscribed 0.1 m) are blocked
        [0.5, np.nan, np.nan, np.nan, d2],  # the 0.5 cell at 2 cells stays 0.5 (0.3679 is less)
        [d5, d1, np.nan, d1, d5],
        [0.2, d5, d2, d5, 0.2],
    ])


def test_float_inflation_by_hand():
    cost, lethal = hand_grid()
    out, blocked = INFLATION.inflate(cost, lethal, RES)
    want = expected()
    assert np.argwhere(blocked).tolist() == [[1, 2], [2, 1], [2, 2], [2, 3], [3, 2]]
    free = ~blocked
    np.testing.assert_allclose(out[free], want[free], rtol=1e-12)
    assert math.isnan(out[0, 0])  # unknown stays unknown without inflate_unknown
    assert abs(out[1, 1] - 0.6609) < 1e-4 and abs(out[0, 2] - 0.3679) < 1e-4 and abs(out[0, 1] - 0.2905) < 1e-4
    assert np.isnan(cost[0, 0]) and cost[1, 1] == 0.2  # the input is not changed


def test_float_inflation_of_unknown_cells_and_reach():
    cost, lethal = hand_grid()
    out, _ = Inflation(0.3, 10.0, 0.1, inflate_unknown=True).inflate(cost, lethal, RES)
    assert out[0, 0] == pytest.approx(decay(math.sqrt(8)), rel=1e-12)
    # a reach of 0.2 m (2 cells) leaves the cells at √5 and √8 cells as they were
    near, _ = Inflation(0.2, 10.0, 0.1).inflate(cost, lethal, RES)
    assert near[0, 1] == 0.2 and near[1, 1] == pytest.approx(decay(math.sqrt(2))) and near[0, 2] == pytest.approx(
        decay(2.0))
    untouched, blocked = INFLATION.inflate(cost, np.zeros_like(lethal), RES)
    np.testing.assert_array_equal(untouched, cost)
    assert not blocked.any()
    with pytest.raises(InputError, match="resolution"):
        INFLATION.inflate(cost, lethal, 0.0)
    with pytest.raises(InputError, match="shape"):
        INFLATION.inflate(cost, lethal[:4], RES)


def test_the_uint8_form_is_nav2s_truncation_of_the_decay():
    d = np.array([1.5, 2.0, 2.5, 3.0, 4.0, 7.0])
    costs = INFLATION.compute_cost(d, RES)
    assert costs.tolist() == np.trunc(252 * INFLATION.decay(d, RES)).astype(int).tolist()
    assert costs.tolist() == [int(252 * decay(v)) for v in d]


def test_traversal_cost_inflates_the_float_cost_by_hand():
    cost, lethal = hand_grid()
    passable = np.where(lethal, 0.0, 1.0)
    passable[0, 0] = np.nan
    cost_map = make_map(np.where(lethal, 1.0, cost), passable, resolution=RES)
    costs = traversal_cost(cost_map, weight=2.0, inflation=INFLATION)
    want = expected()
    blocked = np.isnan(want)
    assert np.isinf(costs[blocked]).all() and np.isfinite(costs[~blocked]).all()
    np.testing.assert_allclose(costs[~blocked], 1.0 + 2.0 * want[~blocked].astype(np.float32), rtol=1e-6)
    free_unknown = traversal_cost(cost_map, weight=2.0, unknown="free",
                                  inflation=Inflation(0.3, 10.0, 0.1, inflate_unknown=True))
    assert free_unknown[0, 0] == pytest.approx(1.0 + 2.0 * decay(math.sqrt(8)), rel=1e-9)


def test_a_cost_off_nav2s_252_steps_is_kept_exactly():
    # round(0.499 · 252) = 126 = 0.5 · 252: quantising to costmap_2d values would raise this cell to 0.5
    cost = np.full((1, 8), 0.499)
    passable = np.ones((1, 8))
    passable[0, 0] = 0.0
    cost[0, 0] = 1.0
    costs = traversal_cost(make_map(cost, passable, resolution=RES), weight=1.0, inflation=INFLATION)
    assert costs[0, 7] == 1.0 + float(np.float32(0.499))  # out of reach (7 cells)
    assert costs[0, 3] == 1.0 + float(np.float32(0.499))  # in reach, decay(3) = 0.135 < 0.499


@pytest.mark.parametrize("radius_cells", [0, 1, 3, 6])
def test_the_distance_within_the_reach_is_scipys_exact_transform_on_random_obstacle_fields(radius_cells):
    from scipy import ndimage

    rng = np.random.default_rng(radius_cells)
    inflation = Inflation(inflation_radius=radius_cells * RES, cost_scaling_factor=10.0, inscribed_radius=0.1)
    fields = [rng.random((40, 37)) < p for p in (0.02, 0.2, 0.6)]
    fields.append(ndimage.binary_dilation(rng.random((40, 37)) < 0.01, iterations=4))  # solid blobs
    fields.append(np.ones((9, 9), bool))  # lethal everywhere: no free cell to measure from
    edge = np.zeros((12, 15), bool)
    edge[:, 0] = edge[0, :] = True  # lethal only along the borders
    fields.append(edge)
    cells = inflation.cell_inflation_radius(RES)  # Nav2's ceil(radius / resolution), in floats
    assert cells in (radius_cells, radius_cells + 1)
    for lethal in fields:
        distance, reach = inflation._reach(lethal, RES)
        exact = ndimage.distance_transform_edt(~lethal)
        np.testing.assert_array_equal(reach, exact <= cells)
        np.testing.assert_array_equal(distance[reach], exact[reach])  # bit for bit, not to a tolerance
        assert np.all(distance[~reach] > cells)
