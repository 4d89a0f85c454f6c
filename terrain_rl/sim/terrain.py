"""The terrain type: a heightfield with its ground truth (classes, hazards, point labels) and its ray caster.

Frames and layout: world frame REP-103 (x east/forward, y north/left, z up), centred on the map, so the grid's
origin (lower-left corner of cell (0, 0)) is (−size/2, −size/2). Heights are sampled at cell centres, rows
follow y, columns x. The rover starts at ``Terrain.start`` = (0, 0, yaw 0) — the map centre, facing +x.

The heightfield is stored as MuJoCo stores it (float32 data in 0 … 1 times a scale, plus an offset) and
``Terrain.height`` holds exactly those values, so the ray caster, the MuJoCo scene and the ground truth all see
the same surface. Volumetric things are :class:`~terrain_rl.sim.primitives.Primitive` s. Terrains are made by
:func:`~terrain_rl.sim.presets.generate_terrain` and :func:`~terrain_rl.sim.presets.flat_terrain`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from ..classes import HazardKind, TerrainClass
from ..errors import InputError
from ..grid import GridSpec, as_points
from ..rover import K10, RoverProfile
from ._echo_kernel import EchoTables
from .primitives import Primitive
from .raycast import HeightfieldGeometry, RayCaster

#: Height (m) of the rover's highest part (the scanner's top); lower linear structures entangle it. The K10's
#: ``RoverProfile.height``, which the world map's overhang and entangle rules use too.
ROVER_HEIGHT = K10.height


@dataclass(eq=False)
class Terrain:
    """A generated terrain and its ground truth.

    Attributes:
        grid: the :class:`GridSpec` of the heightmap (rows follow y, cols x, origin = lower-left corner).
        height: (rows, cols) float64 surface height at cell centres, m (exactly the MuJoCo heightfield).
        classes: (rows, cols) int :class:`TerrainClass` of the top-most thing in each cell (primitives
            included: vegetation, wires, walls).
        surface_classes: (rows, cols) the class of the ground surface alone.
        primitives: the obstacle :class:`Primitive` s.
        reflectivity: (rows, cols) diffuse reflectivity of the surface, 0 … 1.
        start: (x, y, yaw) of the rover's start pose, world frame.
        preset, seed: how it was made.
        layers: the generator's components (``ground``: base + slopes + dunes, ``positive``: rocks and folds
            above the ground, ``negative``: craters and ditches below it, ``cliff``: cliff face mask).
    """

    grid: GridSpec
    height: np.ndarray
    classes: np.ndarray
    surface_classes: np.ndarray
    primitives: list
    reflectivity: np.ndarray
    heightfield: HeightfieldGeometry
    start: tuple = (0.0, 0.0, 0.0)
    preset: str = ""
    seed: int | None = None
    layers: dict = field(default_factory=dict)

    _caster: RayCaster | None = field(default=None, init=False, repr=False)
    _echo_tables: EchoTables | None = field(default=None, init=False, repr=False)

    @property
    def caster(self) -> RayCaster:
        """The exact ray caster of this terrain (built once)."""
        if self._caster is None:
            self._caster = RayCaster(self.heightfield, self.primitives)
        return self._caster

    @property
    def echo_tables(self) -> EchoTables:
        """The arrays the simulated scanner's echo pass reads (built once)."""
        if self._echo_tables is None:
            self._echo_tables = EchoTables(self)
        return self._echo_tables

    def cast_rays(self, origins, directions, cutoff: float = np.inf):
        """Exact nearest hits in the world frame: ``(distance, target)``, see :meth:`RayCaster.cast`."""
        return self.caster.cast(origins, directions, cutoff)

    def height_at(self, x, y):
        """Bilinear height between cell centres; NaN outside the grid, clamped within its half-cell border."""
        if isinstance(x, (float, int)) and isinstance(y, (float, int)):
            return self._height_at_point(float(x), float(y))
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        x0, y0 = self.grid.origin
        res = self.grid.resolution
        gx = (x - x0) / res - 0.5
        gy = (y - y0) / res - 0.5
        rows, cols = self.grid.shape
        with np.errstate(invalid="ignore"):
            inside = (gx >= -0.5) & (gx <= cols - 0.5) & (gy >= -0.5) & (gy <= rows - 0.5)
        gx = np.clip(np.nan_to_num(gx), 0.0, cols - 1.0)
        gy = np.clip(np.nan_to_num(gy), 0.0, rows - 1.0)
        c0 = np.minimum(np.floor(gx).astype(int), cols - 2)
        r0 = np.minimum(np.floor(gy).astype(int), rows - 2)
        fx, fy = gx - c0, gy - r0
        h = self.height
        value = (h[r0, c0] * (1 - fx) * (1 - fy) + h[r0, c0 + 1] * fx * (1 - fy)
                 + h[r0 + 1, c0] * (1 - fx) * fy + h[r0 + 1, c0 + 1] * fx * fy)
        value = np.where(inside, value, np.nan)
        return float(value) if value.ndim == 0 else value

    def _height_at_point(self, x: float, y: float) -> float:
        """:meth:`height_at` of one point, in the same arithmetic without NumPy's per-call overhead (the physics
        env asks it for the rover's position at every 10 Hz tick)."""
        x0, y0 = self.grid.origin
        res = self.grid.resolution
        gx = (x - x0) / res - 0.5
        gy = (y - y0) / res - 0.5
        rows, cols = self.grid.shape
        if not (-0.5 <= gx <= cols - 0.5 and -0.5 <= gy <= rows - 0.5):
            return math.nan
        gx = min(max(gx, 0.0), cols - 1.0)
        gy = min(max(gy, 0.0), rows - 1.0)
        c0 = min(math.floor(gx), cols - 2)
        r0 = min(math.floor(gy), rows - 2)
        fx, fy = gx - c0, gy - r0
        h = self.height
        h00, h01 = float(h[r0, c0]), float(h[r0, c0 + 1])
        h10, h11 = float(h[r0 + 1, c0]), float(h[r0 + 1, c0 + 1])
        return h00 * (1 - fx) * (1 - fy) + h01 * fx * (1 - fy) + h10 * (1 - fx) * fy + h11 * fx * fy

    def label_points(self, points, tolerance: float = 0.05) -> np.ndarray:
        """Ground-truth class (int16) of the surface each 3-D point lies on.

        A point within ``tolerance`` of a primitive takes its class; otherwise a point within ``tolerance``
        of the ground surface (between the lowest and highest vertex of its cell, widened by the tolerance)
        takes the surface class there; anything else — in the air, underground, off the map — is UNKNOWN.
        """
        pts = as_points(points)
        labels = np.full(pts.shape[0], int(TerrainClass.UNKNOWN), dtype=np.int16)
        finite = np.isfinite(pts).all(axis=1)
        row, col, inside = self.grid.world_to_cell(pts[:, 0], pts[:, 1])
        inside &= finite
        rows, cols = self.grid.shape
        h = self.height
        padded = np.pad(h, 1, mode="edge")
        neigh = np.stack([padded[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
                          for dr in (-1, 0, 1) for dc in (-1, 0, 1)])
        lo, hi = neigh.min(axis=0), neigh.max(axis=0)
        z = pts[:, 2]
        on_ground = inside & (z >= lo[row, col] - tolerance) & (z <= hi[row, col] + tolerance)
        labels[on_ground] = self.surface_classes[row[on_ground], col[on_ground]]
        best = np.full(pts.shape[0], np.inf)
        for prim in self.primitives:
            zlo, zhi = prim.z_range()
            reach = max(prim.size) + tolerance
            cand = finite & (z >= zlo - tolerance) & (z <= zhi + tolerance)
            cand &= (np.abs(pts[:, 0] - prim.pos[0]) <= reach + abs(prim.size[1])) & (
                np.abs(pts[:, 1] - prim.pos[1]) <= reach + abs(prim.size[1]))
            idx = np.nonzero(cand)[0]
            if idx.size == 0:
                continue
            d = prim.distance(pts[idx])
            take = (d <= tolerance) & (d < best[idx])
            labels[idx[take]] = prim.terrain_class
            best[idx[take]] = d[take]
        return labels

    def hazards(self, profile: RoverProfile = K10):
        """Ground-truth hazards for a rover: ``(kind, lethal)``, (rows, cols) :class:`HazardKind` ints and bool.

        Cells are terrain cells, not configuration space (planners inflate by the footprint themselves),
        except belly, which is where the chassis centre would ground. Rules, by priority:

        * ENTANGLE: under a wire or branch whose lowest point is below ``ROVER_HEIGHT`` above the ground;
        * STEP: a rock, fold or solid primitive rising more than ``profile.max_step`` above the ground;
        * DITCH: a crater or ditch deeper than ``max_step`` below the ground, or the face and top edge of a
          cliff taller than ``max_step``;
        * BELLY: the centre rises more than ``profile.clearance`` above the mean height of the four wheels,
          for every heading (0°, 45°, 90°, 135°);
        * SLOPE: the ground, smoothed over the footprint, is steeper than ``profile.max_slope``.
        """
        if not isinstance(profile, RoverProfile):
            raise InputError(f"profile must be a RoverProfile, got {type(profile).__name__}")
        res = self.grid.resolution
        ground = self.layers["ground"]
        kind = np.zeros(self.grid.shape, dtype=np.int8)
        # slope of the ground, smoothed over about a quarter of the footprint
        sigma = max(profile.inscribed_radius / 2.0 / res, 0.5)
        smooth = ndimage.gaussian_filter(ground + self.layers["negative"], sigma, mode="nearest")
        gy, gx = np.gradient(smooth, res)
        kind[np.hypot(gx, gy) > math.tan(profile.max_slope)] = HazardKind.SLOPE
        kind[self._belly(profile)] = HazardKind.BELLY
        ditch = -self.layers["negative"] > profile.max_step
        cliff = self.layers["cliff"]
        if cliff.any():
            drop = ndimage.maximum_filter(self.height, size=5) - ndimage.minimum_filter(self.height, size=5)
            ditch |= cliff & (drop > profile.max_step)
        kind[ditch] = HazardKind.DITCH
        kind[self.layers["positive"] > profile.max_step] = HazardKind.STEP
        xc, yc = self.grid.cell_centers()
        for prim in sorted(self.primitives, key=lambda p: p.hazard == HazardKind.ENTANGLE):
            if prim.hazard == HazardKind.NONE:
                continue
            rows, cols = self.footprint_cells(prim, xc, yc)
            if rows.size == 0:
                continue
            floor = self.height[rows, cols]
            zlo, zhi = prim.z_range()
            if prim.hazard == HazardKind.ENTANGLE:
                blocks = zlo - floor < ROVER_HEIGHT
            else:
                blocks = (zlo - floor < profile.clearance) & (zhi - floor > profile.max_step)
            kind[rows[blocks], cols[blocks]] = prim.hazard
        return kind, kind != HazardKind.NONE

    def _belly(self, profile: RoverProfile) -> np.ndarray:
        res = self.grid.resolution
        h = self.height
        half_l, half_w = profile.length / 2.0, profile.width / 2.0
        margin = np.full(h.shape, np.inf)
        for heading in np.radians([0.0, 45.0, 90.0, 135.0]):
            c, s = math.cos(heading), math.sin(heading)
            wheels = []
            for sl, sw in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                ox = sl * half_l * c - sw * half_w * s
                oy = sl * half_l * s + sw * half_w * c
                wheels.append(ndimage.shift(h, (-oy / res, -ox / res), order=1, mode="nearest"))
            rise = h - np.mean(wheels, axis=0)
            margin = np.minimum(margin, rise)
        return margin > profile.clearance

    def footprint_cells(self, prim: Primitive, xc: np.ndarray, yc: np.ndarray):
        """(rows, cols) of the cells whose centre lies within half a cell of ``prim``'s vertical projection;
        ``xc``, ``yc`` are the grid's cell centres (:meth:`GridSpec.cell_centers`)."""
        res = self.grid.resolution
        reach = max(prim.size) + abs(prim.size[1]) + res
        c0, c1 = np.searchsorted(xc, [prim.pos[0] - reach, prim.pos[0] + reach])
        r0, r1 = np.searchsorted(yc, [prim.pos[1] - reach, prim.pos[1] + reach])
        if c0 >= c1 or r0 >= r1:
            return np.empty(0, int), np.empty(0, int)
        X, Y = np.meshgrid(xc[c0:c1], yc[r0:r1])
        inside = prim.footprint_distance(X, Y) <= res / 2.0
        rows, cols = np.nonzero(inside)
        return rows + r0, cols + c0

    def summary(self) -> dict:
        kind, lethal = self.hazards()
        return {
            "preset": self.preset, "seed": self.seed, "grid": self.grid.to_dict(),
            "height_range": [float(self.height.min()), float(self.height.max())],
            "primitives": len(self.primitives),
            "classes": {TerrainClass(c).name.lower(): int(n) for c, n in
                        zip(*np.unique(self.classes, return_counts=True), strict=True)},
            "hazards": {HazardKind(k).name.lower(): int(n) for k, n in
                        zip(*np.unique(kind, return_counts=True), strict=True)},
        }

