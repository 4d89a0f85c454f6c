"""The one encoder from a cost map to the observation's map channels, and the two maps that go through it."""

import numpy as np
import pytest

from terrain_rl import CostMap, GridSpec, InputError
from terrain_rl.envs.channels import CHANNELS, FULL, encode_channels
from terrain_rl.envs.crop import OFF_MAP
from terrain_rl.envs.sensing import SensedMap
from terrain_rl.envs.world import build_world


def test_channels_by_hand():
    grid = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(1, 6))
    cost_map = CostMap(grid, {"cost": [[0.0, 0.5, 1.0, np.nan, np.nan, 0.3]],
                              "passable": [[1, 1, 0, np.nan, 1, np.nan]]})
    channels = encode_channels(cost_map)
    assert CHANNELS == ("cost", "lethal", "unknown") and channels.dtype == np.uint8
    # 0.5 · 255 = 127.5 rounds to even (128); a passable cell of unknown cost counts as cost 1; an unknown cell
    # has no cost whatever its cost layer says
    assert channels[0].tolist() == [[0, 128, 255, 0, 255, 0]]
    assert channels[1].tolist() == [[0, 0, 255, 0, 0, 0]]
    assert channels[2].tolist() == [[0, 0, 0, 255, 0, 255]]
    assert OFF_MAP == (FULL, FULL, 0)  # off the map reads as lethal and known


def test_channels_go_into_a_given_array():
    grid = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(2, 2))
    cost_map = CostMap(grid, {"cost": np.full((2, 2), 0.2), "passable": np.ones((2, 2))})
    padded = np.full((3, 4, 4), 9, dtype=np.uint8)
    out = encode_channels(cost_map, padded[:, 1:3, 1:3])
    assert out.base is padded and (padded[0, 1:3, 1:3] == 51).all() and (padded[1:, 1:3, 1:3] == 0).all()
    assert (padded[:, 0] == 9).all()  # only the view is written
    with pytest.raises(InputError, match="uint8"):
        encode_channels(cost_map, np.zeros((3, 2, 2), dtype=np.float32))
    with pytest.raises(InputError, match="CostMap"):
        encode_channels(np.zeros((2, 2)))


@pytest.fixture(scope="module")
def world():
    return build_world(5, size_m=8.0)


def test_the_sensed_map_is_encoded_by_it(world):
    sensed = SensedMap(world, rng=np.random.default_rng(1))
    assert (sensed.channels[2] == FULL).all() and not sensed.channels[:2].any()
    for k in (len(world.free_cells) // 3, 2 * len(world.free_cells) // 3):
        x, y = world.fine.cell_to_world(*world.free_cells[k])
        sensed.scan(float(x), float(y), 1.0)
        np.testing.assert_array_equal(sensed.channels, encode_channels(sensed.cost_map()))
        # what a planner reads: cost 1 on every lethal cell, none on an undecided one, 0 … 1 elsewhere
        cost, passable = sensed.cost_map().cost, sensed.cost_map().passable
        assert (passable == 0).any() and (cost[passable == 0] == 1.0).all()
        assert np.isnan(cost[np.isnan(passable)]).all()
        assert ((cost[passable == 1] >= 0) & (cost[passable == 1] <= 1)).all()
    known = sensed.cost_map().known
    assert known.any() and (sensed.channels[2][known] == 0).all()
    sensed.clear()
    assert (sensed.channels[2] == FULL).all() and not sensed.channels[:2].any()


def test_the_oracle_channels_pool_the_ground_truth(world):
    _, lethal = world.terrain.hazards(world.profile)
    rows, cols = world.map_grid.shape
    blocks_lethal = lethal[:rows * 2, :cols * 2].reshape(rows, 2, cols, 2).any(axis=(1, 3))
    blocks_cost = world.cost[:rows * 2, :cols * 2].reshape(rows, 2, cols, 2).mean(axis=(1, 3))
    channels = world.oracle_channels
    assert blocks_lethal.any()
    np.testing.assert_array_equal(channels[1], np.where(blocks_lethal, FULL, 0))
    np.testing.assert_array_equal(channels[0], np.where(blocks_lethal, FULL, np.round(blocks_cost * FULL)))
    assert not channels[2].any()


class _LowCostEverywhere:
    """The world map's thresholds, but a cost layer of 0.3 wherever they decided, lethal cells included (a
    method whose cost is a score, not 1 where it says impassable)."""

    min_points = 3

    def __init__(self):
        from terrain_rl.mapping import map_cost_method

        self.base = map_cost_method()

    def reach_cells(self):
        return self.base.reach_cells()

    def decide(self, features):
        decision = dict(self.base.decide(features))
        decision["cost"] = np.where(np.isfinite(decision["passable"]), 0.3, np.nan)
        return decision

    def describe(self):
        return {"method": "low cost everywhere"}


def test_a_lethal_cell_costs_1_in_the_sensed_map_whatever_the_methods_cost_layer_says(world):
    sensed = SensedMap(world, method=_LowCostEverywhere(), rng=np.random.default_rng(2))
    x, y = world.fine.cell_to_world(*world.free_cells[len(world.free_cells) // 2])
    sensed.scan(float(x), float(y), 0.5)
    cost, passable = sensed.cost_map().cost, sensed.cost_map().passable
    assert (passable == 0).any() and (passable == 1).any()
    assert (cost[passable == 0] == 1.0).all() and (cost[passable == 1] == np.float32(0.3)).all()
    assert (sensed.channels[0][passable == 1] == round(0.3 * FULL)).all()
