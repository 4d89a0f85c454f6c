"""The sensed map: the paper's sense step, run by the real pipeline on simulated LMS200 scans.

At each stop the rover takes a tilting scan with :class:`~terrain_rl.sim.lidar.SimulatedLidar` (a
:class:`~terrain_rl.rangeimage.ScanPlan`; the envs default to :data:`ENV_SCAN_PLAN`), and the image, with its
world pose, is fused into the episode's :class:`~terrain_rl.mapping.TerrainMap` on the map grid
(``integrate_image``: its echoes into the cells' statistics, every beam walked through the grid). The cost map
is the world map's decision over everything fused so far: no scan overwrites another, a cell is decided on
all its points, and cells no scan has seen stay unknown (``visibility`` tells unseen, swept and seen apart).

:data:`ENV_SCAN_PLAN` is coarser than the paper's 90-line scan so that a scan costs a few milliseconds: 30 lines
over −40° … −5°, the tilts whose rays meet level ground 1.2 … 11 m ahead of the 1 m high scanner, 100° at 1°.
:data:`NEAR_SCAN_PLAN` adds the tilts down to the mount's −75° (level ground from 0.45 m ahead of the rover's
centre, under its bumper), the plan of ``scan_policy="on_demand"``, whose stops must see the ground the rover
is about to enter.

The decision is :func:`~terrain_rl.mapping.map_cost_method`: the paper's thresholds with the step measured
after removing the local plane and a fixed roughness scale (minmax normalisation rescales each scan by its own
extremes, so the same rock would get a different cost in every scan). Any other
:class:`~terrain_rl.decision.CostMethod` (e.g. a fitted classifier's ``ClassifierCostMethod``) can be passed.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numba
import numpy as np

from ..costmap import CostMap
from ..decision import ThresholdBaseline
from ..errors import InputError
from ..mapping import ScanOutsideMapError, TerrainMap, map_cost_method
from ..rangeimage import RangeImage, Reason, ScanPlan
from ..rover import K10, RoverProfile
from ..sim.scan_batch import ScanBatch
from .channels import encode_channels, store_decision_kernel
from .world import World

ENV_SCAN_PLAN = ScanPlan(lines=30, tilt_start_deg=-40.0, tilt_end_deg=-5.0, fov_deg=100.0, resolution_deg=1.0)
NEAR_SCAN_PLAN = ScanPlan(lines=40, tilt_start_deg=-75.0, tilt_end_deg=-5.0, fov_deg=100.0, resolution_deg=1.0)


_scan_threads: int | None = None


def set_scan_threads(threads: int | None) -> None:
    """Threads each LIDAR batch of this process casts on (None: every core it may use). A process that shares
    the cores with others (a worker of the sharded env) sets 1."""
    global _scan_threads
    _scan_threads = threads
    scan_batch.cache_clear()


@functools.lru_cache(maxsize=8)
def scan_batch(plan: ScanPlan) -> ScanBatch:
    """The process's :class:`~terrain_rl.sim.scan_batch.ScanBatch` for a plan, shared by every env and episode
    (its rays are computed once)."""
    return ScanBatch(plan, threads=_scan_threads)


#: The cost methods an env config may name (besides the path of a saved cell model, or a method object).
COST_METHOD_NAMES = ("thresholds", "saliency")


def default_cost_method() -> ThresholdBaseline:
    return map_cost_method()


def check_cost_method(cost_method) -> None:
    """Refuse a ``cost_method`` an env config cannot use, before any world is built: None, a name of
    :data:`COST_METHOD_NAMES`, the path of a saved cell model (``.npz``), or an object with ``decide``."""
    if cost_method is None or hasattr(cost_method, "decide"):
        return
    if not isinstance(cost_method, (str, Path)):
        raise InputError(f"cost_method must be one of {', '.join(COST_METHOD_NAMES)}, the path of a saved cell "
                         f"model (.npz), or a cost method object, got {type(cost_method).__name__}")
    if str(cost_method) in COST_METHOD_NAMES:
        return
    path = Path(cost_method)
    if path.suffix != ".npz":
        raise InputError(f"cost_method {str(cost_method)!r} is neither a name ({', '.join(COST_METHOD_NAMES)}) nor "
                         "a saved cell model's .npz")
    if not path.is_file():
        raise InputError(f"cost_method: no model file at {path}; save a fitted cell classifier there with "
                         f"terrain_rl.classify.save_model, or name one of {', '.join(COST_METHOD_NAMES)}")


def resolve_cost_method(cost_method, rover: RoverProfile = K10):
    """The cost method object an env's ``cost_method`` names (see :func:`check_cost_method`): the world map's
    thresholds for this rover (None or "thresholds"), the shipped saliency cell classifier ("saliency"), or a
    saved cell model loaded (no pickle) and wrapped as a cost method for this rover. A classifier named so
    keeps the world map's step and slope limits lethal whatever it says (``ClassifierCostMethod(geometry=)``);
    a cost method object is used as it is."""
    check_cost_method(cost_method)
    if cost_method is None or str(cost_method) == "thresholds":
        return map_cost_method(rover)
    if hasattr(cost_method, "decide"):
        return cost_method
    from ..classify import ClassifierCostMethod, default_model, load_model

    if str(cost_method) == "saliency":
        return default_model(rover, geometry=map_cost_method(rover))
    return ClassifierCostMethod(load_model(cost_method), rover=rover, geometry=map_cost_method(rover))


def _window(grid, x: float, y: float, reach: float) -> tuple[slice, slice]:
    """The rows and columns of the cells within ``reach`` m (per axis) of (x, y)."""
    x0, y0 = grid.origin
    c0 = max(int(np.floor((x - reach - x0) / grid.resolution)), 0)
    c1 = min(int(np.floor((x + reach - x0) / grid.resolution)) + 1, grid.cols)
    r0 = max(int(np.floor((y - reach - y0) / grid.resolution)), 0)
    r1 = min(int(np.floor((y + reach - y0) / grid.resolution)) + 1, grid.rows)
    return slice(r0, max(r1, r0)), slice(c0, max(c1, c0))


@numba.njit(cache=True, nogil=True)
def corridor_undecided_kernel(passable, xs, ys, r0, r1, c0, c1, x, y, cos, sin, start, end, half_width):
    """The undecided cells (passable not finite) among rows r0:r1, cols c0:c1 whose centres (``xs`` of the
    columns, ``ys`` of the rows) lie ``start`` … ``end`` ahead of (x, y) along (cos, sin) and within
    ``half_width`` of that line. Called at every step of an on-demand env: one pass, no temporaries."""
    count = 0
    for r in range(r0, r1):
        dy = ys[r] - y
        for c in range(c0, c1):
            dx = xs[c] - x
            along = dx * cos + dy * sin
            if along < start or along > end or abs(-dx * sin + dy * cos) > half_width:
                continue
            if not math.isfinite(passable[r, c]):
                count += 1
    return count


class SensedMap:
    """The episode's world map built from scans, its ``cost`` and ``passable`` after the last stop, and their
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
        self.terrain_map: TerrainMap  # made by clear()
        self.cost = np.full(shape, np.nan, dtype=np.float32)
        self.passable = np.full(shape, np.nan, dtype=np.float32)
        self.visibility = np.zeros(shape, dtype=np.int8)
        self.scans = 0
        self._centres = self.grid.cell_centers()
        self.clear()

    def clear(self) -> None:
        self.terrain_map = TerrainMap(self.grid, self.world.profile)
        # the method's decision of every cell, kept between stops (TerrainMap.update_decision): none seen yet
        self._surface = (np.full(self.grid.shape, np.nan), np.full(self.grid.shape, np.nan),
                         np.zeros(self.grid.shape, np.bool_))
        self.cost[:] = np.nan
        self.passable[:] = np.nan
        self.visibility[:] = 0
        self.scans = 0
        encode_channels(self.cost_map(), self.channels)

    def scan(self, x: float, y: float, yaw: float, *, pose=None) -> int:
        """Take a scan at pose (x, y, yaw), from a level base frame there, and fuse it; returns the number of points
        it gave. ``pose``: the scanner's base frame instead (a :class:`~terrain_rl.rangeimage.Pose`, e.g. a chassis
        pitched and rolled by the ground under its wheels)."""
        image = scan_batch(self.plan).scan([self.world.terrain], [(x, y, yaw) if pose is None else pose], self.rng)
        return self.fuse_image(image[0])

    def fuse_image(self, image: RangeImage) -> int:
        """Fuse one stop's range image (with its world pose) and decide the map again; returns the number of
        points it gave. A stop counts even when it saw nothing."""
        self.scans += 1
        if not image.valid.any() and not (image.reasons == Reason.NO_ECHO).any():
            return 0
        try:
            result = self.terrain_map.integrate_image(image)
        except ScanOutsideMapError:  # it looked off the map: nothing seen, nothing to fuse
            return 0
        self._decide()
        return result.points

    def fuse_points(self, points: np.ndarray, origin, *, decide: bool = True) -> int:
        """Fuse world-frame points seen from ``origin`` (x, y, z), e.g. one scan line, and (with ``decide``)
        decide the map again; a stop counts once it is decided."""
        if len(points):
            self.terrain_map.integrate(points, origin)
        if decide:
            self.scans += 1
            self._decide()
        return int(len(points))

    def _decide(self) -> None:
        """Decide the map again where the last scans can have changed it: around the box of their rays, in two
        stages from the method's kept answers (``TerrainMap.update_decision``); everywhere for a method whose
        decision is not local. Either way every cell holds what deciding the whole map would give."""
        changed = self.terrain_map.take_changes()
        if changed is None:
            return
        if self.terrain_map.decision_reach(self.method) is None:
            rows, cols = slice(None), slice(None)
            layers, _ = self.terrain_map.decision_layers(self.method)
        else:
            (rows, cols), layers = self.terrain_map.update_decision(self.method, changed, self._surface)
        # float32 as a CostMap stores them, so planners reading cost_map() see exactly what the channels encode
        store_decision_kernel(np.ascontiguousarray(layers["passable"], dtype=np.float64),
                              np.ascontiguousarray(layers["cost"], dtype=np.float64),
                              np.ascontiguousarray(layers["visibility"], dtype=np.float64), self.passable[rows, cols],
                              self.cost[rows, cols], self.visibility[rows, cols], self.channels[:, rows, cols])

    def unknown_ahead(self, x: float, y: float, yaw: float, start: float, lookahead: float,
                      half_width: float) -> int:
        """Undecided cells (passable unknown) whose centres lie in the corridor from ``start`` to ``lookahead``
        m ahead of the pose and ``half_width`` either side of its centre line: the ground the rover's front
        would sweep next (with ``start`` at its bumper, all of it inside the scanner's view)."""
        g = self.grid
        reach = lookahead + half_width + g.resolution
        rows, cols = _window(g, x, y, reach)
        xs, ys = self._centres
        return int(corridor_undecided_kernel(self.passable, xs, ys, rows.start, rows.stop, cols.start, cols.stop,
                                             float(x), float(y), math.cos(yaw), math.sin(yaw), float(start),
                                             float(lookahead), float(half_width)))

    def cost_map(self) -> CostMap:
        """The fused map as a :class:`CostMap` of ``cost``, ``passable`` and ``visibility`` (NaN unknown), for
        planners."""
        return CostMap(self.grid, {"cost": self.cost, "passable": self.passable,
                                   "visibility": self.visibility.astype(np.float32)},
                       {"method": "sensed", "scans": self.scans})
