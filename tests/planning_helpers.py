"""Cost maps built directly from layers, for the planning tests."""

from __future__ import annotations

import numpy as np

from terrain_rl import CostMap, GridSpec


def make_map(cost, passable, origin=(0.0, 0.0), resolution=0.1) -> CostMap:
    cost = np.asarray(cost, dtype=float)
    layers = {"cost": cost, "passable": np.asarray(passable, dtype=float)}
    return CostMap(GridSpec(origin=origin, resolution=resolution, shape=cost.shape), layers)


def random_map(shape=(37, 53), seed=0, lethal=0.1, unknown=0.1, origin=(-2.0, 3.0), resolution=0.1) -> CostMap:
    rng = np.random.default_rng(seed)
    cost = rng.random(shape)
    passable = np.ones(shape)
    passable[rng.random(shape) < lethal] = 0.0
    passable[rng.random(shape) < unknown] = np.nan
    cost[passable == 0] = 1.0
    cost[np.isnan(passable)] = np.nan
    return make_map(cost, passable, origin, resolution)
