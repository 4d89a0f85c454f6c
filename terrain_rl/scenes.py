"""A small built-in point-cloud scene after the paper's office test: floor, rumpled cloth, a person, a ditch.

Sampled directly as points (no scanner model), it exercises the cost-map pipeline on its own; the simulator
(:mod:`terrain_rl.sim`) scans full terrains through the LMS200 model.
"""

from __future__ import annotations

import numpy as np


def office_points(seed: int = 0, n_floor: int = 60_000, noise: float = 0.003) -> np.ndarray:
    """Points (N, 3) of a 6 × 6 m floor ahead of the rover (x 1 … 7 m, y −3 … 3 m) with:

    * a rumpled-cloth patch (x 3 … 4.5, y −2.5 … −0.5): folds of ±4 cm;
    * a person-sized box (0.5 × 0.4 × 1.7 m) at x 5, y 1;
    * a ditch 15 cm deep and 0.5 m wide across y at x 2.0 … 2.5.
    """
    rng = np.random.default_rng(seed)
    x = rng.uniform(1.0, 7.0, n_floor)
    y = rng.uniform(-3.0, 3.0, n_floor)
    z = np.zeros(n_floor)
    cloth = (x > 3.0) & (x < 4.5) & (y > -2.5) & (y < -0.5)
    z[cloth] = 0.04 * np.sin(9.0 * x[cloth]) * np.cos(7.0 * y[cloth]) + 0.02 * rng.standard_normal(cloth.sum())
    ditch = (x > 2.0) & (x < 2.5)
    z[ditch] = -0.15
    person = (np.abs(x - 5.0) < 0.25) & (np.abs(y - 1.0) < 0.2)
    x, y, z = x[~person], y[~person], z[~person]
    # The person's sides and top.
    n_side = 4000
    h = rng.uniform(0.0, 1.7, n_side)
    side = rng.integers(0, 4, n_side)
    t = rng.uniform(-1.0, 1.0, n_side)
    px = np.where(side == 0, 4.75, np.where(side == 1, 5.25, 5.0 + 0.25 * t))
    py = np.where(side == 2, 0.8, np.where(side == 3, 1.2, 1.0 + 0.2 * t))
    top = rng.uniform(-1, 1, (600, 2)) * [0.25, 0.2] + [5.0, 1.0]
    points = np.concatenate([
        np.column_stack([x, y, z]),
        np.column_stack([px, py, h]),
        np.column_stack([top, np.full(len(top), 1.7)]),
    ])
    points[:, 2] += noise * rng.standard_normal(len(points))
    return points
