"""The world map: a 2.5-D grid built up scan by scan from per-cell sufficient statistics and the rays' paths.

:class:`TerrainMap` keeps, for every cell of a fixed world grid, the count, mean and co-moments of the surface
points that fell in it (Welford's update when points arrive, Chan's parallel form when maps merge), their
lowest and highest z, and the lowest height any sensor ray passed over it at. From these it gives a
:class:`~terrain_rl.costmap.CostMap` through the same feature layers and cost methods as a single scan's map
(:func:`~terrain_rl.features.layers.grid_features`), plus what only a map that knows its rays can tell:

* ``visibility``: 0 unseen (no ray came near), 1 swept (rays only passed over), 2 seen (points landed);
* ``upper_bound``: the surface of a swept cell lies below the lowest ray that passed over it, and a shadow
  that lies deeper below the ground next to it than any slope the rover climbs explains is a
  ``negative_obstacle`` (a ditch's far side seen past its near edge);
* overhangs: points more than ``max_obstacle_height`` above the cell's ground (a ceiling, a canopy) stay out
  of the surface, and points between the rover's clearance and its height count as ``overhead`` (entangle);
* ``depression`` and ``basin``: how far a seen cell lies below the ground beside it (the highest cells either side
  within ``DEPRESSION_REACH``) and below the level water poured on it would stand at before it spilled over the
  seen ground (however wide the crater, obstacles holding none); deeper than a step is lethal (below a basin's
  spill level, ``BASIN_DEPTH_FACTOR`` steps: a crater's rim stands above the ground around it).

Cost of a scan is O(its points and the cells its rays cross), never O(the points fused so far).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..costmap import CostMap
from ..decision import CostMethod, ThresholdBaseline
from ..errors import InputError
from ..features.grid import GridStats
from ..features.layers import grid_features
from ..grid import MAX_CELLS, WORLD_MAP_BYTES_PER_CELL, GridSpec, as_points, check_grid_size
from ..rangeimage import RangeImage, Reason, sensor_rays
from ..rover import K10, RoverProfile
from ._kernels import (
    basin_kernel,
    block_count,
    block_max_kernel,
    depression_kernel,
    extend_box_kernel,
    hidden_kernel,
    image_rays_kernel,
    integrate_kernel,
    merge_cells_kernel,
    negative_obstacle_kernel,
    pockets_kernel,
    reaches_kernel,
    stats_kernel,
    walk_kernel,
)

#: The LMS200's longest range in millimetre mode (m): where a no-echo beam is walked to.
LMS200_MAX_RANGE = 8.183
#: Extra room above the rover's height before a point counts as an overhang (m).
OVERHANG_MARGIN = 0.25
#: How far from a shadow (m) the ground that a negative obstacle is measured against may lie.
SHADOW_REACH = 1.0
#: How many cells behind a seen lethal cell an unseen cell counts as the hidden rest of that obstacle.
HIDDEN_BACK_CELLS = 1
#: How far either side (m) a seen cell's ``depression`` looks for the ground it lies below: bowls and trenches up
#: to twice as wide are found, however gentle their sides.
DEPRESSION_REACH = 1.0
#: How much deeper than ``max_step`` (as a multiple of it) a seen cell must lie below its ``basin``'s spill level
#: to be lethal: a crater's raised rim lifts the spill level above the undisturbed ground the truth measures its
#: depth from.
BASIN_DEPTH_FACTOR = 1.25
#: The per-cell arrays a map fuses into: what a copy, a window or a merge carries.
STATISTICS = ("count", "mean", "m2", "z_min", "z_max", "upper", "overhead", "overhang")
#: Cells either side of a cell whose statistics its feature layers read (``grid_features``: the 8-neighbours'
#: heights and planes).
FEATURE_REACH_CELLS = 1


def pocket_cells(rover: RoverProfile, resolution: float) -> int:
    """The largest pocket (:func:`fill_pockets`), in cells along rows and along columns, that is marked lethal
    with the obstacle around it: ground shut in by lethal cells and no longer than the rover is an obstacle's
    own top (a boulder's crown, a small crater's floor between steep walls), out of the rover's reach."""
    return max(1, int(math.floor(rover.length / resolution + 1e-9)))


def map_cost_method(rover: RoverProfile = K10) -> ThresholdBaseline:
    """The world map's default decision: the paper's thresholds with the plane-removed step test and a fixed
    roughness scale (a map fused over many scans must mean the same thing in every one of them), and the
    rover's steepest climb as the slope limit."""
    return ThresholdBaseline(continuity_threshold=rover.max_step, normalization="fixed", roughness_scale=2e-3,
                             min_points=3, step="plane", slope_threshold=rover.max_slope)


_RAYS_CACHE: dict = {}


def _scan_rays(image: RangeImage) -> tuple[np.ndarray, np.ndarray]:
    """``sensor_rays`` of an image's mount, beams and tilts, kept for the next image of the same plan (a rover
    scans with one plan over and over; the rays cost as much to build as the rest of a small scan's fusing)."""
    key = (image.mount, image.beam_angles.tobytes(), image.tilt_angles.tobytes())
    rays = _RAYS_CACHE.get(key)
    if rays is None:
        origins, directions = sensor_rays(image.mount, image.beam_angles, image.tilt_angles)
        rays = (np.ascontiguousarray(origins, dtype=np.float64), np.ascontiguousarray(directions, dtype=np.float64))
        if len(_RAYS_CACHE) >= 8:
            _RAYS_CACHE.pop(next(iter(_RAYS_CACHE)))
        _RAYS_CACHE[key] = rays
    return rays


class ScanOutsideMapError(InputError):
    """A scan none of whose points or rays reaches the map's window (a rover that looks off the map)."""


@dataclass(frozen=True)
class Integration:
    """What one :meth:`TerrainMap.integrate` call did."""

    points: int  #: points given
    fused: int  #: points added to the surface statistics
    dropped_nonfinite: int  #: rows with NaN/inf coordinates
    outside: int  #: finite points outside the map's window
    overhang: int  #: points kept out of the surface (above max_obstacle_height over the ground)
    rays: int  #: rays walked (echoes and no-echo beams)
    cell_visits: int  #: cells the walks crossed
    seconds: float


class TerrainMap:
    """A world-frame 2.5-D terrain map on a fixed grid, fused scan by scan (see the module docstring).

    Args:
        grid: the map's :class:`~terrain_rl.grid.GridSpec` (world frame).
        rover: the :class:`~terrain_rl.rover.RoverProfile` whose clearance, height, step and slope the
            overhang, entangle and shadow rules use.
        max_obstacle_height: m above a cell's ground beyond which points are overhangs, not surface; default
            the rover's height plus :data:`OVERHANG_MARGIN`.
        sensor_height: the sensor's height above the ground it stands on (m), if known: it bounds the ground
            of cells near the rover that only an overhang was seen in.
        max_range: m, how far a no-echo beam is walked (default the LMS200's 8.183 m).

    A cell's ground, for the overhang and entangle tests, is the lowest surface seen in it or its
    neighbours, raised by the steepest slope the rover climbs over the distance between them; so a point is
    judged against the ground known when it arrives, and at coarse cells on steep ground (a cell spanning more
    than ``max_obstacle_height`` of slope) no point is an overhang.
    """

    def __init__(self, grid: GridSpec, rover: RoverProfile = K10, *, max_obstacle_height: float | None = None,
                 sensor_height: float | None = None, max_range: float = LMS200_MAX_RANGE,
                 max_cells: int | None = MAX_CELLS):
        if not isinstance(grid, GridSpec):
            raise InputError(f"grid must be a GridSpec, got {type(grid).__name__}")
        check_grid_size(grid.shape, max_cells=max_cells, bytes_per_cell=WORLD_MAP_BYTES_PER_CELL, what="world map")
        if not isinstance(rover, RoverProfile):
            raise InputError(f"rover must be a RoverProfile, got {type(rover).__name__}")
        height = rover.height + OVERHANG_MARGIN if max_obstacle_height is None else max_obstacle_height
        for name, value in (("max_obstacle_height", height), ("max_range", max_range)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise InputError(f"{name} must be a positive number of metres, got {value!r}")
        if sensor_height is not None and (not math.isfinite(sensor_height) or sensor_height < 0):
            raise InputError(f"sensor_height must be a number of metres ≥ 0, or None, got {sensor_height!r}")
        self.grid = grid
        self.rover = rover
        self.max_obstacle_height = float(height)
        self.sensor_height = None if sensor_height is None else float(sensor_height)
        self.max_range = float(max_range)
        size = grid.size
        self.count = np.zeros(size, np.int64)
        self.mean = np.zeros((size, 3))  # x, y from the cell's lower-left corner; z absolute
        self.m2 = np.zeros((size, 6))  # co-moment sums xx, xy, xz, yy, yz, zz
        self.z_min = np.full(size, np.inf)
        self.z_max = np.full(size, -np.inf)
        self.upper = np.full(size, np.inf)
        self.overhead = np.zeros(size, np.int64)
        self.overhang = np.zeros(size, np.int64)
        self.scans = 0
        self._reset_scratch()
        self._changed: tuple[int, int, int, int] | None = None
        self._blocks: np.ndarray | None = None
        self._blocks_of: np.ndarray | None = None

    # ------------------------------------------------------------------------------------------ changes
    def _mark_changed(self, r0: int, r1: int, c0: int, c1: int) -> None:
        if r0 >= r1 or c0 >= c1:
            return
        if self._changed is not None:
            a0, a1, b0, b1 = self._changed
            r0, r1, c0, c1 = min(r0, a0), max(r1, a1), min(c0, b0), max(c1, b1)
        self._changed = (r0, r1, c0, c1)

    def _mark_all_changed(self) -> None:
        self._changed = (0, self.grid.rows, 0, self.grid.cols)

    def _mark_rays(self, *arrays: np.ndarray) -> None:
        """Mark the cells of the box that holds every finite row of ``arrays`` (points, ray ends, origins): a
        scan's points land, and its rays pass, only inside the box of their ends."""
        box = np.array([np.inf, -np.inf, np.inf, -np.inf])
        for rows in arrays:
            extend_box_kernel(rows, box)
        self._mark_box(box)

    def _mark_box(self, box: np.ndarray) -> None:
        """Mark the cells inside ``box`` (x min, x max, y min, y max; empty when x min > x max)."""
        if not box[0] <= box[1]:
            return
        g = self.grid
        c0, c1 = (math.floor((v - g.origin[0]) / g.resolution) for v in box[:2])
        r0, r1 = (math.floor((v - g.origin[1]) / g.resolution) for v in box[2:])
        self._mark_changed(min(max(r0, 0), g.rows), min(max(r1 + 1, 0), g.rows),
                           min(max(c0, 0), g.cols), min(max(c1 + 1, 0), g.cols))

    def take_changes(self) -> tuple[slice, slice] | None:
        """The (rows, cols) box of the cells whose statistics changed since the last call (None: none did), and
        forget it: a caller that keeps a decided map decides again only around it (:meth:`decision_layers`)."""
        changed, self._changed = self._changed, None
        if changed is None:
            return None
        r0, r1, c0, c1 = changed
        return slice(r0, r1), slice(c0, c1)

    def decision_reach(self, method: CostMethod | None = None) -> int | None:
        """Cells either side of a cell whose statistics its decision (:meth:`cost_map`) depends on, or None
        when it depends on the whole map (a method without ``reach_cells``, or one that rescales globally). The
        :meth:`basin` is the exception either way: a crater's spill level reads the whole map, and the windowed
        decisions flood it there."""
        decided = self._surface_reach(method)
        if decided is None:
            return None
        # a shadow's negative obstacle reads the decided ground within its radius, a depression the heights within
        # its reach, and a hidden obstacle the lethal cells next to it
        lethal = HIDDEN_BACK_CELLS + max(decided + self._shadow_radius(), self._depression_cells(), decided)
        # a pocket is judged on the lethal cells around it: its cells and its closing ring lie within its size
        return lethal + pocket_cells(self.rover, self.grid.resolution)

    def _surface_reach(self, method: CostMethod | None) -> int | None:
        """Cells either side of a cell whose statistics the first stage (:meth:`_surface_decision`) reads: the
        features' (``FEATURE_REACH_CELLS``) around the method's own; None for a method that decides on the whole
        map (no ``reach_cells``, or one that rescales globally)."""
        method = map_cost_method(self.rover) if method is None else method
        reach = getattr(method, "reach_cells", None)
        own = reach() if callable(reach) else None
        return None if own is None else FEATURE_REACH_CELLS + int(own)

    def _upper_bound(self) -> np.ndarray:
        """The rays' upper bound on each cell's surface, grid-shaped, NaN where no ray passed."""
        return np.where(np.isfinite(self.upper), self.upper, np.nan).reshape(self.grid.shape)

    def _shadow_radius(self) -> int:
        return max(1, min(4, int(math.ceil(SHADOW_REACH / self.grid.resolution))))

    def _depression_cells(self) -> int:
        return max(1, int(round(DEPRESSION_REACH / self.grid.resolution)))

    def _reset_scratch(self) -> None:
        size = self.grid.size
        self._stamp = np.zeros(size, np.int64)
        self._scan_low = np.zeros(size)
        self._ground_stamp = np.zeros(size, np.int64)
        self._ground = np.zeros(size)
        self._scan_id = 0

    # ------------------------------------------------------------------------------------------ fusion
    def integrate(self, points, origin, *, misses=None) -> Integration:
        """Fuse one scan (or one scan line): world-frame ``points`` with the sensor ``origin``.

        Args:
            points: (N, 3) x, y, z in metres, world frame. NaN/inf rows are dropped and counted.
            origin: the sensor's (x, y, z) for the whole scan, or (N, 3), one per point (per line).
            misses: optional (M, 3) far ends of the beams that gave no echo (e.g. origin + max range ×
                direction); they are walked as rays that passed over every cell and ended on none.

        Nothing is changed unless the whole call is valid: a missing or NaN origin, or a scan none of whose
        points and rays reaches the map's window, raises :class:`InputError` and leaves the map as it was.
        """
        start = time.perf_counter()
        array = np.ascontiguousarray(as_points(points))
        origins, point_line = self._origins(origin, len(array), "points")
        far = np.empty((0, 3)) if misses is None else np.ascontiguousarray(as_points(misses, "misses"))
        if len(far) and len(origins) != 1:
            raise InputError("misses share the scan's one origin: pass origin as (x, y, z), or integrate the "
                             "no-echo beams of each line with that line's origin")
        far_line = np.zeros(len(far), np.int64)
        return self._fuse(array, point_line, far, far_line, origins, start)

    def integrate_image(self, image: RangeImage) -> Integration:
        """Fuse a range image with its world pose: its echoes as points, its no-echo beams walked to
        ``max_range``, each ray from its own line's origin. Raises :class:`InputError` for an image without a
        pose."""
        start = time.perf_counter()
        if not isinstance(image, RangeImage):
            raise InputError(f"integrate_image needs a RangeImage, got {type(image).__name__}")
        if image.pose is None:
            raise InputError("this range image has no pose, so where its rays lie in the world is unknown; "
                             "set RangeImage.pose from localisation (simulated scans carry one)")
        origins, directions = _scan_rays(image)
        pose = image.pose
        points, point_line, far, far_line, origins = image_rays_kernel(
            np.ascontiguousarray(image.ranges, dtype=np.float64), np.ascontiguousarray(image.valid),
            np.ascontiguousarray(image.reasons == Reason.NO_ECHO), origins, directions,
            np.ascontiguousarray(pose.rotation), np.asarray(pose.position, dtype=np.float64), self.max_range)
        return self._fuse(points, point_line, far, far_line, origins, start)

    def integrate_survey(self, points) -> Integration:
        """Fuse world-frame points that have no sensor origin to walk rays from (an airborne or static survey,
        a tile of one): every return is surface, so there is no overhang or entangle test (those judge a point
        against the ground its scan saw first, which depends on the order of tiles) and no ray walk (cells with
        points are seen, the rest unseen). The statistics are then exactly those of ``bin_points`` over all the
        points fused, in any order and split into any tiles."""
        start = time.perf_counter()
        array = np.ascontiguousarray(as_points(points))
        if not len(array):
            raise InputError("the survey tile is empty: integrate_survey needs at least one point")
        # no origin and no height bands: every point is surface
        fused, dropped, outside, above = self._fold(array, np.zeros((1, 3)), np.zeros(len(array), np.int64),
                                                    clearance=math.inf, height=math.inf,
                                                    max_obstacle_height=math.inf, sensor_height=math.nan)
        if dropped == len(array):
            raise InputError(f"all {len(array)} points have NaN or infinite coordinates: there is nothing to "
                             "integrate")
        self._mark_rays(array)
        self.scans += 1
        return Integration(points=len(array), fused=int(fused), dropped_nonfinite=int(dropped),
                           outside=int(outside), overhang=int(above), rays=0, cell_visits=0,
                           seconds=time.perf_counter() - start)

    def _fold(self, points, origins, point_line, *, clearance, height, max_obstacle_height, sensor_height):
        """One call of the fusion kernel as a new scan: (fused, dropped, outside, overhangs)."""
        g = self.grid
        self._scan_id += 1
        return integrate_kernel(
            points, origins, point_line, g.origin[0], g.origin[1], g.resolution, g.rows, g.cols, self.count,
            self.mean, self.m2, self.z_min, self.z_max, self.overhead, self.overhang, self._stamp,
            self._scan_low, self._ground_stamp, self._ground, self._scan_id, math.tan(self.rover.max_slope),
            clearance, height, max_obstacle_height, sensor_height)

    def _fuse(self, points, point_line, far, far_line, origins, start: float) -> Integration:
        """Check the whole scan, then fold its points into the statistics and walk its rays."""
        if not len(points) and not len(far):
            raise InputError("the scan is empty: integrate needs at least one point or no-echo beam")
        g = self.grid
        x0, x1, y0, y1 = g.extent
        box = np.array([np.inf, -np.inf, np.inf, -np.inf])
        finite, reaches = reaches_kernel(points, point_line, far, far_line, origins, x0, x1, y0, y1, box)
        if len(points) and not finite and not len(far):
            raise InputError(f"all {len(points)} points have NaN or infinite coordinates: there is nothing to "
                             "integrate")
        if not reaches:
            raise ScanOutsideMapError(f"the scan lies outside the map's window x {x0:g} … {x1:g}, y {y0:g} … {y1:g}: "
                             f"none of its {finite} finite points or its rays reaches it; recentre the map on "
                             "the rover (TerrainMap.recentre) or build it on a grid that covers the scan")
        fused, dropped, outside, above = self._fold(
            points, origins, point_line, clearance=self.rover.clearance, height=self.rover.height,
            max_obstacle_height=self.max_obstacle_height,
            sensor_height=np.nan if self.sensor_height is None else self.sensor_height)
        self._mark_box(box)
        blocks = self._upper_blocks()
        visits = walk_kernel(origins, point_line, points, np.ones(len(points), np.bool_), g.origin[0],
                             g.origin[1], g.resolution, g.rows, g.cols, self.upper, blocks)
        if len(far):
            visits += walk_kernel(origins, far_line, far, np.zeros(len(far), np.bool_), g.origin[0], g.origin[1],
                                  g.resolution, g.rows, g.cols, self.upper, blocks)
        self.scans += 1
        return Integration(points=len(points), fused=int(fused), dropped_nonfinite=int(dropped),
                           outside=int(outside), overhang=int(above), rays=int(finite) + len(far),
                           cell_visits=int(visits), seconds=time.perf_counter() - start)

    def _upper_blocks(self) -> np.ndarray:
        """The highest upper bound of each block of cells, which lets the walk jump over blocks a ray cannot
        lower. The walk only lowers bounds and keeps the blocks it lowered exact; anything else that replaces
        ``upper`` (a copy, a move, a load) makes a new array, a merge lowers it in place and drops the blocks,
        and they are computed afresh."""
        if self._blocks_of is not self.upper:
            g = self.grid
            blocks = np.empty(block_count(g.rows, g.cols))
            block_max_kernel(self.upper, g.rows, g.cols, blocks)
            self._blocks, self._blocks_of = blocks, self.upper
        return self._blocks

    def _origins(self, origin, n: int, what: str) -> tuple[np.ndarray, np.ndarray]:
        """(origins, the origin row of each of the n rays): one row for a single origin, n for one per ray."""
        if origin is None:
            raise InputError(f"integrate needs the sensor origin of the {what} (x, y, z in metres, world "
                             "frame): the map walks each ray from it, and cannot tell what was seen without it")
        try:
            array = np.asarray(origin, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"origin must be (x, y, z) in metres, or one such row per point; got {origin!r}") \
                from None
        if array.shape == (3,):
            array, line = array[None, :], np.zeros(n, np.int64)
        elif array.shape == (n, 3):
            line = np.arange(n, dtype=np.int64)
        else:
            raise InputError(f"origin must be (x, y, z), or (N, 3) with one row per point (N = {n}); got shape "
                             f"{array.shape}")
        if not np.isfinite(array).all():
            raise InputError("the sensor origin has NaN or infinite coordinates; pass the pose the scan was "
                             "taken from")
        return np.ascontiguousarray(array), line

    # ------------------------------------------------------------------------------------------ merging
    def merge(self, other: TerrainMap) -> TerrainMap:
        """Fold another map of the same grid into this one (Chan's parallel update): the result is the map
        of both maps' points and rays, whatever the order. Returns self."""
        if not isinstance(other, TerrainMap):
            raise InputError(f"merge needs a TerrainMap, got {type(other).__name__}")
        if other is self:
            raise InputError("a map merged with itself would count each of its points twice, and read that as twice "
                             "the certainty; merge maps of other scans (a copy of this one is the same data)")
        if other.grid != self.grid:
            raise InputError(f"cannot merge maps on different grids: {self.grid} and {other.grid}; build the "
                             "maps on one shared GridSpec (same origin, resolution and shape)")
        self._fold_cells(other, 0, 0)
        return self

    def _fold_cells(self, other: TerrainMap, r0: int, c0: int) -> None:
        """Fold ``other`` (its statistics and its scans) into this map, its cell (0, 0) being this map's (r0, c0)
        (its window inside this one's, on the same lattice)."""
        rows, cols = other.grid.shape
        merge_cells_kernel(self.count, self.mean, self.m2, self.z_min, self.z_max, self.upper, self.overhead,
                           self.overhang, self.grid.cols, other.count, other.mean, other.m2, other.z_min,
                           other.z_max, other.upper, other.overhead, other.overhang, rows, cols, r0, c0)
        self._blocks = self._blocks_of = None  # upper was lowered in place: the walk's block bounds are stale
        self.scans += other.scans
        self._mark_all_changed()

    def copy(self) -> TerrainMap:
        out = TerrainMap(self.grid, self.rover, max_obstacle_height=self.max_obstacle_height,
                         sensor_height=self.sensor_height, max_range=self.max_range, max_cells=None)
        for name in STATISTICS:
            setattr(out, name, getattr(self, name).copy())
        out.scans = self.scans
        out._changed = self._changed
        return out

    # ------------------------------------------------------------------------------------------ windows
    def recentre(self, x: float, y: float) -> TerrainMap:
        """Move the window by whole cells so that (x, y) is at its centre, keeping the cells still inside it
        (their statistics stay exact: x-y are kept relative to each cell's corner). Returns self."""
        if not (isinstance(x, (int, float, np.floating)) and isinstance(y, (int, float, np.floating))
                and math.isfinite(x) and math.isfinite(y)):
            raise InputError(f"recentre needs a finite (x, y) in metres, got ({x!r}, {y!r})")
        g = self.grid
        x0, x1, y0, y1 = g.extent
        shift_c = int(math.floor((x - (x0 + x1) / 2.0) / g.resolution + 0.5))
        shift_r = int(math.floor((y - (y0 + y1) / 2.0) / g.resolution + 0.5))
        if shift_c == 0 and shift_r == 0:
            return self
        new_grid = GridSpec(origin=(g.origin[0] + shift_c * g.resolution, g.origin[1] + shift_r * g.resolution),
                            resolution=g.resolution, shape=g.shape)
        self._move_to(new_grid, shift_r, shift_c)
        return self

    def window(self, grid: GridSpec) -> TerrainMap:
        """A copy of this map on another window of the same lattice (same resolution, origins a whole number
        of cells apart): the cells the two windows share keep their statistics exactly, the rest start empty.
        Tile maps are built on their own small windows and joined with :func:`merge_windows`."""
        shift_r, shift_c = lattice_offset(self.grid, grid)
        # a shallow twin: _move_to lays fresh arrays and only reads the ones it replaces, so this map's are
        # read once, not copied first
        out = object.__new__(TerrainMap)
        out.__dict__.update(self.__dict__)
        out._move_to(grid, shift_r, shift_c)
        return out

    def _move_to(self, new_grid: GridSpec, shift_r: int, shift_c: int) -> None:
        """Re-lay the statistics on ``new_grid``, whose cell (0, 0) is this grid's cell (shift_r, shift_c)."""
        fills = {"count": 0, "mean": 0.0, "m2": 0.0, "z_min": np.inf, "z_max": -np.inf, "upper": np.inf,
                 "overhead": 0, "overhang": 0}
        rows, cols = self.grid.shape
        new_rows, new_cols = new_grid.shape
        src_r = slice(min(max(shift_r, 0), rows), max(min(rows, new_rows + shift_r), 0))
        src_c = slice(min(max(shift_c, 0), cols), max(min(cols, new_cols + shift_c), 0))
        dst_r = slice(src_r.start - shift_r, src_r.stop - shift_r)
        dst_c = slice(src_c.start - shift_c, src_c.stop - shift_c)
        for name, fill in fills.items():
            old = getattr(self, name)
            grid_shaped = old.reshape((rows, cols) + old.shape[1:])
            new = np.full((new_rows, new_cols) + old.shape[1:], fill, dtype=old.dtype)
            if src_r.start < src_r.stop and src_c.start < src_c.stop:
                new[dst_r, dst_c] = grid_shaped[src_r, src_c]
            setattr(self, name, new.reshape((new_grid.size,) + old.shape[1:]))
        self.grid = new_grid
        self._reset_scratch()
        self._mark_all_changed()

    # A map travels between processes (Dask workers) without its per-scan scratch arrays, half its memory.
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for name in ("_stamp", "_scan_low", "_ground_stamp", "_ground", "_scan_id", "_blocks", "_blocks_of"):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._reset_scratch()
        self.__dict__.setdefault("_changed", None)
        self._blocks = self._blocks_of = None

    # ------------------------------------------------------------------------------------------ output
    def stats(self) -> GridStats:
        """The fused surface statistics as :class:`~terrain_rl.features.grid.GridStats`, what ``bin_points``
        would give for all the surface points fused so far."""
        g = self.grid
        rows, cols = g.shape
        mean, covariance = np.empty((g.size, 3)), np.empty((g.size, 6))
        z_min, z_max = np.empty(g.size), np.empty(g.size)
        stats_kernel(self.count, self.mean, self.m2, self.z_min, self.z_max, float(g.origin[0]), float(g.origin[1]),
                     float(g.resolution), cols, mean, covariance, z_min, z_max)
        used = int(self.count.sum())
        return GridStats(grid=g, count=self.count.reshape(rows, cols), mean=mean.reshape(rows, cols, 3),
                         z_min=z_min.reshape(rows, cols), z_max=z_max.reshape(rows, cols),
                         covariance=covariance.reshape(rows, cols, 6), points_used=used,
                         points_dropped_nonfinite=0, points_outside=0)

    def visibility(self) -> np.ndarray:
        """(rows, cols) 0 unseen, 1 swept (rays only passed over), 2 seen (surface points landed)."""
        seen = self.count > 0
        swept = np.isfinite(self.upper)
        return np.where(seen, 2, np.where(swept, 1, 0)).reshape(self.grid.shape).astype(np.int8)

    def basin(self, passable: np.ndarray) -> np.ndarray:
        """(rows, cols) how far each seen cell's mean height lies below its spill level, NaN where not seen: the
        level water poured on it would stand at before it ran off over the map's surface to the map's edge or
        into ground no ray has reached. That surface is each seen cell's mean height and each swept cell's upper
        bound (its ground lies below the rays, and a crater's near wall, in the shadow of its rim, is swept, not
        seen); a cell no ray reached is an outlet, so a crater not yet seen all round holds no water. The
        depression rule looks for the ground within ``DEPRESSION_REACH``; this one finds the floor of a crater of
        any width, against the lowest point of the rim around it.

        ``passable``: the cost method's call on every cell (the decision's first stage, 0 lethal). A lethal cell
        is an obstacle, not ground: it holds no water, standing at the lowest known ground beside it (a closed
        room's walls or a ring of rocks hold none, a crater inside the room still does), one inside a boulder at
        the lowest of the obstacles beside it, ring by ring inward (a boulder on a crater's floor is no way out),
        and its depth is 0 (it is lethal already); a pit is ground lower than the ground around it."""
        passable = np.asarray(passable)
        if passable.shape != self.grid.shape:
            raise InputError(f"basin needs the first stage's passable layer on the map's grid, shape "
                             f"{self.grid.shape}; got an array of shape {passable.shape}")
        depth = np.empty(self.grid.shape)
        obstacle = np.ascontiguousarray(passable.reshape(-1) == 0)
        basin_kernel(self.count, self.mean, self.upper, obstacle, self.grid.rows, self.grid.cols, depth)
        return depth

    def cost_map(self, method: CostMethod | None = None) -> CostMap:
        """The map as a :class:`~terrain_rl.costmap.CostMap`: the feature layers of the fused statistics, the
        cost method's decision on them (default :func:`map_cost_method`), and the map's own layers. Cells
        that are not seen are unknown, except a ``negative_obstacle`` shadow (lethal); a cell with
        ``overhead`` points is lethal whatever the method says."""
        layers, metadata = self.decision_layers(method)
        return CostMap(self.grid, layers, metadata)

    def decision_layers(self, method: CostMethod | None = None, *, rows: slice | None = None,
                        cols: slice | None = None) -> tuple[dict[str, np.ndarray], dict]:
        """The layers (float64 grids) and metadata of :meth:`cost_map`, without building the
        :class:`~terrain_rl.costmap.CostMap`: for a caller that decides again after every scan and reads a few
        layers (the envs), the map's float32 copies and their checks would cost as much as the decision.

        With ``rows`` and ``cols`` (slices of the grid), the layers of just that box, equal to the whole map's
        there: the box is decided on a copy of the statistics around it, :meth:`decision_reach` cells wider
        (the metadata then describe the box's statistics), all but its :meth:`basin`, which depends on ground
        however far away and is flooded over the whole map from the whole map's first stage; a caller that
        decides again after every scan keeps that stage between calls (:meth:`update_decision`), where a box
        around a scan's changes costs what the box costs plus one flood. Needs a method whose decision is local
        (``decision_reach`` not None)."""
        if rows is not None or cols is not None:
            return self._window_decision(method, rows, cols)
        return self._decision(method)

    def _window_decision(self, method, rows, cols) -> tuple[dict[str, np.ndarray], dict]:
        reach = self.decision_reach(method)
        if reach is None:
            raise InputError("this cost method decides each cell on the whole map (e.g. minmax or rank "
                             "normalisation), so a window of it cannot be decided alone; decide the whole map")
        g = self.grid
        r0, r1 = _box_side(rows, g.rows, "rows")
        c0, c1 = _box_side(cols, g.cols, "cols")
        box = (slice(r0, r1), slice(c0, c1))
        window = _grow(box, reach, g.shape)
        basin = self.basin(self._surface_decision(method)[2]["passable"])  # the whole map's first stage
        layers, metadata = self._cut(*_bounds(window))._decision(method, basin[window])
        inner = _inside(box, window)
        return {name: layer[inner] for name, layer in layers.items()}, metadata

    def _cut(self, r0: int, r1: int, c0: int, c1: int) -> TerrainMap:
        """A map of the cells rows r0:r1, cols c0:c1 of this one (their statistics copied), to decide."""
        g = self.grid
        sub = GridSpec(origin=(g.origin[0] + c0 * g.resolution, g.origin[1] + r0 * g.resolution),
                       resolution=g.resolution, shape=(r1 - r0, c1 - c0))
        # a shallow twin with the box's statistics: the decision reads nothing else, so the constructor's checks
        # and its dozen fresh arrays (the fusion's scratch among them) are not needed
        out = object.__new__(TerrainMap)
        out.__dict__.update(self.__dict__)
        out.grid = sub
        out._stamp = out._scan_low = out._ground_stamp = out._ground = None  # a twin for deciding, never fusing
        out._changed = None
        out._blocks = out._blocks_of = None
        rows, cols = g.shape
        for name in STATISTICS:
            array = getattr(self, name)
            box = array.reshape((rows, cols) + array.shape[1:])[r0:r1, c0:c1]
            setattr(out, name, np.ascontiguousarray(box).reshape((sub.size,) + array.shape[1:]))
        out.scans = self.scans
        return out

    def _decision(self, method, basin: np.ndarray | None = None) -> tuple[dict[str, np.ndarray], dict]:
        """The whole pipeline on this map's cells; ``basin``: their :meth:`basin` depths on the map this one was
        cut from (a basin's spill level depends on ground however far away), default this map's own."""
        start = time.perf_counter()
        method = map_cost_method(self.rover) if method is None else method
        stats, features, decision = self._surface_decision(method)
        hazards = self._map_hazards(features["elevation"], features["upper_bound"], features["visibility"],
                                    features["overhead"], stats.count, decision["passable"], decision["cost"],
                                    self.basin(decision["passable"]) if basin is None else basin)
        layers = {**features, **decision, **hazards}
        metadata = {"method": method.describe(), "source": "terrain map", "scans": self.scans,
                    "points_used": stats.points_used, "seconds": time.perf_counter() - start,
                    "max_obstacle_height": self.max_obstacle_height}
        return layers, metadata

    def _surface_decision(self, method) -> tuple[GridStats, dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The decision's first stage: the statistics, the feature layers and the cost method's decision on them
        (``passable`` and ``cost`` NaN where unseen), each cell read from the cells within
        ``FEATURE_REACH_CELLS`` + the method's own reach."""
        method = map_cost_method(self.rover) if method is None else method
        if not hasattr(method, "decide"):
            raise InputError(f"method must be a cost method with a decide(features) method, got "
                             f"{type(method).__name__}")
        stats = self.stats()
        features = grid_features(stats, min_points=getattr(method, "min_points", 3), fill=False)
        shape = self.grid.shape
        features["elevation_std"] = np.sqrt(np.clip(stats.covariance[..., 5], 0.0, None))
        features["max_height"] = stats.z_max
        features["upper_bound"] = self._upper_bound()
        visibility = self.visibility()
        features["visibility"] = visibility.astype(np.float64)
        features["overhead"] = self.overhead.reshape(shape).astype(np.float64)
        features["overhang"] = self.overhang.reshape(shape).astype(np.float64)
        decision = dict(method.decide(features))
        passable = np.array(decision["passable"], dtype=np.float64)
        cost = np.array(decision["cost"], dtype=np.float64)
        seen = visibility == 2
        passable[~seen] = np.nan
        cost[~seen] = np.nan
        decision.update(passable=passable, cost=cost)
        return stats, features, decision

    def _hazard_reach(self) -> int:
        """Cells either side of a cell whose first-stage layers its second stage (:meth:`_map_hazards`) reads."""
        return HIDDEN_BACK_CELLS + max(self._shadow_radius(), self._depression_cells()) + \
            pocket_cells(self.rover, self.grid.resolution)

    def _map_hazards(self, elevation, upper_bound, visibility, overhead, count, passable,
                     cost, basin) -> dict[str, np.ndarray]:
        """The decision's second stage, the map's own hazards on top of the method's: overhead points, shadows
        deeper than a step, depressions and basins, an obstacle's hidden far side and pockets, marked lethal in
        ``passable`` and ``cost`` (changed in place); returns their layers. Reads the first stage's layers within
        :meth:`_hazard_reach` cells, and ``basin`` (:meth:`basin` of the whole map, on these cells)."""
        shape = passable.shape
        seen = visibility == 2
        entangled = seen & (overhead > 0)
        # the shadow's ground is what the rover could drive on: cells the decision left passable
        ground = np.where(passable == 1, elevation, np.nan)
        negative = np.zeros(shape)
        negative_obstacle_kernel(count, np.ascontiguousarray(ground), np.ascontiguousarray(upper_bound),
                                 self.grid.resolution, math.tan(self.rover.max_slope), self.rover.max_step,
                                 self._shadow_radius(), negative)
        depression = np.empty(shape)
        depression_kernel(np.ascontiguousarray(elevation), self._depression_cells(), depression)
        deep = seen & ((depression > self.rover.max_step) | (basin > BASIN_DEPTH_FACTOR * self.rover.max_step))
        lethal = entangled | (negative == 1) | deep
        passable[lethal] = 0.0
        cost[lethal] = 1.0
        # the unseen cells right behind a seen obstacle are most likely the rest of it (a rock's far side): lethal,
        # not unknown, so that a plan does not thread the gap between an obstacle and its own shadow
        hidden = np.empty(shape, np.bool_)
        hidden_kernel(np.ascontiguousarray(seen), np.ascontiguousarray(passable == 0), HIDDEN_BACK_CELLS, hidden)
        passable[hidden] = 0.0
        cost[hidden] = 1.0
        # an obstacle's top stands above its flanks (or a floor below its walls) by half its height at least: a
        # pocket level with its ring is ground that false alarms shut in, and stays as it was
        pocket = fill_pockets(passable == 0, pocket_cells(self.rover, self.grid.resolution), elevation,
                              self.rover.max_step / 2.0)
        passable[pocket] = 0.0
        cost[pocket] = 1.0
        return {"negative_obstacle": negative, "depression": depression, "basin": basin,
                "hidden_obstacle": hidden.astype(np.float64), "pocket": pocket.astype(np.float64)}

    def update_decision(self, method, changed: tuple[slice, slice],
                        surface: tuple[np.ndarray, np.ndarray, np.ndarray]
                        ) -> tuple[tuple[slice, slice], dict[str, np.ndarray]]:
        """Decide again after a change to the cells ``changed`` (:meth:`take_changes`), for a caller that keeps
        the decided map: ``surface`` is the caller's (passable, cost) of the first stage over the whole grid
        (float64, NaN until decided; from :meth:`_surface_decision` or earlier calls) and the cells the last
        decision found lethal basins (bool; :meth:`basin`), all brought up to date here. Returns the box of
        cells whose decision may have changed and its ``passable``, ``cost`` and ``visibility``, equal to that
        box of :meth:`decision_layers` of the whole map.

        Why two stages: the method's decision on the features (the costly part) reads a cell's next neighbour,
        the map's own hazards read the decided cells up to :meth:`_hazard_reach` away. Deciding a window of the
        whole pipeline needs a margin of the sum of both reaches on each side of the box; keeping the first
        stage's answers, it is decided on the box with its own small margin, and the second stage on the larger
        box from the kept answers. A basin's spill level is the exception: it depends on ground however far
        away, so it is flooded over the whole map, and the box grows to take in every cell whose basin changed
        its call. Needs a method whose decision is local (``decision_reach`` not None)."""
        method = map_cost_method(self.rover) if method is None else method
        decided = self._surface_reach(method)
        if decided is None:
            raise InputError("this cost method decides each cell on the whole map (e.g. minmax or rank "
                             "normalisation), so it cannot be decided again around a change; decide the whole map")
        g = self.grid
        first = _grow(changed, decided, g.shape)
        window = _grow(first, decided, g.shape)
        _, _, decision = self._cut(*_bounds(window))._surface_decision(method)
        inner = _inside(first, window)
        for kept, name in zip(surface[:2], ("passable", "cost"), strict=True):
            kept[first] = decision[name][inner]
        hazard = self._hazard_reach()
        second = _grow(first, hazard, g.shape)
        basin = self.basin(surface[0])
        lethal_basin = basin > BASIN_DEPTH_FACTOR * self.rover.max_step
        rows, cols = np.nonzero(lethal_basin != surface[2])
        if rows.size:  # a crater closed (or opened) far from the scan: its cells and what their call reaches
            called = _grow((slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1)), hazard, g.shape)
            second = _union(second, called)
        surface[2][:] = lethal_basin
        window = _grow(second, hazard, g.shape)
        sub = self._cut(*_bounds(window))
        stats = sub.stats()
        shape = stats.count.shape
        visibility = sub.visibility()
        passable, cost = surface[0][window].copy(), surface[1][window].copy()
        sub._map_hazards(np.ascontiguousarray(stats.mean[..., 2]), sub._upper_bound(), visibility,
                         sub.overhead.reshape(shape), stats.count, passable, cost, basin[window])
        inner = _inside(second, window)
        return second, {"passable": passable[inner], "cost": cost[inner], "visibility": visibility[inner]}


def _grow(box: tuple[slice, slice], cells: int, shape: tuple[int, int]) -> tuple[slice, slice]:
    """The (rows, cols) box grown by ``cells`` on every side, clipped to a grid of ``shape``."""
    rows, cols = box
    return (slice(max(rows.start - cells, 0), min(rows.stop + cells, shape[0])),
            slice(max(cols.start - cells, 0), min(cols.stop + cells, shape[1])))


def _union(a: tuple[slice, slice], b: tuple[slice, slice]) -> tuple[slice, slice]:
    """The smallest (rows, cols) box that holds both boxes."""
    return tuple(slice(min(x.start, y.start), max(x.stop, y.stop)) for x, y in zip(a, b, strict=True))


def _bounds(box: tuple[slice, slice]) -> tuple[int, int, int, int]:
    return box[0].start, box[0].stop, box[1].start, box[1].stop


def _inside(box: tuple[slice, slice], window: tuple[slice, slice]) -> tuple[slice, slice]:
    """``box`` as slices of an array that holds ``window``."""
    return (slice(box[0].start - window[0].start, box[0].stop - window[0].start),
            slice(box[1].start - window[1].start, box[1].stop - window[1].start))


def fill_pockets(lethal: np.ndarray, size: int, elevation: np.ndarray | None = None,
                 rise: float = 0.0) -> np.ndarray:
    """The cells of the pockets of ``lethal``: each 4-connected group of other cells (passable or unknown) that
    lethal cells shut in on every side, that does not reach the edge of the array, whose extent is at most
    ``size`` cells in rows and in columns, and (given ``elevation``) whose median height differs from that of the
    cells around it by more than ``rise`` (a group with no known height, or no known ring, is a pocket).

    A rover crosses no lethal cell, so it cannot get into a pocket; one shorter than the rover cannot even hold
    it. A small group that stands above the lethal ring around it is a boulder's crown between its steep flanks,
    one below it a small crater's floor between its walls: the obstacle's own ground, lethal in fact, and its
    marking changes no plan. A group that touches the edge may open onto ground beyond it, so it is never a
    pocket; 4-connected, because a rover cannot pass between two lethal cells that meet at a corner. The result
    depends only on the cells within ``size`` of each cell, so a window of a map grown by ``size`` gives the same
    pockets as the whole map."""
    lethal = np.ascontiguousarray(lethal, dtype=np.bool_)
    pocket = np.empty(lethal.shape, np.bool_)
    heights = np.zeros((1, 1)) if elevation is None else np.ascontiguousarray(elevation, dtype=np.float64)
    pockets_kernel(lethal, int(size), heights, elevation is not None, float(rise), pocket)
    return pocket


def _box_side(side, size: int, name: str) -> tuple[int, int]:
    """(start, stop) of a window's ``rows`` or ``cols`` (a slice of the grid, step 1, None for all of it)."""
    if side is None:
        return 0, size
    if not isinstance(side, slice):
        raise InputError(f"{name} must be a slice of the grid's {name} (e.g. {name}=slice(10, 40)), got {side!r}")
    start, stop, step = side.indices(size)
    if step != 1:
        raise InputError(f"{name} must be a slice of step 1 (a box of cells), got {side!r}")
    if stop <= start:
        raise InputError(f"{name} {side!r} holds none of the grid's {size} {name}: the box would be empty")
    return start, stop


def lattice_offset(grid: GridSpec, other: GridSpec) -> tuple[int, int]:
    """(rows, cols) from ``grid``'s cell (0, 0) to ``other``'s, for two windows of one lattice; raises
    :class:`InputError` when their resolutions differ or their origins are not a whole number of cells apart."""
    if not isinstance(other, GridSpec):
        raise InputError(f"a window is a GridSpec, got {type(other).__name__}")
    res = grid.resolution
    if other.resolution != res:
        raise InputError(f"the windows have different resolutions ({res:g} m and {other.resolution:g} m): maps "
                         "join only on one lattice; build every tile's map with the same resolution")
    offsets = [(o - g) / res for o, g in zip(other.origin, grid.origin, strict=True)]
    whole = [round(v) for v in offsets]
    if any(abs(v - w) > 1e-6 for v, w in zip(offsets, whole, strict=True)):
        raise InputError(f"the windows' origins {grid.origin} and {other.origin} are not a whole number of "
                         f"{res:g} m cells apart: build every tile's window on the shared grid's cells")
    return int(whole[1]), int(whole[0])


def merge_windows(a: TerrainMap, b: TerrainMap) -> TerrainMap:
    """A new map on the smallest window of the lattice that holds both maps' windows, holding both maps'
    statistics (:meth:`TerrainMap.merge`); the inputs are left as they were. Associative and commutative up to
    floating-point rounding, so tile maps reduce in any order or tree."""
    for m in (a, b):
        if not isinstance(m, TerrainMap):
            raise InputError(f"merge_windows needs two TerrainMaps, got {type(m).__name__}")
    dr, dc = lattice_offset(a.grid, b.grid)
    ar, ac = a.grid.shape
    br, bc = b.grid.shape
    r0, c0 = min(0, dr), min(0, dc)
    r1, c1 = max(ar, dr + br), max(ac, dc + bc)
    res = a.grid.resolution
    union = GridSpec(origin=(a.grid.origin[0] + c0 * res, a.grid.origin[1] + r0 * res), resolution=res,
                     shape=(r1 - r0, c1 - c0))
    out = a.window(union) if union != a.grid else a.copy()
    out._fold_cells(b, dr - r0, dc - c0)
    return out
