"""Procedural terrains with ground truth: heightmap, obstacle primitives, per-cell classes and hazards.

``generate_terrain(seed, size_m, resolution, preset)`` builds a :class:`Terrain` from building blocks, each
with the hazard it stands for (the paper's classes, after Henriksen & Krotkov):

==========================  ==================  ===========================================================
block                       class               hazard (for a :class:`~terrain_rl.rover.RoverProfile`)
==========================  ==================  ===========================================================
fractal base surface        smooth              none
rocks and boulders          rock                step, when taller than ``max_step``
craters, ditches, cliffs    ditch               ditch, when deeper than ``max_step``
dunes and mounds            smooth              belly, when the crest rises ``clearance`` over the wheels
slopes                      slope               slope, when steeper than ``max_slope``
rough patches (and cloth)   rough               step, where a fold is taller than ``max_step``
vegetation scatter          vegetation          none (traversable scatter; primitives: many small spheres)
thin linear structures      linear              entangle, when lower than the rover (``ROVER_HEIGHT``)
walls, people, furniture    rock                step
==========================  ==================  ===========================================================

Frames and layout: world frame REP-103 (x east/forward, y north/left, z up), centred on the map, so the grid's
origin (lower-left corner of cell (0, 0)) is (−size/2, −size/2). Heights are sampled at cell centres, rows
follow y, columns x. The rover starts at ``Terrain.start`` = (0, 0, yaw 0) — the map centre, facing +x — in a
clear zone of radius ``CLEAR_RADIUS``; each preset puts a showcase of its hazards in the scanner's view ahead.

The heightfield is stored as MuJoCo stores it (float32 data in 0 … 1 times a scale, plus an offset) and
``Terrain.height`` holds exactly those values, so the ray caster, the MuJoCo scene and the ground truth all see
the same surface. Volumetric things (vegetation, wires, walls, people) are obstacle primitives that the ray
caster hits, not heightmap bumps.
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
from .raycast import HeightfieldGeometry, RayCaster

PRESETS = ("lunar", "field", "office")

#: Radius (m) around the start kept free of obstacles.
CLEAR_RADIUS = 1.6

#: Height (m) of the rover's highest part (the scanner's top); lower linear structures entangle it.
ROVER_HEIGHT = 1.05

#: Thickness (m) of the heightfield's base box below its lowest point (MuJoCo's ``hfield_size[3]``).
BASE_THICKNESS = 0.5

#: Generated grids larger than this many cells per side are refused (memory and MuJoCo compile time).
MAX_CELLS_PER_SIDE = 4096


# ---------------------------------------------------------------------------------------------------------
# Obstacle primitives


def _yaw_matrix(yaw: float) -> tuple:
    c, s = math.cos(yaw), math.sin(yaw)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def _z_to_vector_matrix(axis) -> tuple:
    """A rotation whose third column is ``axis`` (unit)."""
    z = np.asarray(axis, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return tuple(np.stack([x, y, z], axis=1).ravel().tolist())


@dataclass(frozen=True)
class Primitive:
    """An obstacle geom, in MuJoCo's terms.

    Args:
        shape: "sphere", "capsule", "cylinder" (both along their local z) or "box".
        pos: centre, world metres.
        size: MuJoCo ``size``: sphere (r, 0, 0); capsule and cylinder (r, half length, 0); box (half x, y, z).
        mat: row-major 3 × 3 rotation, local → world.
        terrain_class: a :class:`TerrainClass` value.
        hazard: the :class:`HazardKind` it poses when it is in the rover's way (STEP, ENTANGLE or NONE).
        reflectivity: diffuse reflectivity, 0 … 1, for the LIDAR's dropout model.
        name: a label (e.g. "wall", "person.head", "vegetation").
    """

    shape: str
    pos: tuple
    size: tuple
    mat: tuple = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    terrain_class: int = int(TerrainClass.ROCK)
    hazard: int = int(HazardKind.STEP)
    reflectivity: float = 0.3
    name: str = ""

    @classmethod
    def sphere(cls, center, radius, **kw) -> Primitive:
        return cls("sphere", tuple(map(float, center)), (float(radius), 0.0, 0.0), **kw)

    @classmethod
    def box(cls, center, half_size, yaw=0.0, **kw) -> Primitive:
        return cls("box", tuple(map(float, center)), tuple(map(float, half_size)), _yaw_matrix(yaw), **kw)

    @classmethod
    def upright_cylinder(cls, base_center, radius, height, **kw) -> Primitive:
        x, y, z = map(float, base_center)
        return cls("cylinder", (x, y, z + height / 2.0), (float(radius), height / 2.0, 0.0), **kw)

    @classmethod
    def capsule_between(cls, p0, p1, radius, **kw) -> Primitive:
        a, b = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
        half = float(np.linalg.norm(b - a)) / 2.0
        if half <= 0:
            raise InputError("a capsule needs two distinct end points")
        return cls("capsule", tuple(((a + b) / 2.0).tolist()), (float(radius), half, 0.0),
                   _z_to_vector_matrix(b - a), **kw)

    @property
    def rotation(self) -> np.ndarray:
        return np.asarray(self.mat, dtype=float).reshape(3, 3)

    def z_range(self) -> tuple[float, float]:
        """Lowest and highest z of the primitive."""
        m, p = self.rotation, np.asarray(self.pos)
        if self.shape == "sphere":
            half = self.size[0]
        elif self.shape == "box":
            half = float(np.abs(m[2]) @ np.asarray(self.size))
        else:
            half = abs(m[2, 2]) * self.size[1] + self.size[0]
            if self.shape == "cylinder":
                half = abs(m[2, 2]) * self.size[1] + self.size[0] * math.sqrt(max(0.0, 1 - m[2, 2] ** 2))
        return p[2] - half, p[2] + half

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Unsigned distance of each point (N, 3) to the primitive's solid (0 inside)."""
        local = (points - np.asarray(self.pos)) @ self.rotation
        if self.shape == "sphere":
            return np.maximum(np.linalg.norm(local, axis=1) - self.size[0], 0.0)
        if self.shape == "box":
            excess = np.maximum(np.abs(local) - np.asarray(self.size), 0.0)
            return np.linalg.norm(excess, axis=1)
        r, half = self.size[0], self.size[1]
        if self.shape == "capsule":
            zc = np.clip(local[:, 2], -half, half)
            return np.maximum(np.hypot(np.hypot(local[:, 0], local[:, 1]), local[:, 2] - zc) - r, 0.0)
        radial = np.maximum(np.hypot(local[:, 0], local[:, 1]) - r, 0.0)
        axial = np.maximum(np.abs(local[:, 2]) - half, 0.0)
        return np.hypot(radial, axial)

    def footprint_distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Horizontal distance of (x, y) to the primitive's vertical projection (0 inside)."""
        if self.shape == "box":
            m = self.rotation
            dxy = np.stack([x - self.pos[0], y - self.pos[1]], axis=-1)
            # project onto the box's horizontal extent along its rotated axes (yaw-only boxes are exact)
            half = np.abs(m[:2, :2]) @ np.asarray(self.size[:2]) if abs(m[2, 2]) < 0.999 else None
            if half is None:
                lx = dxy[..., 0] * m[0, 0] + dxy[..., 1] * m[1, 0]
                ly = dxy[..., 0] * m[0, 1] + dxy[..., 1] * m[1, 1]
                ex = np.maximum(np.abs(lx) - self.size[0], 0.0)
                ey = np.maximum(np.abs(ly) - self.size[1], 0.0)
                return np.hypot(ex, ey)
            ex = np.maximum(np.abs(dxy[..., 0]) - half[0], 0.0)
            ey = np.maximum(np.abs(dxy[..., 1]) - half[1], 0.0)
            return np.hypot(ex, ey)
        if self.shape == "sphere":
            return np.maximum(np.hypot(x - self.pos[0], y - self.pos[1]) - self.size[0], 0.0)
        axis = self.rotation[:, 2] * self.size[1]
        a = np.array(self.pos[:2]) - axis[:2]
        b = np.array(self.pos[:2]) + axis[:2]
        ab = b - a
        denom = float(ab @ ab)
        px, py = x - a[0], y - a[1]
        t = np.zeros_like(px) if denom < 1e-12 else np.clip((px * ab[0] + py * ab[1]) / denom, 0.0, 1.0)
        return np.maximum(np.hypot(px - t * ab[0], py - t * ab[1]) - self.size[0], 0.0)

    def to_dict(self) -> dict:
        return {"shape": self.shape, "pos": list(self.pos), "size": list(self.size), "mat": list(self.mat),
                "terrain_class": int(self.terrain_class), "hazard": int(self.hazard),
                "reflectivity": float(self.reflectivity), "name": self.name}


# ---------------------------------------------------------------------------------------------------------
# The terrain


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

    @property
    def caster(self) -> RayCaster:
        """The exact ray caster of this terrain (built once)."""
        if self._caster is None:
            self._caster = RayCaster(self.heightfield, self.primitives)
        return self._caster

    def cast_rays(self, origins, directions, cutoff: float = np.inf):
        """Exact nearest hits in the world frame: ``(distance, target)``, see :meth:`RayCaster.cast`."""
        return self.caster.cast(origins, directions, cutoff)

    def target_classes(self, targets: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Class labels (int16) of cast hits: the primitive's class, or the surface class under the hit."""
        targets = np.asarray(targets)
        labels = np.full(targets.shape, -1, dtype=np.int16)
        prim = targets > 0
        if prim.any():
            table = np.array([p.terrain_class for p in self.primitives], dtype=np.int16)
            labels[prim] = table[targets[prim] - 1]
        ground = targets == 0
        if ground.any():
            pts = np.asarray(points)[ground]
            row, col, _ = self.grid.world_to_cell(pts[:, 0], pts[:, 1])
            row = np.clip(row, 0, self.grid.rows - 1)
            col = np.clip(col, 0, self.grid.cols - 1)
            labels[ground] = self.surface_classes[row, col]
        return labels

    def height_at(self, x, y):
        """Bilinear height between cell centres; NaN outside the grid, clamped within its half-cell border."""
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
            rows, cols = self._footprint(prim, xc, yc)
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

    def _footprint(self, prim: Primitive, xc: np.ndarray, yc: np.ndarray):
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


# ---------------------------------------------------------------------------------------------------------
# Building blocks


class _Builder:
    """Accumulates the generator's layers on the grid."""

    def __init__(self, grid: GridSpec, rng: np.random.Generator):
        self.grid = grid
        self.rng = rng
        xc, yc = grid.cell_centers()
        self.X, self.Y = np.meshgrid(xc, yc)
        shape = grid.shape
        self.ground = np.zeros(shape)
        self.positive = np.zeros(shape)
        self.negative = np.zeros(shape)
        self.cliff = np.zeros(shape, bool)
        self.rough_mask = np.zeros(shape, bool)
        self.rock_mask = np.zeros(shape, bool)
        self.reflectivity = np.full(shape, 0.2)
        self.primitives: list[Primitive] = []
        self.half = grid.cols * grid.resolution / 2.0

    # --- placement helpers
    def random_spot(self, margin: float, keep_clear: float = CLEAR_RADIUS):
        for _ in range(200):
            x, y = self.rng.uniform(-self.half + margin, self.half - margin, 2)
            if math.hypot(x, y) > keep_clear + margin:
                return float(x), float(y)
        return None

    def _radius(self, x, y):
        return np.hypot(self.X - x, self.Y - y)

    # --- blocks
    def fractal_base(self, rms: float, hurst: float = 0.8, roughness_rms: float = 0.0):
        rows, cols = self.grid.shape
        noise = self.rng.standard_normal((rows, cols))
        ky = np.fft.fftfreq(rows, d=self.grid.resolution)[:, None]
        kx = np.fft.rfftfreq(cols, d=self.grid.resolution)[None, :]
        k = np.hypot(kx, ky)
        k[0, 0] = np.inf
        spectrum = np.fft.rfft2(noise) * k ** (-(hurst + 1.0))
        surface = np.fft.irfft2(spectrum, s=(rows, cols))
        surface *= rms / max(surface.std(), 1e-12)
        self.ground += surface
        if roughness_rms > 0:
            fine = ndimage.gaussian_filter(self.rng.standard_normal((rows, cols)), 1.0)
            self.ground += fine * (roughness_rms / max(fine.std(), 1e-12))

    def rock(self, x, y, radius, height, reflectivity=0.25, elongation=1.0, yaw=0.0):
        """A boulder: a half-ellipsoid on the ground (a step)."""
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = self.X - x, self.Y - y
        u = (dx * c + dy * s) / (radius * elongation)
        v = (-dx * s + dy * c) / radius
        q = 1.0 - u * u - v * v
        bump = height * np.sqrt(np.clip(q, 0.0, None))
        self.positive = np.maximum(self.positive, bump)
        mask = bump > 0.02
        self.rock_mask |= mask
        self.reflectivity[mask] = reflectivity

    def crater(self, x, y, radius, depth, rim=None):
        """A bowl with a raised rim and ejecta falling off as (R/r)³ (a ditch)."""
        rim = 0.2 * depth if rim is None else rim
        r = self._radius(x, y) / radius
        inside = np.where(r < 1.0, -depth + (depth + rim) * r ** 2, 0.0)
        outside = np.where(r >= 1.0, rim / np.maximum(r, 1.0) ** 3, 0.0)
        self.negative += np.minimum(inside, 0.0)
        self.ground += np.maximum(inside, 0.0) + outside

    def ditch(self, x0, y0, x1, y1, width, depth):
        """A trench with a rounded section between two points (a ditch)."""
        a, b = np.array([x0, y0]), np.array([x1, y1])
        ab = b - a
        t = np.clip(((self.X - a[0]) * ab[0] + (self.Y - a[1]) * ab[1]) / (ab @ ab), 0.0, 1.0)
        d = np.hypot(self.X - a[0] - t * ab[0], self.Y - a[1] - t * ab[1]) / (width / 2.0)
        self.negative -= depth * np.clip(1.0 - d ** 2, 0.0, None) ** 0.5

    def cliff_edge(self, x, y, normal_yaw, height, width=0.06, length=4.0):
        """A terrace: the ground drops by ``height`` across a line through (x, y) over ``width`` (a ditch)."""
        nx, ny = math.cos(normal_yaw), math.sin(normal_yaw)
        along = np.abs(-(self.X - x) * ny + (self.Y - y) * nx)
        across = (self.X - x) * nx + (self.Y - y) * ny
        taper = np.clip((length / 2.0 - along) / 0.5, 0.0, 1.0)
        profile = -height * 0.5 * (1.0 + np.tanh(across / width)) * taper
        self.ground += profile
        self.cliff |= (np.abs(across) < max(3 * width, 2 * self.grid.resolution)) & (taper > 0.5)

    def mound(self, x, y, height, sigma_along, sigma_across=None, yaw=0.0):
        """A dune or mound: an anisotropic Gaussian (a belly hazard when high and narrow enough)."""
        sigma_across = sigma_along if sigma_across is None else sigma_across
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = self.X - x, self.Y - y
        u = (dx * c + dy * s) / sigma_along
        v = (-dx * s + dy * c) / sigma_across
        self.ground += height * np.exp(-0.5 * (u * u + v * v))

    def slope(self, x, y, yaw, rise, width):
        """A ramp: the ground rises by ``rise`` over about ``2 · width`` along ``yaw`` (a slope)."""
        across = (self.X - x) * math.cos(yaw) + (self.Y - y) * math.sin(yaw)
        self.ground += rise * 0.5 * (1.0 + np.tanh(across / width))

    def rough_patch(self, x, y, radius, rms, reflectivity=None, folds=False):
        """Rough ground (or rumpled cloth with ``folds``) in a soft-edged disc (rough; a step where a bump
        exceeds the rover's step)."""
        rows, cols = self.grid.shape
        sigma = (0.08 if folds else 0.04) / self.grid.resolution
        noise = ndimage.gaussian_filter(self.rng.standard_normal((rows, cols)), max(sigma, 0.7))
        noise *= rms / max(noise.std(), 1e-12)
        weight = np.clip((radius - self._radius(x, y)) / (0.25 * radius), 0.0, 1.0)
        bumps = (np.abs(noise) if folds else noise) * weight
        self.positive = np.maximum(self.positive, np.maximum(bumps, 0.0))
        self.negative += np.minimum(bumps, 0.0)
        mask = weight > 0.3
        self.rough_mask |= mask
        if reflectivity is not None:
            self.reflectivity[mask] = reflectivity

    def vegetation(self, x, y, radius, height, count, leaf_radius=(0.015, 0.04)):
        """A clump of scatter: ``count`` small spheres in a paraboloid volume (vegetation)."""
        for _ in range(count):
            rr = radius * math.sqrt(self.rng.uniform())
            ang = self.rng.uniform(0, 2 * math.pi)
            px, py = x + rr * math.cos(ang), y + rr * math.sin(ang)
            top = height * (1.0 - (rr / radius) ** 2)
            pz = self.rng.uniform(0.05, max(top, 0.06))
            self.primitives.append(Primitive.sphere(
                (px, py, pz), self.rng.uniform(*leaf_radius), terrain_class=int(TerrainClass.VEGETATION),
                hazard=int(HazardKind.NONE), reflectivity=0.35, name="vegetation"))

    def wire(self, x0, y0, x1, y1, height, radius=0.006):
        """A wire between two posts (linear; entangles). Posts are rock-class cylinders. Heights are above
        ground level, resolved in ``finish``."""
        self.primitives.append(("wire", (x0, y0, x1, y1, height, radius)))

    def branch(self, x0, y0, z0, x1, y1, z1, radius=0.03):
        """A fallen branch, end heights above ground (linear; entangles)."""
        self.primitives.append(("branch", (x0, y0, z0, x1, y1, z1, radius)))

    def solid(self, prim: Primitive):
        self.primitives.append(prim)

    def clear_start(self):
        """Flatten positive and negative obstacles inside the start's clear zone."""
        r = np.hypot(self.X, self.Y)
        fade = np.clip((r - CLEAR_RADIUS) / 0.4, 0.0, 1.0)
        self.positive *= fade
        self.negative *= fade
        self.rock_mask &= fade > 0
        self.rough_mask &= fade > 0


def _finish(builder: _Builder, preset: str, seed, surface_reflectivity: np.ndarray | None = None) -> Terrain:
    grid = builder.grid
    raw = builder.ground + builder.negative + builder.positive
    # Store as MuJoCo does: float32 data in [0, 1] times a scale plus the geom's z; height is exactly that.
    zmin, zmax = float(raw.min()), float(raw.max())
    scale = zmax - zmin if zmax - zmin > 1e-9 else 1.0
    data = ((raw - zmin) / scale).astype(np.float32)
    res = grid.resolution
    rows, cols = grid.shape
    sx, sy = (cols - 1) * res / 2.0, (rows - 1) * res / 2.0
    pos = (grid.origin[0] + res / 2.0 + sx, grid.origin[1] + res / 2.0 + sy, zmin)
    heightfield = HeightfieldGeometry(pos=pos, size=(sx, sy, scale, BASE_THICKNESS), data=data)
    height = heightfield.vertex_heights()
    shift = height - raw  # float32 rounding, well below a micrometre per metre
    ground = builder.ground + shift

    def ground_at(x, y):
        xc, yc = grid.cell_centers()
        c = int(np.clip(np.searchsorted(xc, x), 0, cols - 1))
        r = int(np.clip(np.searchsorted(yc, y), 0, rows - 1))
        return float(height[r, c])

    prims: list[Primitive] = []
    for item in builder.primitives:
        if isinstance(item, Primitive):
            if item.name == "vegetation":  # clumps stand on the local ground
                item = Primitive(item.shape, (item.pos[0], item.pos[1], item.pos[2] + ground_at(*item.pos[:2])),
                                 item.size, item.mat, item.terrain_class, item.hazard, item.reflectivity,
                                 item.name)
            prims.append(item)
            continue
        kind, args = item
        if kind == "wire":
            x0, y0, x1, y1, h, radius = args
            z0, z1 = ground_at(x0, y0), ground_at(x1, y1)
            for px, py, pz in ((x0, y0, z0), (x1, y1, z1)):
                prims.append(Primitive.upright_cylinder((px, py, pz - 0.05), 0.04, h + 0.15, reflectivity=0.3,
                                                        name="post"))
            prims.append(Primitive.capsule_between((x0, y0, z0 + h), (x1, y1, z1 + h), radius,
                                                   terrain_class=int(TerrainClass.LINEAR),
                                                   hazard=int(HazardKind.ENTANGLE), reflectivity=0.25,
                                                   name="wire"))
        else:
            x0, y0, z0, x1, y1, z1, radius = args
            prims.append(Primitive.capsule_between((x0, y0, ground_at(x0, y0) + z0),
                                                   (x1, y1, ground_at(x1, y1) + z1), radius,
                                                   terrain_class=int(TerrainClass.LINEAR),
                                                   hazard=int(HazardKind.ENTANGLE), reflectivity=0.2,
                                                   name="branch"))

    surface = np.full(grid.shape, int(TerrainClass.SMOOTH), dtype=np.int16)
    surface[builder.rough_mask] = TerrainClass.ROUGH
    smooth_ground = ndimage.gaussian_filter(ground, max(K10.inscribed_radius / 2.0 / res, 0.5), mode="nearest")
    gy, gx = np.gradient(smooth_ground, res)
    surface[np.hypot(gx, gy) > math.tan(K10.max_slope)] = TerrainClass.SLOPE
    surface[(builder.negative < -0.02) | builder.cliff] = TerrainClass.DITCH
    surface[builder.rock_mask] = TerrainClass.ROCK

    terrain = Terrain(
        grid=grid, height=height, classes=surface.copy(), surface_classes=surface, primitives=prims,
        reflectivity=builder.reflectivity if surface_reflectivity is None else surface_reflectivity,
        heightfield=heightfield, start=(0.0, 0.0, 0.0), preset=preset, seed=seed,
        layers={"ground": ground, "positive": builder.positive, "negative": builder.negative,
                "cliff": builder.cliff},
    )
    xc, yc = grid.cell_centers()
    order = {TerrainClass.VEGETATION: 0, TerrainClass.ROCK: 1, TerrainClass.LINEAR: 2}
    for prim in sorted(prims, key=lambda p: order.get(TerrainClass(p.terrain_class), 1)):
        r, c = terrain._footprint(prim, xc, yc)
        terrain.classes[r, c] = prim.terrain_class
    return terrain


# ---------------------------------------------------------------------------------------------------------
# Presets


def _lunar(b: _Builder):
    b.fractal_base(rms=0.06, hurst=0.85, roughness_rms=0.004)
    b.reflectivity[:] = 0.12
    # Showcase ahead of the rover (inside the scanner's 100° view): a fresh crater, boulders, an ejecta mound.
    b.crater(4.2, -1.2, radius=1.0, depth=0.45)
    b.rock(2.8, 1.3, radius=0.35, height=0.35, reflectivity=0.16)
    b.rock(5.2, 1.9, radius=0.55, height=0.5, reflectivity=0.16)
    b.mound(6.4, -2.6, height=0.6, sigma_along=1.0, sigma_across=0.55, yaw=0.4)
    b.rough_patch(3.0, -3.4, radius=0.9, rms=0.035)
    area = (b.half * 2) ** 2 / 400.0
    for _ in range(int(6 * area)):
        spot = b.random_spot(margin=1.5)
        if spot:
            radius = b.rng.uniform(0.4, 1.8)
            b.crater(*spot, radius=radius, depth=radius * b.rng.uniform(0.12, 0.25))
    for _ in range(int(40 * area)):
        spot = b.random_spot(margin=0.6)
        if spot:
            radius = b.rng.lognormal(math.log(0.15), 0.6)
            b.rock(*spot, radius=min(radius, 0.8), height=min(radius, 0.8) * b.rng.uniform(0.5, 1.0),
                   reflectivity=b.rng.uniform(0.1, 0.2), elongation=b.rng.uniform(0.8, 1.5),
                   yaw=b.rng.uniform(0, math.pi))
    for _ in range(int(2 * area)):
        spot = b.random_spot(margin=2.0)
        if spot:
            b.mound(*spot, height=b.rng.uniform(0.3, 0.7), sigma_along=b.rng.uniform(0.6, 1.5),
                    sigma_across=b.rng.uniform(0.4, 0.7), yaw=b.rng.uniform(0, math.pi))
    b.clear_start()


def _field(b: _Builder):
    b.fractal_base(rms=0.1, hurst=0.7, roughness_rms=0.008)
    b.reflectivity[:] = 0.25
    b.slope(0.0, 0.0, yaw=math.radians(100), rise=0.3, width=6.0)  # a gentle hillside
    # Showcase ahead: a steep bank, a dune, a ditch, a cliff edge, grass clumps, a wire and a branch.
    b.slope(5.5, 3.0, yaw=math.radians(20), rise=0.9, width=0.5)
    b.mound(3.8, -2.4, height=0.55, sigma_along=1.4, sigma_across=0.5, yaw=math.radians(75))
    b.ditch(2.6, 0.6, 3.2, 2.6, width=0.6, depth=0.35)
    b.cliff_edge(7.5, -0.5, normal_yaw=0.0, height=0.7, length=3.0)
    b.rough_patch(2.4, -0.9, radius=0.7, rms=0.03)
    b.rock(4.6, 0.4, radius=0.3, height=0.3)
    b.vegetation(3.2, 3.6, radius=0.5, height=0.6, count=90)
    b.vegetation(6.0, 0.9, radius=0.4, height=0.5, count=70)
    b.wire(2.2, -3.2, 5.2, -4.6, height=0.5)
    b.branch(2.4, 1.8, 0.05, 3.6, 2.2, 0.25)
    area = (b.half * 2) ** 2 / 400.0
    for _ in range(int(6 * area)):
        spot = b.random_spot(margin=1.0)
        if spot:
            b.vegetation(*spot, radius=b.rng.uniform(0.25, 0.6), height=b.rng.uniform(0.3, 0.9),
                         count=int(b.rng.integers(30, 80)))
    for _ in range(int(4 * area)):
        spot = b.random_spot(margin=1.0)
        if spot:
            b.rough_patch(*spot, radius=b.rng.uniform(0.5, 1.5), rms=b.rng.uniform(0.015, 0.04))
    for _ in range(int(12 * area)):
        spot = b.random_spot(margin=0.5)
        if spot:
            r = b.rng.uniform(0.08, 0.35)
            b.rock(*spot, radius=r, height=r * b.rng.uniform(0.5, 1.0))
    b.clear_start()


def _office(b: _Builder):
    """The paper's scene: a flat floor, walls, a door ahead with a rumpled dark cloth in front of it, and a
    person standing to one side."""
    if b.half < 3.0:
        raise InputError(f"the office preset needs size_m ≥ 6 m (a room around the rover), got {2 * b.half:g}")
    b.fractal_base(rms=0.0005, hurst=0.9)
    b.reflectivity[:] = 0.45
    front = min(4.0, b.half - 0.3)
    back, side = -min(2.0, b.half - 0.3), min(2.6, b.half - 0.3)
    thick, wall_h = 0.06, 2.4
    wall = {"reflectivity": 0.7, "name": "wall"}
    door_w, door_y = 0.9, 0.4
    # front wall with a doorway, a closed door set 5 cm back in it
    left_len = side - (door_y + door_w / 2)
    right_len = (door_y - door_w / 2) + side
    b.solid(Primitive.box((front, side - left_len / 2, wall_h / 2), (thick, left_len / 2, wall_h / 2), **wall))
    b.solid(Primitive.box((front, -side + right_len / 2, wall_h / 2), (thick, right_len / 2, wall_h / 2), **wall))
    b.solid(Primitive.box((front + 0.05, door_y, 1.0), (0.02, door_w / 2, 1.0), reflectivity=0.4, name="door"))
    b.solid(Primitive.box((front, door_y, (wall_h + 2.0) / 2), (thick, door_w / 2, (wall_h - 2.0) / 2), **wall))
    for y in (side, -side):
        b.solid(Primitive.box(((front + back) / 2, y, wall_h / 2), ((front - back) / 2, thick, wall_h / 2),
                              **wall))
    b.solid(Primitive.box((back, 0.0, wall_h / 2), (thick, side, wall_h / 2), **wall))
    # rumpled cloth in front of the door: dark, folded
    b.rough_patch(front - 0.9, door_y, radius=0.55, rms=0.035, reflectivity=0.006, folds=True)
    # a person standing to the right, facing the rover
    px, py = 2.6, -1.2
    person = {"reflectivity": 0.3}
    for dy in (-0.1, 0.1):
        b.solid(Primitive.upright_cylinder((px, py + dy, 0.0), 0.07, 0.85, name="person.leg", **person))
    b.solid(Primitive.capsule_between((px, py, 1.0), (px, py, 1.4), 0.17, name="person.torso", **person))
    b.solid(Primitive.sphere((px, py, 1.68), 0.11, name="person.head", **person))
    for dy in (-0.24, 0.24):
        b.solid(Primitive.capsule_between((px, py + dy, 1.45), (px + 0.05, py + dy, 0.85), 0.045,
                                          name="person.arm", **person))
    # a box on the floor (furniture), to the left
    b.solid(Primitive.box((2.0, 1.6, 0.25), (0.3, 0.25, 0.25), yaw=0.3, reflectivity=0.5, name="box"))


_PRESET_BUILDERS = {"lunar": _lunar, "field": _field, "office": _office}


def generate_terrain(seed, size_m: float = 20.0, resolution: float = 0.05, preset: str = "lunar") -> Terrain:
    """A procedural terrain with ground truth; the same arguments give the same terrain.

    Args:
        seed: int, ``numpy.random.SeedSequence`` or ``numpy.random.Generator``.
        size_m: side of the square map, metres (> 0).
        resolution: cell side, metres (> 0).
        preset: "lunar" (fractal regolith, craters with rims, boulders, mounds), "field" (slopes, rough
            patches, vegetation clumps, a wire and a branch, a ditch and a cliff edge) or "office" (the paper's
            test scene: flat floor, rumpled cloth in front of a door, a standing person, walls).
    """
    if preset not in _PRESET_BUILDERS:
        raise InputError(f"unknown terrain preset {preset!r}; choose one of {', '.join(PRESETS)}")
    try:
        size_m = float(size_m)
        resolution = float(resolution)
    except (TypeError, ValueError) as exc:
        raise InputError("size_m and resolution must be numbers of metres") from exc
    if not math.isfinite(size_m) or size_m <= 0:
        raise InputError(f"terrain size_m must be a positive number of metres (> 0), got {size_m:g}")
    if not math.isfinite(resolution) or resolution <= 0:
        raise InputError(f"terrain resolution must be a positive number of metres (> 0), got {resolution:g}")
    cells = int(round(size_m / resolution))
    if cells < 8:
        raise InputError(f"a {size_m:g} m terrain at {resolution:g} m has {cells} cells per side; "
                         "it needs at least 8 (size_m / resolution ≥ 8)")
    if cells > MAX_CELLS_PER_SIDE:
        raise InputError(f"a {size_m:g} m terrain at {resolution:g} m has {cells} cells per side; "
                         f"at most {MAX_CELLS_PER_SIDE} are allowed (coarsen the resolution)")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    half = cells * resolution / 2.0
    grid = GridSpec(origin=(-half, -half), resolution=resolution, shape=(cells, cells))
    builder = _Builder(grid, rng)
    _PRESET_BUILDERS[preset](builder)
    return _finish(builder, preset, seed if isinstance(seed, (int, np.integer)) else None)


def flat_terrain(size_m: float = 10.0, resolution: float = 0.05, height: float = 0.0,
                 primitives=()) -> Terrain:
    """A perfectly flat terrain at ``height`` with optional primitives (for tests and calibration)."""
    cells = int(round(size_m / resolution))
    if cells < 2 or not math.isfinite(size_m) or size_m <= 0:
        raise InputError(f"terrain size_m must be a positive number of metres (> 0), got {size_m:g}")
    half = cells * resolution / 2.0
    grid = GridSpec(origin=(-half, -half), resolution=resolution, shape=(cells, cells))
    builder = _Builder(grid, np.random.default_rng(0))
    builder.ground[:] = height
    for prim in primitives:
        builder.solid(prim)
    return _finish(builder, "flat", None)
