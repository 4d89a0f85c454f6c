"""What the simulated LMS200 needs from each cast hit, in one compiled pass: the hit point, its class label and
the strength of its echo (reflectivity / 10 % times the cosine of the incidence), the input of the dropout model.

Why compiled: the numpy version gathered the hits' primitives one shape at a time and took the ground's normal
from four bilinear ``height_at`` calls over all the hits; at a few thousand rays a scan, those calls and their
temporaries cost twice the cast itself. The arithmetic is numpy's, step for step (the same bilinear weights, the
same central differences, the same cell lookup), so the numbers are the same.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .raycast import BOX, CAPSULE, SHAPES, SPHERE


@numba.njit(cache=True, nogil=True)
def height_at(height, x0, y0, res, x, y):
    """Bilinear height between cell centres (``Terrain.height_at`` for one point): NaN outside the grid."""
    rows, cols = height.shape
    gx = (x - x0) / res - 0.5
    gy = (y - y0) / res - 0.5
    if not (gx >= -0.5 and gx <= cols - 0.5 and gy >= -0.5 and gy <= rows - 0.5):
        return np.nan
    gx = min(max(gx, 0.0), cols - 1.0)
    gy = min(max(gy, 0.0), rows - 1.0)
    c0 = min(int(math.floor(gx)), cols - 2)
    r0 = min(int(math.floor(gy)), rows - 2)
    fx = gx - c0
    fy = gy - r0
    return (height[r0, c0] * (1 - fx) * (1 - fy) + height[r0, c0 + 1] * fx * (1 - fy)
            + height[r0 + 1, c0] * (1 - fx) * fy + height[r0 + 1, c0 + 1] * fx * fy)


@numba.njit(cache=True, nogil=True)
def _zero_nan(v):
    return 0.0 if math.isnan(v) else v


@numba.njit(cache=True, nogil=True)
def _cell(x0, y0, res, rows, cols, x, y):
    """``GridSpec.world_to_cell`` for one point: a point outside the grid looks up cell (0, 0)."""
    col = math.floor((x - x0) / res)
    row = math.floor((y - y0) / res)
    if row >= 0 and row < rows and col >= 0 and col < cols:
        return int(row), int(col)
    return 0, 0


@numba.njit(cache=True, nogil=True, inline="always")
def echo_one(d, t, ox, oy, oz, dx, dy, dz, height, x0, y0, res, reflectivity, surface_classes, ptype, ppos, prot,
             psize, prefl, pclass):
    """One ray's echo: ``(px, py, pz, label, strength)``, the hit (or the origin where nothing is hit), its
    class (−1 for none) and ρ / 0.1 · |cos α| (NaN for none)."""
    rows, cols = height.shape
    eps = res / 2.0
    hit = math.isfinite(d)
    step = d if hit else 0.0
    px = ox + step * dx
    py = oy + step * dy
    pz = oz + step * dz
    if not hit:
        return px, py, pz, -1, np.nan
    if t > 0:
        k = t - 1
        label = pclass[k]
        reflect = prefl[k]
        r = prot[k]
        qx, qy, qz = px - ppos[k, 0], py - ppos[k, 1], pz - ppos[k, 2]
        lx = qx * r[0, 0] + qy * r[1, 0] + qz * r[2, 0]
        ly = qx * r[0, 1] + qy * r[1, 1] + qz * r[2, 1]
        lz = qx * r[0, 2] + qy * r[1, 2] + qz * r[2, 2]
        shape = ptype[k]
        if shape == SPHERE:
            mx, my, mz = lx, ly, lz
        elif shape == BOX:
            sx = abs(lx) / max(psize[k, 0], 1e-12)
            sy = abs(ly) / max(psize[k, 1], 1e-12)
            sz = abs(lz) / max(psize[k, 2], 1e-12)
            mx = my = mz = 0.0
            if sx >= sy and sx >= sz:
                mx = np.sign(lx)
            elif sy >= sz:
                my = np.sign(ly)
            else:
                mz = np.sign(lz)
        elif shape == CAPSULE:
            mx, my = lx, ly
            mz = lz - min(max(lz, -psize[k, 1]), psize[k, 1])
        else:  # cylinder: the flat caps, else the side
            if abs(lz) >= psize[k, 1] - 1e-9:
                mx, my, mz = 0.0, 0.0, np.sign(lz)
            else:
                mx, my, mz = lx, ly, 0.0
        nx = mx * r[0, 0] + my * r[0, 1] + mz * r[0, 2]
        ny = mx * r[1, 0] + my * r[1, 1] + mz * r[1, 2]
        nz = mx * r[2, 0] + my * r[2, 1] + mz * r[2, 2]
    else:
        row, col = _cell(x0, y0, res, rows, cols, px, py)
        label = surface_classes[row, col]
        reflect = reflectivity[row, col]
        hx = height_at(height, x0, y0, res, px + eps, py) - height_at(height, x0, y0, res, px - eps, py)
        hy = height_at(height, x0, y0, res, px, py + eps) - height_at(height, x0, y0, res, px, py - eps)
        nx = -_zero_nan(hx) / (2 * eps)
        ny = -_zero_nan(hy) / (2 * eps)
        nz = 1.0
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    cos_inc = abs(nx * dx + ny * dy + nz * dz) / max(norm, 1e-12)
    return px, py, pz, label, reflect / 0.1 * cos_inc


@numba.njit(cache=True, nogil=True)
def echo_kernel(dist, target, origins, dirs, height, x0, y0, res, reflectivity, surface_classes,
                ptype, ppos, prot, psize, prefl, pclass, points, labels, strength):
    """Per ray: ``points`` (the hit, or the origin where nothing is hit), ``labels`` (the hit's class, −1 for
    none) and ``strength`` (ρ / 0.1 · |cos α|, NaN for none). ``origins`` is (1, 3) or one per ray."""
    single = origins.shape[0] == 1
    for i in range(dist.shape[0]):
        o = 0 if single else i
        px, py, pz, label, s = echo_one(dist[i], target[i], origins[o, 0], origins[o, 1], origins[o, 2], dirs[i, 0],
                                        dirs[i, 1], dirs[i, 2], height, x0, y0, res, reflectivity, surface_classes,
                                        ptype, ppos, prot, psize, prefl, pclass)
        points[i, 0], points[i, 1], points[i, 2] = px, py, pz
        labels[i] = label
        strength[i] = s


class EchoTables:
    """A terrain's arrays for :func:`echo_kernel` (surface and primitives), built once per terrain."""

    def __init__(self, terrain):
        self.height = np.ascontiguousarray(terrain.height, dtype=np.float64)
        self.origin = (float(terrain.grid.origin[0]), float(terrain.grid.origin[1]))
        self.resolution = float(terrain.grid.resolution)
        self.reflectivity = np.ascontiguousarray(terrain.reflectivity, dtype=np.float64)
        self.surface_classes = np.ascontiguousarray(terrain.surface_classes, dtype=np.int16)
        prims = terrain.primitives
        self.ptype = np.array([SHAPES[p.shape] for p in prims], dtype=np.int64)
        self.ppos = np.array([p.pos for p in prims], dtype=np.float64).reshape(-1, 3)
        self.prot = np.array([p.rotation for p in prims], dtype=np.float64).reshape(-1, 3, 3)
        self.psize = np.array([p.size for p in prims], dtype=np.float64).reshape(-1, 3)
        self.prefl = np.array([p.reflectivity for p in prims], dtype=np.float64)
        self.pclass = np.array([p.terrain_class for p in prims], dtype=np.int16)

    def kernel_tables(self) -> tuple:
        """The arrays :func:`echo_one` reads after the ray, in its order (``x0, y0, res`` as one array)."""
        return (self.height, np.array([self.origin[0], self.origin[1], self.resolution]), self.reflectivity,
                self.surface_classes, self.ptype, self.ppos, self.prot, self.psize, self.prefl, self.pclass)

    def echoes(self, dist, target, origins, dirs):
        """(points (N, 3), labels (N,) int16, strength (N,)) of cast rays; see :func:`echo_kernel`."""
        n = dist.shape[0]
        points = np.empty((n, 3))
        labels = np.empty(n, dtype=np.int16)
        strength = np.empty(n)
        echo_kernel(dist, target, np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3),
                    np.ascontiguousarray(dirs, dtype=np.float64), self.height, self.origin[0], self.origin[1],
                    self.resolution, self.reflectivity, self.surface_classes, self.ptype, self.ppos, self.prot,
                    self.psize, self.prefl, self.pclass, points, labels, strength)
        return points, labels, strength

    def height_at(self, x: float, y: float) -> float:
        return float(height_at(self.height, self.origin[0], self.origin[1], self.resolution, float(x), float(y)))
