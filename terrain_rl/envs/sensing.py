"""The sensed map: the paper's sense step, run by the real pipeline on simulated LMS200 scans.

At each stop the rover takes a tilting scan with :class:`~terrain_rl.sim.lidar.SimulatedLidar` (a
:class:`~terrain_rl.rangeimage.ScanPlan`; the envs default to :data:`ENV_SCAN_PLAN`), the image becomes
base-frame points with ``rangeimage.to_points`` and world-frame points with the scan's pose
(``rangeimage.world_points``), ``build_costmap`` turns them into a cost map on the episode's map grid, and the
known cells of that map overwrite the episode's sensed map. Cells never seen stay unknown; the newest
observation of a cell wins (it is usually the closer, denser one).

:data:`ENV_SCAN_PLAN` is coarser than the paper's 90-line scan so that a scan costs about 3 ms: 30 lines over
−40° … −5°, the tilts whose rays meet level ground 1.2 … 11 m ahead of the 1 m high scanner (steeper lines
land under the bumper, shallower ones beyond the LMS200's 8.2 m), 100° at 1°.

The decision is ``ThresholdBaseline(normalization="fixed")``: minmax normalisation rescales each scan by its
own extremes, so the same rock would get a different cost in every scan and the fused map would be
inconsistent; a fixed scale means the same in every scan. Any other :class:`~terrain_rl.decision.CostMethod`
(e.g. a fitted classifier's ``ClassifierCostMethod``) can be passed instead.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..costmap import CostMap
from ..decision import ThresholdBaseline, build_costmap
from ..rangeimage import ScanPlan, world_points
from ..sim.lidar import SimulatedLidar
from .channels import encode_channels
from .world import World

ENV_SCAN_PLAN = ScanPlan(lines=30, tilt_start_deg=-40.0, tilt_end_deg=-5.0, fov_deg=100.0, resolution_deg=1.0)


def default_cost_method() -> ThresholdBaseline:
    return ThresholdBaseline(normalization="fixed", roughness_scale=2e-3, min_points=3)


class SensedMap:
    """The episode's map built from scans: fused ``cost`` and ``passable`` on the map grid, and their
    observation channels (cost, lethal, unknown; :func:`~terrain_rl.envs.channels.encode_channels`).

    Args:
        world: the terrain's :class:`World`.
        channels: a (3, rows, cols) uint8 array to write into (the env's padded map interior), or None.
        plan: the :class:`ScanPlan` of a stop.
        method: the cost method; default :func:`default_cost_method`.
        rng: noise and dropouts of the simulated scanner.
    """

    def __init__(self, world: World, channels: np.ndarray | None = None, plan: ScanPlan | None = None,
                 method=None, rng: np.random.Generator | None = None):
        self.world = world
        self.grid = world.map_grid
        self.plan = ENV_SCAN_PLAN if plan is None else plan
        self.method = default_cost_method() if method is None else method
        self.rng = np.random.default_rng() if rng is None else rng
        shape = self.grid.shape
        self.channels = np.zeros((3,) + shape, dtype=np.uint8) if channels is None else channels
        self.cost = np.full(shape, np.nan, dtype=np.float32)
        self.passable = np.full(shape, np.nan, dtype=np.float32)
        self.scans = 0
        self.clear()

    def clear(self) -> None:
        self.cost[:] = np.nan
        self.passable[:] = np.nan
        self.scans = 0
        encode_channels(self.cost_map(), self.channels)

    def scan(self, x: float, y: float, yaw: float) -> int:
        """Take a scan at pose (x, y, yaw) and fuse it; returns the number of points it gave."""
        lidar = SimulatedLidar(self.world.terrain, pose=(x, y, yaw), seed=self.rng)
        image = lidar.scan(self.plan)
        return self.fuse_points(world_points(image))

    def fuse_points(self, points: np.ndarray) -> int:
        """Build a cost map of world-frame points on the map grid and fuse its known cells."""
        self.scans += 1
        if len(points) == 0:
            return 0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cm = build_costmap(points, grid=self.grid, method=self.method, fill_holes=False, source="env scan")
        passable = cm.passable
        known = np.isfinite(passable)
        cost = np.clip(np.nan_to_num(cm.cost, nan=1.0), 0.0, 1.0)
        lethal = known & (passable == 0)
        self.passable[known] = passable[known]
        self.cost[known] = np.where(lethal[known], 1.0, cost[known])
        encode_channels(self.cost_map(), self.channels)
        return int(len(points))

    def cost_map(self) -> CostMap:
        """The fused map as a :class:`CostMap` of ``cost`` and ``passable`` (NaN unknown), for planners; a
        fused map keeps no feature layers, so it has no others."""
        return CostMap(self.grid, {"cost": self.cost, "passable": self.passable},
                       {"method": "sensed", "scans": self.scans})
