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

The builder sums its blocks into layers (ground, positive, negative, cliff); ``_finish`` stores their sum as
MuJoCo stores a heightfield (see :mod:`terrain_rl.sim.terrain`, the terrain type) and paints the classes of the
obstacle primitives (:mod:`terrain_rl.sim.primitives`) onto the cells under them.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ..classes import HazardKind, TerrainClass
from ..errors import InputError
from ..grid import GridSpec
from ..rover import K10
from .primitives import Primitive
from .raycast import HeightfieldGeometry
from .terrain import Terrain

PRESETS = ("lunar", "field", "office")

#: Radius (m) around the start kept free of obstacles.
CLEAR_RADIUS = 1.6

#: Thickness (m) of the heightfield's base box below its lowest point (MuJoCo's ``hfield_size[3]``).
BASE_THICKNESS = 0.5

#: Generated grids larger than this many cells per side are refused (memory and MuJoCo compile time).
MAX_CELLS_PER_SIDE = 4096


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
        r, c = terrain.footprint_cells(prim, xc, yc)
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
