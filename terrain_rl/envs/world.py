"""Per-terrain data the environments precompute once: ground truth on the fine grid, the map grid, free space.

A :class:`World` is everything an episode on one terrain seed needs that does not change during it:

* ``blocked``: ground-truth lethal cells (``Terrain.hazards``) dilated by the rover's inscribed radius, i.e. the
  cells where the rover's centre would put its footprint on a hazard. Entering one is a crash. The planner's
  inflation blocks exactly the same cells (Euclidean distance between cell centres ≤ inscribed radius), so the
  oracle planner's paths are crash-free by construction;
* ``cost``: ground-truth traversal cost per fine cell, from the class cost table (0 smooth … 1 lethal);
* ``truth_map``: the ground truth as a :class:`~terrain_rl.costmap.CostMap` on the fine grid (for the oracle):
  ``cost``, ``passable`` and the terrain's true ``elevation``;
* ``oracle_channels``: the ground truth pooled onto the coarser *map grid* the observations are cropped from,
  encoded by :func:`~terrain_rl.envs.channels.encode_channels` as the sensed map is;
* ``component``: connected free space, so start and goal can be drawn in the same component in O(1).

:func:`get_world` keeps an LRU cache per process, so resets on a seen seed cost microseconds, and the terrains
come from the disk cache of :mod:`terrain_rl.sim.terrain_store`, so a seed one process (a worker, an earlier run)
generated is loaded, not generated again, by every other.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..classes import CLASS_NAMES
from ..classify.costs import CostTable
from ..costmap import CostMap
from ..errors import InputError
from ..grid import GridSpec
from ..planning import PATH_COST_WEIGHT
from ..rover import K10, RoverProfile
from ..sim.presets import PRESETS
from ..sim.terrain import Terrain
from ..sim.terrain_store import cached_terrain
from .channels import encode_channels

#: The envs' terrain seeds for driving policies: training, validation (the EvalCallback's model selection during
#: training) and held-out (``evaluate-policy``'s reported figures). The three never overlap, so the reported
#: figures are not selected on.
POLICY_TRAIN_SEEDS = tuple(range(0, 256))
POLICY_VALIDATION_SEEDS = tuple(range(50_000, 50_050))
POLICY_HELDOUT_SEEDS = tuple(range(100_000, 100_100))
#: The names a config gives them (``terrain_seeds: heldout``).
SEED_SETS = {"train": POLICY_TRAIN_SEEDS, "validation": POLICY_VALIDATION_SEEDS, "heldout": POLICY_HELDOUT_SEEDS}

#: ``preset="mixed"``: terrain seed s is built with ``MIXED_PRESETS[s % 2]``, half lunar and half field terrains in
#: every seed set (each set is a range of consecutive seeds).
MIXED = "mixed"
MIXED_PRESETS = ("lunar", "field")

#: Extra clearance (m) beyond the inscribed radius of start and goal cells.
START_ROOM = 0.25


def resolve_seeds(seeds) -> tuple[int, ...]:
    """A seed-set name ("train", "heldout") or an iterable of ints → a tuple of ints."""
    if isinstance(seeds, str):
        if seeds not in SEED_SETS:
            raise InputError(f"unknown terrain seed set {seeds!r}; choose one of {sorted(SEED_SETS)} or pass a "
                             "list of integer seeds")
        return SEED_SETS[seeds]
    try:
        out = tuple(int(s) for s in seeds)
    except (TypeError, ValueError):
        raise InputError(f"terrain_seeds must be 'train', 'heldout' or a list of integers, got {seeds!r}") from None
    if not out:
        raise InputError("terrain_seeds is empty; give at least one terrain seed")
    return out


@dataclass
class World:
    """Precomputed ground truth of one terrain (see the module docstring)."""

    terrain: Terrain
    profile: RoverProfile
    fine: GridSpec
    map_grid: GridSpec
    blocked: np.ndarray  # (rows, cols) bool, fine grid
    clearance: np.ndarray  # (rows, cols) float32, distance (m) to the nearest ground-truth lethal cell
    cost: np.ndarray  # (rows, cols) float32 in [0, 1], fine grid
    component: np.ndarray  # (rows, cols) int32 label of free space (0 = blocked)
    free_cells: np.ndarray  # (K, 2) row, col of free fine cells in the interior
    oracle_channels: np.ndarray  # (3, map rows, map cols) uint8: cost, lethal, unknown
    truth_map: CostMap

    def is_blocked(self, x, y) -> np.ndarray:
        """Ground truth: would the rover centred at (x, y) touch a hazard? Off the map counts as blocked."""
        row, col, inside = self.fine.world_to_cell(x, y)
        return ~inside | self.blocked[row, col]

    def cost_at(self, x, y) -> np.ndarray:
        row, col, inside = self.fine.world_to_cell(x, y)
        return np.where(inside, self.cost[row, col], 1.0)


def path_cost(world: World, path_xy, weight: float = PATH_COST_WEIGHT) -> tuple[float, float]:
    """(cost, length) of a polyline on the ground truth: ∫ (1 + weight · cost) ds, sampled every half cell."""
    path = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if len(path) < 2:
        return 0.0, 0.0
    seg = np.diff(path, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    step = world.fine.resolution / 2.0
    total_cost = 0.0
    for (x0, y0), (dx, dy), length in zip(path[:-1], seg, lengths, strict=True):
        if length == 0:
            continue
        n = max(1, int(math.ceil(length / step)))
        t = (np.arange(n) + 0.5) / n
        c = world.cost_at(x0 + t * dx, y0 + t * dy)
        total_cost += float(np.mean(1.0 + weight * c) * length)
    return total_cost, float(lengths.sum())


def _class_costs(profile: RoverProfile) -> np.ndarray:
    table = CostTable.for_rover(profile)
    return np.array([table.cost(name) for name in CLASS_NAMES], dtype=np.float32)


def preset_for(seed: int, preset: str) -> str:
    """The terrain preset of ``seed``: ``preset`` itself, or for ``"mixed"`` the one :data:`MIXED_PRESETS` gives."""
    if preset == MIXED:
        return MIXED_PRESETS[int(seed) % len(MIXED_PRESETS)]
    if preset not in PRESETS:
        raise InputError(f"unknown terrain preset {preset!r}; choose one of {', '.join(PRESETS + (MIXED,))}")
    return preset


def build_world(seed: int, preset: str = "lunar", size_m: float = 16.0, resolution: float = 0.125,
                map_resolution: float = 0.25, profile: RoverProfile = K10, margin: float = 1.5) -> World:
    """Generate terrain ``seed`` and precompute its ground truth (see :class:`World`); ``preset`` may be
    ``"mixed"`` (:func:`preset_for`)."""
    preset = preset_for(seed, preset)
    ratio = map_resolution / resolution
    if map_resolution < resolution or abs(ratio - round(ratio)) > 1e-6:
        raise InputError(f"map_resolution ({map_resolution:g} m) must be a whole multiple of the terrain "
                         f"resolution ({resolution:g} m)")
    terrain = cached_terrain(int(seed), size_m=float(size_m), resolution=float(resolution), preset=preset)
    fine = terrain.grid
    _, lethal = terrain.hazards(profile)
    distance = ndimage.distance_transform_edt(~lethal) * resolution
    blocked = distance <= profile.inscribed_radius
    class_cost = _class_costs(profile)[np.clip(terrain.classes, 0, len(CLASS_NAMES) - 1)]
    cost = np.where(lethal, 1.0, np.minimum(class_cost, 0.99)).astype(np.float32)
    # interior free cells, away from the edges so the scanner and the crop see terrain around them
    edge = int(math.ceil(margin / resolution))
    interior = np.zeros_like(blocked)
    interior[edge:-edge, edge:-edge] = True
    component, _ = ndimage.label(~blocked)
    # starts and goals keep a little room around the footprint, so no episode begins or ends jammed on a hazard
    roomy = distance > profile.inscribed_radius + START_ROOM
    free_cells = np.argwhere(interior & roomy).astype(np.int32)

    k = int(round(ratio))
    rows, cols = fine.rows // k, fine.cols // k
    map_grid = GridSpec(origin=fine.origin, resolution=map_resolution, shape=(rows, cols))
    lethal_pooled = lethal[:rows * k, :cols * k].reshape(rows, k, cols, k).any(axis=(1, 3))
    cost_pooled = cost[:rows * k, :cols * k].reshape(rows, k, cols, k).mean(axis=(1, 3))
    pooled = CostMap(map_grid, {"cost": cost_pooled, "passable": ~lethal_pooled})
    channels = encode_channels(pooled)
    truth = CostMap(fine, {"elevation": terrain.height, "cost": np.where(lethal, 1.0, cost),
                           "passable": ~lethal},
                    {"method": "ground truth", "source": f"terrain {preset} seed {seed}"})
    return World(terrain=terrain, profile=profile, fine=fine, map_grid=map_grid, blocked=blocked,
                 clearance=distance.astype(np.float32), cost=cost,
                 component=component.astype(np.int32), free_cells=free_cells, oracle_channels=channels,
                 truth_map=truth)


class WorldCache:
    """LRU cache of :class:`World` s keyed by every argument of :func:`build_world`."""

    def __init__(self, capacity: int = 256):
        self.capacity = int(capacity)
        self._items: OrderedDict = OrderedDict()

    def get(self, seed: int, **kwargs) -> World:
        key = (int(seed), tuple(sorted((k, v) for k, v in kwargs.items())))
        world = self._items.get(key)
        if world is None:
            world = build_world(seed, **kwargs)
            self._items[key] = world
            while len(self._items) > self.capacity:
                self._items.popitem(last=False)
        else:
            self._items.move_to_end(key)
        return world


_CACHE = WorldCache()


def get_world(seed: int, **kwargs) -> World:
    """The (cached) :class:`World` of a terrain seed."""
    return _CACHE.get(seed, **kwargs)


def sample_episode(world: World, rng: np.random.Generator, goal_distance=(4.0, 7.0),
                   tries: int = 200) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """A start pose (x, y, yaw) and a goal (x, y), both free, in one free-space component, ``goal_distance``
    apart (metres, a range). Raises :class:`InputError` if the terrain has no such pair."""
    lo, hi = goal_distance
    res = world.fine.resolution
    cells = world.free_cells
    if len(cells) == 0:
        raise InputError(f"terrain seed {world.terrain.seed} has no free cell for the rover")
    for _ in range(tries):
        r, c = cells[rng.integers(len(cells))]
        x, y = world.fine.cell_to_world(r, c)
        x, y = float(x) + rng.uniform(-0.3, 0.3) * res, float(y) + rng.uniform(-0.3, 0.3) * res
        distance = rng.uniform(lo, hi)
        bearing = rng.uniform(-math.pi, math.pi)
        gx, gy = x + distance * math.cos(bearing), y + distance * math.sin(bearing)
        gr, gc, inside = world.fine.world_to_cell(gx, gy)
        if not inside:
            continue
        gr, gc = int(gr), int(gc)
        edge = int(math.ceil(1.0 / res))
        if not (edge <= gr < world.fine.rows - edge and edge <= gc < world.fine.cols - edge):
            continue
        room = world.clearance[gr, gc] > world.profile.inscribed_radius + START_ROOM
        if not room or world.component[gr, gc] != world.component[r, c]:
            continue
        yaw = rng.uniform(-math.pi, math.pi)
        return (x, y, yaw), (float(gx), float(gy))
    raise InputError(f"could not place a start and a goal {lo:g} … {hi:g} m apart in free space on terrain seed "
                     f"{world.terrain.seed} after {tries} tries; lower goal_distance")
