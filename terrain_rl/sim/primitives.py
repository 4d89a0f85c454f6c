"""Obstacle primitives: the geoms (spheres, capsules, cylinders, boxes) that stand on a terrain's heightfield.

Volumetric things (vegetation, wires, walls, people) are primitives that the ray caster hits, not heightmap
bumps; each carries the terrain class it shows and the hazard it poses (see :mod:`terrain_rl.sim.presets`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..classes import HazardKind, TerrainClass
from ..errors import InputError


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

