"""Exact, noise-free ray casting against a heightfield and obstacle primitives.

The geometry is MuJoCo's own, so the simulated LIDAR and the MuJoCo scene agree to rounding:

* the heightfield is a grid of ``nrow × ncol`` vertices spanning ``[-sx, sx] × [-sy, sy]`` about its geom
  position; vertex (r, c) sits at height ``pos_z + data[r, c] * sz`` (``data`` is float32 in 0 … 1, as in
  ``mjModel.hfield_data``); each cell is split into two triangles along the diagonal from (c, r) to
  (c + 1, r + 1), exactly as ``mj_rayHfield`` splits it;
* primitives are MuJoCo geoms: spheres, capsules and cylinders (along their local z), and boxes, each with a
  centre, a 3 × 3 rotation and MuJoCo's ``size`` semantics.

Why numba and a two-level traversal rather than numpy or ``mj_multiRay``: ``mj_rayHfield`` tests every triangle
in the rectangle a ray's segment spans, which for the shallow, diagonal rays of a scanner 1 m above ground is
most of the map (about 16,000 rays/s on a 256 × 256 field). A ray's walk over the grid is inherently sequential
(each step depends on the last), which numpy cannot vectorise without materialising every (ray, cell) pair,
while compiled code walks it in a few nanoseconds per cell. The walk has two levels: blocks of
``BLOCK × BLOCK`` cells carry their lowest and highest vertex and the primitives that overlap them, so a ray
skips a block it passes above in one step, and only walks the cells (two exact triangle tests each) of the few
blocks near its hit. Primitives are tested only in the blocks the ray visits. The result is the nearest hit,
as with MuJoCo, for rays starting anywhere (a ray entering the field from outside can hit its side walls).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import InputError

#: Cells per block side of the coarse level.
BLOCK = 8

#: Primitive shape codes (MuJoCo's size semantics).
SPHERE, CAPSULE, CYLINDER, BOX = 0, 1, 2, 3
SHAPES = {"sphere": SPHERE, "capsule": CAPSULE, "cylinder": CYLINDER, "box": BOX}

#: ``target`` values of :func:`RayCaster.cast`: nothing hit, the heightfield; primitive i is ``i + 1``.
TARGET_NONE = -1
TARGET_HEIGHTFIELD = 0


@dataclass(frozen=True)
class HeightfieldGeometry:
    """A heightfield in MuJoCo's terms: geom position, ``hfield_size`` (sx, sy, sz, base) and float32 data."""

    pos: tuple[float, float, float]
    size: tuple[float, float, float, float]
    data: np.ndarray  # (nrow, ncol) float32 in [0, 1]

    @property
    def nrow(self) -> int:
        return self.data.shape[0]

    @property
    def ncol(self) -> int:
        return self.data.shape[1]

    def vertex_heights(self) -> np.ndarray:
        """World z of every vertex, computed as MuJoCo computes it."""
        return self.pos[2] + self.data.astype(np.float64) * self.size[2]


# ---------------------------------------------------------------------------------------------------------
# Compiled kernels


@numba.njit(cache=True, nogil=True, inline="always")
def _quad_min(a, b, c):
    """Smallest non-negative root of a x² + 2 b x + c = 0, or −1."""
    det = b * b - a * c
    if det < 1e-15 or a < 1e-300:
        return -1.0
    det = math.sqrt(det)
    x0 = (-b - det) / a
    if x0 >= 0:
        return x0
    x1 = (-b + det) / a
    if x1 >= 0:
        return x1
    return -1.0


@numba.njit(cache=True, nogil=True)
def _ray_primitive(shape, pos, mat, size, ox, oy, oz, dx, dy, dz):
    """Distance along (dx, dy, dz) from (ox, oy, oz) to primitive, −1 if missed. ``mat`` is row-major."""
    px = ox - pos[0]
    py = oy - pos[1]
    pz = oz - pos[2]
    if shape == SPHERE:
        a = dx * dx + dy * dy + dz * dz
        b = dx * px + dy * py + dz * pz
        c = px * px + py * py + pz * pz - size[0] * size[0]
        return _quad_min(a, b, c)
    # local frame: l = matᵀ (p − pos)
    lx = mat[0] * px + mat[3] * py + mat[6] * pz
    ly = mat[1] * px + mat[4] * py + mat[7] * pz
    lz = mat[2] * px + mat[5] * py + mat[8] * pz
    vx = mat[0] * dx + mat[3] * dy + mat[6] * dz
    vy = mat[1] * dx + mat[4] * dy + mat[7] * dz
    vz = mat[2] * dx + mat[5] * dy + mat[8] * dz
    if shape == BOX:
        tnear = -1e300
        tfar = 1e300
        for axis in range(3):
            if axis == 0:
                p, v, s = lx, vx, size[0]
            elif axis == 1:
                p, v, s = ly, vy, size[1]
            else:
                p, v, s = lz, vz, size[2]
            if abs(v) < 1e-15:
                if p < -s or p > s:
                    return -1.0
                continue
            t1 = (-s - p) / v
            t2 = (s - p) / v
            if t1 > t2:
                t1, t2 = t2, t1
            if t1 > tnear:
                tnear = t1
            if t2 < tfar:
                tfar = t2
        if tnear > tfar or tfar < 0:
            return -1.0
        return tnear if tnear >= 0 else tfar
    r = size[0]
    half = size[1]
    best = -1.0
    # round side
    a = vx * vx + vy * vy
    b = vx * lx + vy * ly
    c = lx * lx + ly * ly - r * r
    det = b * b - a * c
    if a > 1e-300 and det >= 1e-15:
        sq = math.sqrt(det)
        for sign in (-1.0, 1.0):
            t = (-b + sign * sq) / a
            if t >= 0 and abs(lz + t * vz) <= half:
                if best < 0 or t < best:
                    best = t
    if shape == CAPSULE:
        a = vx * vx + vy * vy + vz * vz
        for cap in (1.0, -1.0):
            cz = lz - cap * half
            b = vx * lx + vy * ly + vz * cz
            c = lx * lx + ly * ly + cz * cz - r * r
            det = b * b - a * c
            if det < 1e-15:
                continue
            sq = math.sqrt(det)
            for sign in (-1.0, 1.0):
                t = (-b + sign * sq) / a
                if t >= 0 and cap * (lz + t * vz) >= half:
                    if best < 0 or t < best:
                        best = t
    else:  # cylinder: flat caps
        if abs(vz) > 1e-15:
            for cap in (-1.0, 1.0):
                t = (cap * half - lz) / vz
                if t >= 0:
                    qx = lx + t * vx
                    qy = ly + t * vy
                    if qx * qx + qy * qy <= r * r:
                        if best < 0 or t < best:
                            best = t
    return best


@numba.njit(cache=True, nogil=True)
def _cell_hit(zdata, sz, cx, cy, gx0, gy0, gdx, gdy, lz, dz, ca, cb):
    """Nearest t in [ca, cb] where the ray meets the two triangles of cell (cx, cy), or −1."""
    h00 = zdata[cy, cx] * sz
    h10 = zdata[cy, cx + 1] * sz
    h01 = zdata[cy + 1, cx] * sz
    h11 = zdata[cy + 1, cx + 1] * sz
    hmax = max(max(h00, h10), max(h01, h11))
    hmin = min(min(h00, h10), min(h01, h11))
    za = lz + ca * dz
    zb = lz + cb * dz
    if min(za, zb) > hmax + 1e-12 or max(za, zb) < hmin - 1e-12:
        return -1.0
    u0 = gx0 - cx
    v0 = gy0 - cy
    tol = 1e-9 * (1.0 + abs(cb))
    best = -1.0
    for tri in range(2):
        if tri == 0:  # u ≥ v: vertices (0,0), (1,1), (1,0)
            p = h10 - h00
            q = h11 - h10
        else:  # v ≥ u: vertices (0,0), (1,1), (0,1)
            p = h11 - h01
            q = h01 - h00
        g1 = dz - gdx * p - gdy * q
        if abs(g1) < 1e-15:
            continue
        g0 = lz - h00 - u0 * p - v0 * q
        t = -g0 / g1
        if t < 0 or t < ca - tol or t > cb + tol:
            continue
        side = (u0 + t * gdx) - (v0 + t * gdy)
        if tri == 0 and side < -1e-9:
            continue
        if tri == 1 and side > 1e-9:
            continue
        if best < 0 or t < best:
            best = t
    return best


@numba.njit(cache=True, nogil=True)
def _walk_block(zdata, sz, ncol, nrow, bx, by, blk, gx0, gy0, gdx, gdy, lz, dz, ta, tb):
    """Walk the cells of block (bx, by) between ta and tb; nearest terrain hit or −1."""
    c_lo = bx * blk
    c_hi = min((bx + 1) * blk, ncol - 1) - 1
    r_lo = by * blk
    r_hi = min((by + 1) * blk, nrow - 1) - 1
    cx = int(math.floor(gx0 + ta * gdx))
    cy = int(math.floor(gy0 + ta * gdy))
    cx = min(max(cx, c_lo), c_hi)
    cy = min(max(cy, r_lo), r_hi)
    if gdx > 0:
        sx = 1
        tdx = 1.0 / gdx
        tmx = (cx + 1 - gx0) / gdx
    elif gdx < 0:
        sx = -1
        tdx = -1.0 / gdx
        tmx = (cx - gx0) / gdx
    else:
        sx = 0
        tdx = 0.0
        tmx = 1e300
    if gdy > 0:
        sy = 1
        tdy = 1.0 / gdy
        tmy = (cy + 1 - gy0) / gdy
    elif gdy < 0:
        sy = -1
        tdy = -1.0 / gdy
        tmy = (cy - gy0) / gdy
    else:
        sy = 0
        tdy = 0.0
        tmy = 1e300
    t = ta
    while True:
        t_next = min(min(tmx, tmy), tb)
        hit = _cell_hit(zdata, sz, cx, cy, gx0, gy0, gdx, gdy, lz, dz, t, t_next)
        if hit >= 0:
            return hit
        if t_next >= tb:
            return -1.0
        if tmx < tmy:
            cx += sx
            t = tmx
            tmx += tdx
            if cx < c_lo or cx > c_hi:
                return -1.0
        else:
            cy += sy
            t = tmy
            tmy += tdy
            if cy < r_lo or cy > r_hi:
                return -1.0


@numba.njit(cache=True, nogil=True)
def _side_wall_hit(zdata, sz, nrow, ncol, gx, gy, lz_at, base):
    """A ray entering the field from outside at grid coords (gx, gy): hit the prism side below the edge?"""
    if lz_at < -base:
        return False
    if gx <= 1e-9 or gx >= ncol - 1 - 1e-9:
        col = 0 if gx <= 1e-9 else ncol - 1
        y0 = min(max(math.floor(gy), 0.0), nrow - 2.0)
        r0 = int(y0)
        edge = (zdata[r0, col] * (y0 + 1 - gy) + zdata[r0 + 1, col] * (gy - y0)) * sz
    else:
        row = 0 if gy <= 1e-9 else nrow - 1
        x0 = min(max(math.floor(gx), 0.0), ncol - 2.0)
        c0 = int(x0)
        edge = (zdata[row, c0] * (x0 + 1 - gx) + zdata[row, c0 + 1] * (gx - x0)) * sz
    return lz_at < edge


@numba.njit(cache=True, nogil=True)
def _cast_one(ox, oy, oz, dx, dy, dz, cutoff, hpos, hsize, zdata, bmax, bmin, blk,
              ptype, ppos, pmat, psize, bstart, bitems, gitems):
    """Nearest hit of one ray: (distance, target) with target −1 none, 0 heightfield, i + 1 primitive i."""
    best = 1e300
    target = -1
    for k in gitems:
        s = _ray_primitive(ptype[k], ppos[k], pmat[k], psize[k], ox, oy, oz, dx, dy, dz)
        if s >= 0 and s < best:
            best = s
            target = k + 1
    nrow, ncol = zdata.shape
    nbr, nbc = bmax.shape
    sx_, sy_, sz = hsize[0], hsize[1], hsize[2]
    ddx = (2.0 * sx_) / (ncol - 1)
    ddy = (2.0 * sy_) / (nrow - 1)
    lx = ox - hpos[0]
    ly = oy - hpos[1]
    lz = oz - hpos[2]
    gx0 = (lx + sx_) / ddx
    gy0 = (ly + sy_) / ddy
    gdx = dx / ddx
    gdy = dy / ddy
    # clip to the field's footprint (grid coords 0 … ncol−1, 0 … nrow−1) and the cutoff
    t_in = 0.0
    t_out = min(cutoff, best)
    for axis in range(2):
        g0 = gx0 if axis == 0 else gy0
        gd = gdx if axis == 0 else gdy
        hi = (ncol - 1.0) if axis == 0 else (nrow - 1.0)
        if abs(gd) < 1e-300:
            if g0 < 0 or g0 > hi:
                t_out = -1.0
            continue
        t1 = (0.0 - g0) / gd
        t2 = (hi - g0) / gd
        if t1 > t2:
            t1, t2 = t2, t1
        t_in = max(t_in, t1)
        t_out = min(t_out, t2)
    if t_in > t_out:
        if target >= 0 and best <= cutoff:
            return best, target
        return np.inf, -1
    base = hsize[3]
    if lz < -base:  # below the base box: only its bottom face can be hit, from below
        if dz > 0:
            tb = (-base - lz) / dz
            if t_in <= tb <= t_out and tb < best:
                return tb, 0
        if target >= 0 and best <= cutoff:
            return best, target
        return np.inf, -1
    gx = min(max(gx0 + t_in * gdx, 0.0), ncol - 1.0)
    gy = min(max(gy0 + t_in * gdy, 0.0), nrow - 1.0)
    if t_in > 0 and _side_wall_hit(zdata, sz, nrow, ncol, gx, gy, lz + t_in * dz, base):
        if t_in < best:
            return t_in, 0
        return best, target
    # coarse walk over blocks
    bx = min(max(int(math.floor(gx / blk)), 0), nbc - 1)
    by = min(max(int(math.floor(gy / blk)), 0), nbr - 1)
    if gdx > 0:
        stx = 1
        tdx = blk / gdx
        tmx = ((bx + 1) * blk - gx0) / gdx
    elif gdx < 0:
        stx = -1
        tdx = -blk / gdx
        tmx = (bx * blk - gx0) / gdx
    else:
        stx = 0
        tdx = 0.0
        tmx = 1e300
    if gdy > 0:
        sty = 1
        tdy = blk / gdy
        tmy = ((by + 1) * blk - gy0) / gdy
    elif gdy < 0:
        sty = -1
        tdy = -blk / gdy
        tmy = (by * blk - gy0) / gdy
    else:
        sty = 0
        tdy = 0.0
        tmy = 1e300
    t = t_in
    while True:
        tb = min(min(tmx, tmy), t_out)
        b = by * nbc + bx
        for j in range(bstart[b], bstart[b + 1]):
            k = bitems[j]
            s = _ray_primitive(ptype[k], ppos[k], pmat[k], psize[k], ox, oy, oz, dx, dy, dz)
            if s >= 0 and s < best:
                best = s
                target = k + 1
        if best > t:
            za = lz + t * dz
            zb = lz + tb * dz
            if min(za, zb) <= bmax[by, bx] + 1e-12 and max(za, zb) >= bmin[by, bx] - 1e-12:
                s = _walk_block(zdata, sz, ncol, nrow, bx, by, blk, gx0, gy0, gdx, gdy, lz, dz, t, tb)
                if s >= 0 and s < best:
                    best = s
                    target = 0
        if best <= tb or tb >= t_out:
            break
        if tmx < tmy:
            bx += stx
            t = tmx
            tmx += tdx
            if bx < 0 or bx >= nbc:
                break
        else:
            by += sty
            t = tmy
            tmy += tdy
            if by < 0 or by >= nbr:
                break
    if target >= 0 and best <= cutoff:
        return best, target
    return np.inf, -1


@numba.njit(cache=True, nogil=True)
def _cast_kernel(origins, dirs, cutoff, hpos, hsize, zdata, bmax, bmin, blk,
                 ptype, ppos, pmat, psize, bstart, bitems, gitems, out_dist, out_target):
    n = dirs.shape[0]
    single = origins.shape[0] == 1
    for i in range(n):
        o = 0 if single else i
        d, tg = _cast_one(origins[o, 0], origins[o, 1], origins[o, 2], dirs[i, 0], dirs[i, 1], dirs[i, 2],
                          cutoff, hpos, hsize, zdata, bmax, bmin, blk, ptype, ppos, pmat, psize,
                          bstart, bitems, gitems)
        out_dist[i] = d
        out_target[i] = tg


# ---------------------------------------------------------------------------------------------------------
# Python front end


def _primitive_aabb(shape: int, pos: np.ndarray, mat: np.ndarray, size: np.ndarray):
    m = mat.reshape(3, 3)
    if shape == SPHERE:
        half = np.full(3, size[0])
    elif shape == BOX:
        half = np.abs(m) @ size[:3]
    else:
        axis = m[:, 2] * size[1]
        half = np.abs(axis) + size[0]
    return pos - half, pos + half


class RayCaster:
    """Nearest-hit ray casting against one heightfield and a list of primitives (world frame).

    Args:
        heightfield: the :class:`HeightfieldGeometry` (its geom is axis-aligned, as in the MuJoCo scene).
        primitives: objects with ``shape`` ("sphere", "capsule", "cylinder", "box"), ``pos`` (3,), ``mat``
            (9,) row-major rotation and ``size`` (3,) in MuJoCo's semantics (e.g. :class:`~.terrain.Primitive`).
        block: cells per coarse block side.
    """

    def __init__(self, heightfield: HeightfieldGeometry, primitives=(), block: int = BLOCK):
        data = np.ascontiguousarray(heightfield.data, dtype=np.float32)
        if data.ndim != 2 or min(data.shape) < 2:
            raise InputError(f"a heightfield needs at least 2 × 2 vertices, got shape {data.shape}")
        if int(block) != block or block < 1:
            raise InputError(f"block must be a positive integer number of cells, got {block}")
        self.heightfield = heightfield
        self.block = int(block)
        self._zdata = data
        self._hpos = np.asarray(heightfield.pos, dtype=np.float64)
        self._hsize = np.asarray(heightfield.size, dtype=np.float64)
        nrow, ncol = data.shape
        nbr = -(-(nrow - 1) // self.block)
        nbc = -(-(ncol - 1) // self.block)
        local = data.astype(np.float64) * self._hsize[2]
        bmax = np.full((nbr, nbc), -np.inf)
        bmin = np.full((nbr, nbc), np.inf)
        for by in range(nbr):
            rows = slice(by * self.block, min((by + 1) * self.block, nrow - 1) + 1)
            for bx in range(nbc):
                cols = slice(bx * self.block, min((bx + 1) * self.block, ncol - 1) + 1)
                patch = local[rows, cols]
                bmax[by, bx] = patch.max()
                bmin[by, bx] = patch.min()
        self._bmax, self._bmin = bmax, bmin
        self.primitives = list(primitives)
        count = len(self.primitives)
        self._ptype = np.zeros(count, np.int64)
        self._ppos = np.zeros((count, 3))
        self._pmat = np.zeros((count, 9))
        self._psize = np.zeros((count, 3))
        per_block: list[list[int]] = [[] for _ in range(nbr * nbc)]
        global_items = []
        dx = 2.0 * self._hsize[0] / (ncol - 1)
        dy = 2.0 * self._hsize[1] / (nrow - 1)
        for k, prim in enumerate(self.primitives):
            shape = SHAPES.get(prim.shape)
            if shape is None:
                raise InputError(f"primitive {k} has shape {prim.shape!r}; supported: {', '.join(SHAPES)}")
            self._ptype[k] = shape
            self._ppos[k] = prim.pos
            self._pmat[k] = np.asarray(prim.mat, dtype=float).ravel()
            self._psize[k] = prim.size
            lo, hi = _primitive_aabb(shape, self._ppos[k], self._pmat[k], self._psize[k])
            g_lo = ((lo[0] - self._hpos[0] + self._hsize[0]) / dx, (lo[1] - self._hpos[1] + self._hsize[1]) / dy)
            g_hi = ((hi[0] - self._hpos[0] + self._hsize[0]) / dx, (hi[1] - self._hpos[1] + self._hsize[1]) / dy)
            if g_lo[0] < 0 or g_lo[1] < 0 or g_hi[0] > ncol - 1 or g_hi[1] > nrow - 1:
                global_items.append(k)  # reaches past the field: test it for every ray
                continue
            c0 = min(int(g_lo[0] // self.block), nbc - 1)
            c1 = min(int(g_hi[0] // self.block), nbc - 1)
            r0 = min(int(g_lo[1] // self.block), nbr - 1)
            r1 = min(int(g_hi[1] // self.block), nbr - 1)
            for by in range(r0, r1 + 1):
                for bx in range(c0, c1 + 1):
                    per_block[by * nbc + bx].append(k)
        sizes = np.array([len(items) for items in per_block], dtype=np.int64)
        self._bstart = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self._bitems = np.array([k for items in per_block for k in items], dtype=np.int64)
        self._gitems = np.array(global_items, dtype=np.int64)

    def kernel_tables(self) -> tuple:
        """The arrays :func:`_cast_one` reads, in its order from ``hpos`` to ``gitems`` (``blk`` after
        ``bmin``): what a compiled caller holds per terrain (``sim.scan_batch``)."""
        return (self._hpos, self._hsize, self._zdata, self._bmax, self._bmin, self.block, self._ptype, self._ppos,
                self._pmat, self._psize, self._bstart, self._bitems, self._gitems)

    def cast(self, origins, directions, cutoff: float = np.inf):
        """Nearest hit of each ray.

        Args:
            origins: (3,) one origin for every ray, or (N, 3) one per ray, world metres.
            directions: (N, 3) directions (any non-zero length; distances are in units of that length, as
                with MuJoCo's ``mj_ray``; pass unit vectors for metres).
            cutoff: ignore hits farther than this.

        Returns:
            ``(distance, target)``: (N,) float64 (``inf`` where nothing was hit) and (N,) int32 target:
            −1 nothing, 0 the heightfield, i + 1 primitive i.
        """
        dirs = np.ascontiguousarray(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
        orig = np.ascontiguousarray(np.asarray(origins, dtype=np.float64).reshape(-1, 3))
        if orig.shape[0] not in (1, dirs.shape[0]):
            raise InputError(f"origins must be (3,) or ({dirs.shape[0]}, 3), got {np.shape(origins)}")
        if not (np.all(np.isfinite(dirs)) and np.all(np.isfinite(orig))):
            raise InputError("ray origins and directions must be finite")
        if np.any(np.einsum("ij,ij->i", dirs, dirs) == 0):
            raise InputError("ray directions must be non-zero vectors")
        dist = np.empty(dirs.shape[0])
        target = np.empty(dirs.shape[0], np.int32)
        _cast_kernel(orig, dirs, float(cutoff), self._hpos, self._hsize, self._zdata, self._bmax, self._bmin,
                     self.block, self._ptype, self._ppos, self._pmat, self._psize, self._bstart, self._bitems,
                     self._gitems, dist, target)
        return dist, target
