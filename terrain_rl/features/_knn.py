"""Compiled exact k-nearest-neighbour search on a column grid (terrain clouds are mostly 2.5-D).

``scipy.spatial.cKDTree.query`` takes about 0.19 s for 20 neighbours of 100,000 surface points on one thread,
three quarters of ``point_features(points, k=20)``; this search takes about a quarter of that.

How: the points are binned, with a counting sort, into square columns over a plane of two axes (u, v): x-y for
terrain, or x-z / y-z where that plane is less crowded (:func:`_crowding`: a vertical line or wall, steep
terrain). The columns form rows along u; a row holds cells from its lowest to its highest point only, so that
clusters far apart cost no empty cells. A non-empty cell holds about :data:`CELL_POINTS` points (a row of cells
is one contiguous run of the sorted points whatever the cell size, and 1.5 to 4 points a cell measured the same
for k = 20). Queries go in cell order (consecutive queries are neighbours and share cache lines), each a search
within a radius R guessed from the previous query's k-th distance (× :data:`RADIUS_SLACK`): in every row that
the disc reaches, the cells under its chord are one contiguous stretch of points. The candidates within R are
bucket-sorted by d².

Exactness: if R held at least k − 1 points besides the query, the k − 1 nearest of them are the nearest of all:
every point within R (in 3-D, so within R in the plane) lies in the rows and chords visited, and every point
not visited is farther than R. Otherwise R grows (by the shortfall, at least 1.5 ×) and the search restarts, at
worst until R spans the whole cloud. Row and chord bounds carry a margin (:func:`_margin`) so the floors of the
binning never lose a point on a cell edge.

Order, ties and degenerate clouds: a point's neighbours are the point itself first, then the others by
increasing squared distance (dx² + dy² + dz² in float64, as computed here), equal distances by increasing point
index. So the neighbour set is deterministic, also for duplicates (the point itself is always first, ahead of
its copies) and lattices. A cloud of fewer than k points gives every point all the others. The grid has at most
:data:`MAX_CELLS_PER_POINT` × m cells and rows whatever the extent (a huge extent with few points gets coarse
cells), and coarse cells that still hold many points (clusters, lines across the plane) are split a few times
until a non-empty cell holds about :data:`CELL_POINTS`, within that cap. Dense volumes (a cube of points, blobs)
scan whole columns and are slower, about cKDTree's speed, but exact. Coordinates should be centred on the cloud
(as ``point_features`` does) so squared distances keep their digits at 10^6 m offsets. The entry points are
:func:`knn_index` and :func:`knn_cell_order`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..errors import InputError

#: Points per grid cell the cell size aims at (measured fastest on 100,000 surface points, k = 20).
CELL_POINTS = 2.0

#: The grid never has more cells than this many per point (memory stays O(m) for any extent).
MAX_CELLS_PER_POINT = 4

#: Up to this many candidates within the radius are bucket-sorted; more (a much too wide radius, a heap of
#: duplicates) go to a merge sort.
SORT_CANDIDATES = 128

#: The first search radius is this many times the previous query's k-th distance.
RADIUS_SLACK = 1.15


@numba.njit(cache=True, nogil=True)
def _margin(size, extent):
    """Metres by which row and chord bounds are widened: floors of rounded products can misplace a point by
    ulps of the extent, and distances carry relative round-off."""
    return 1e-7 * size + 1e-12 * extent


@numba.njit(cache=True, nogil=True)
def _index(f, n):
    """The cell along one axis of the fractional coordinate ``f``, clipped to [0, n − 1] (infinities too)."""
    if f <= 0.0:
        return 0
    if f >= n - 1:
        return n - 1
    return int(f)


@numba.njit(cache=True, nogil=True)
def _first_size(eu, ev, m, target):
    """The cell side for ``target`` points a cell if the points filled their bounding rectangle evenly."""
    if eu > 0.0 and ev > 0.0:
        return math.sqrt(eu * ev * target / m)
    if eu > 0.0 or ev > 0.0:
        return max(eu, ev) * target / m
    return 1.0


@numba.njit(cache=True, nogil=True)
def _crowding(points, au, av, target, step):
    """Points per unit area around a point, on average, seen in the plane of axes ``au``, ``av`` (over every
    ``step``-th point, with cells of about ``target`` points as if evenly spread): a query's scan of a disc in that
    plane grows with it, so the search bins the plane where it is least (not x-y for a vertical line or wall, or
    for steep terrain; x-y for a slab of vegetation wider than tall). Infinite if the plane sees a single point.
    """
    n = (points.shape[0] + step - 1) // step
    lo_u = hi_u = points[0, au]
    lo_v = hi_v = points[0, av]
    for i in range(0, points.shape[0], step):
        lo_u = min(lo_u, points[i, au])
        hi_u = max(hi_u, points[i, au])
        lo_v = min(lo_v, points[i, av])
        hi_v = max(hi_v, points[i, av])
    eu = hi_u - lo_u
    ev = hi_v - lo_v
    if not (eu > 0.0 or ev > 0.0):
        return math.inf
    size = max(_first_size(eu, ev, n, target), eu / (4 * n), ev / (4 * n))
    while (math.floor(eu / size) + 1.0) * (math.floor(ev / size) + 1.0) > 4 * n:
        size *= 1.05 * math.sqrt((math.floor(eu / size) + 1.0) * (math.floor(ev / size) + 1.0) / (4 * n))
    nu = int(eu / size) + 1
    nv = int(ev / size) + 1
    inv = 1.0 / size
    counts = np.zeros(nu * nv, np.int64)
    for i in range(0, points.shape[0], step):
        counts[_index((points[i, au] - lo_u) * inv, nu) * nv + _index((points[i, av] - lo_v) * inv, nv)] += 1
    shared = 0.0
    for c in range(nu * nv):
        shared += counts[c] * counts[c]
    return shared / n / (size * size)


@numba.njit(cache=True, nogil=True)
def _bin(u, v, target, max_cells):
    """Rows (along u) of square cells (along v) of about ``target`` points a non-empty cell; each point's cell.

    A row holds cells only from its lowest to its highest point, so clusters far apart cost no empty cells
    between them (only rows); at most ``max_cells`` cells and rows, whatever the extent. Returns (size, rows,
    lowest u, lowest v, row_first (rows + 1), row_iv0 (rows), cell (m), start (cells + 1)): row r's cells are
    row_first[r] to row_first[r + 1], the first at v-index row_iv0[r] (v-index ⌊(v − lowest v) / size⌋); the
    points of cell c are positions start[c] to start[c + 1] of the counting sort.
    """
    m = u.shape[0]
    lo_u = u.min()
    lo_v = v.min()
    eu = u.max() - lo_u
    ev = v.max() - lo_v
    size = _first_size(eu, ev, m, target)
    cell = np.empty(m, np.int64)
    refined = 0
    while True:
        size = max(size, eu / max_cells, ev / max_cells)
        rows = int(eu / size) + 1
        inv = 1.0 / size
        row_iv0 = np.full(rows, np.iinfo(np.int64).max)
        row_iv1 = np.full(rows, -1)
        for i in range(m):
            r = _index((u[i] - lo_u) * inv, rows)
            iv = int((v[i] - lo_v) * inv)
            row_iv0[r] = min(row_iv0[r], iv)
            row_iv1[r] = max(row_iv1[r], iv)
        row_first = np.zeros(rows + 1, np.int64)
        for r in range(rows):
            row_first[r + 1] = row_first[r] + max(row_iv1[r] - row_iv0[r] + 1, 0)
        cells = row_first[rows]
        if cells > max_cells:
            size *= 1.05 * math.sqrt(cells / max_cells)
            continue
        start = np.zeros(cells + 1, np.int64)
        for i in range(m):
            r = _index((u[i] - lo_u) * inv, rows)
            c = row_first[r] + int((v[i] - lo_v) * inv) - row_iv0[r]
            cell[i] = c
            start[c + 1] += 1
        if refined == 4 or 2 * cells > max_cells:
            break
        # Coarse cells that hold many points (clusters, lines across the plane) are split: a few passes at most.
        occupied = 0
        for c in range(cells):
            occupied += start[c + 1] > 0
        per_cell = m / occupied
        if per_cell <= 2.0 * target:
            break
        size *= math.sqrt(target / per_cell)
        refined += 1
    for c in range(cells):
        start[c + 1] += start[c]
    return size, rows, lo_u, lo_v, row_first, row_iv0, cell, start


@numba.njit(cache=True, nogil=True)
def knn_kernel(points, axes, width, out):
    """Each point's ``width`` nearest points, itself first, into ``out`` (m, width) int64; see the module.

    ``axes`` (2,) int64: the grid plane's axes u, v; ``1 ≤ width ≤ m``. Row a of ``out`` belongs to point
    ``order[a]`` and holds positions in ``order``, which is returned (the search's order, m int64).
    """
    m = points.shape[0]
    need = width - 1
    au = axes[0]
    av = axes[1]
    u_all = np.ascontiguousarray(points[:, au])
    v_all = np.ascontiguousarray(points[:, av])
    size, nu, lo_u, lo_v, row_first, row_iv0, cell, start = _bin(u_all, v_all, CELL_POINTS,
                                                                   MAX_CELLS_PER_POINT * m)
    inv = 1.0 / size
    extent = 0.0
    diameter2 = 0.0
    for a in range(3):
        extent = max(extent, np.abs(points[:, a]).max())
        span = points[:, a].max() - points[:, a].min()
        diameter2 += span * span
    eps = _margin(size, extent)
    # The counting sort's scatter: the points in cell order, one coordinate a row (distances add x, y, z in
    # that order whatever the plane, so they are the same doubles as dx² + dy² + dz² anywhere else).
    fill = start[:-1].copy()
    sorted_points = np.empty((3, m))
    sid = np.empty(m, np.int64)
    for i in range(m):
        p = fill[cell[i]]
        fill[cell[i]] += 1
        sorted_points[0, p] = points[i, 0]
        sorted_points[1, p] = points[i, 1]
        sorted_points[2, p] = points[i, 2]
        sid[p] = i
    sx = sorted_points[0]
    sy = sorted_points[1]
    sz = sorted_points[2]
    su = sorted_points[au]
    sv = sorted_points[av]
    cand_d = np.empty(m)
    cand_p = np.empty(m, np.int64)
    hist = np.empty(SORT_CANDIDATES + 1, np.int64)
    cand_b = np.empty(SORT_CANDIDATES, np.int64)
    sort_d = np.empty(SORT_CANDIDATES)
    sort_p = np.empty(SORT_CANDIDATES, np.int64)
    # First guess: the disc that holds `need` points at the grid's planar density.
    radius = size * math.sqrt(max(need, 1) / (math.pi * CELL_POINTS))
    for a in range(m):
        out[a, 0] = a
        if need == 0:
            continue
        qx = sx[a]
        qy = sy[a]
        qz = sz[a]
        qu = su[a]
        qv = sv[a]
        while True:
            r2 = radius * radius
            count = 0
            reach = radius + eps
            for iu in range(_index((qu - reach - lo_u) * inv, nu), _index((qu + reach - lo_u) * inv, nu) + 1):
                row = row_first[iu]
                row_cells = row_first[iu + 1] - row
                if row_cells == 0:
                    continue
                # The row's nearest distance to the query along u (less the margin), and the disc's chord there.
                row_lo = lo_u + iu * size
                gap = max(row_lo - qu, qu - (row_lo + size), 0.0) - eps
                if gap < 0.0:
                    gap = 0.0
                if gap > radius:
                    continue
                half = math.sqrt(r2 - gap * gap) + eps
                iv0 = row_iv0[iu]
                first = start[row + _index((qv - half - lo_v) * inv - iv0, row_cells)]
                last = start[row + _index((qv + half - lo_v) * inv - iv0, row_cells) + 1]
                for p in range(first, last):
                    dx = sx[p] - qx
                    dy = sy[p] - qy
                    dz = sz[p] - qz
                    d2 = dx * dx + dy * dy + dz * dz
                    cand_d[count] = d2
                    cand_p[count] = p
                    count += (d2 <= r2) & (p != a)
            if count >= need:
                break
            # Too few within the radius: grow it by the shortfall (a disc's count grows as R²), at least 1.5 ×.
            grow = 2.0 if count == 0 else max(1.5, 1.05 * math.sqrt(need / count))
            radius = max(radius * grow, 0.5 * size)
            if radius * radius >= diameter2:
                radius = math.inf
        if count <= SORT_CANDIDATES:
            # Bucket sort by d² (about uniform on [0, R²] on a surface) of the buckets that hold the nearest
            # `need`, then an insertion sort of those (nearly sorted: it moves little), equal d² by point index.
            buckets = count
            scale = buckets / r2 if 0.0 < r2 < math.inf else 0.0
            for b in range(buckets + 1):
                hist[b] = 0
            for c in range(count):
                b = min(int(cand_d[c] * scale), buckets - 1)
                cand_b[c] = b
                hist[b + 1] += 1
            taken = 0
            for b in range(buckets):
                hist[b + 1] += hist[b]
                if hist[b] < need:
                    taken = hist[b + 1]
            for c in range(count):
                b = cand_b[c]
                t = hist[b]
                hist[b] = t + 1
                sort_d[t] = cand_d[c]
                sort_p[t] = cand_p[c]
            for c in range(1, taken):
                x = sort_d[c]
                q = sort_p[c]
                t = c
                while t > 0 and (sort_d[t - 1] > x or (sort_d[t - 1] == x and sid[sort_p[t - 1]] > sid[q])):
                    sort_d[t] = sort_d[t - 1]
                    sort_p[t] = sort_p[t - 1]
                    t -= 1
                sort_d[t] = x
                sort_p[t] = q
            for t in range(need):
                out[a, t + 1] = sort_p[t]
            worst = sort_d[need - 1]
        else:
            # By point index, then stably by distance.
            by_index = np.argsort(sid[cand_p[:count]], kind="mergesort")
            by_distance = by_index[np.argsort(cand_d[:count][by_index], kind="mergesort")]
            for t in range(need):
                out[a, t + 1] = cand_p[by_distance[t]]
            worst = cand_d[by_distance[need - 1]]
        radius = RADIUS_SLACK * math.sqrt(worst)
    return sid


def _prepared(points, k):
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"points must be an (m, 3) array of x, y, z, got shape {points.shape}")
    if not np.isfinite(points).all():
        raise InputError("points must all be finite for the nearest-neighbour search (drop NaN/inf rows first)")
    if int(k) != k or k < 1:
        raise InputError(f"k must be a positive integer (neighbours, the point included), got {k}")
    return points, min(int(k), points.shape[0])


def knn_cell_order(points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The search's own order: (order (m,), index (m, min(k, m))), both int64.

    Row ``a`` of ``index`` holds the neighbours of point ``order[a]`` as positions in ``order`` (so
    ``order[index[a]]`` are point indices), ``a`` itself first: consecutive rows are neighbouring points, which
    keeps work over the neighbourhoods in cache. :func:`knn_index` is the same in the points' own order.
    """
    points, width = _prepared(points, k)
    m = points.shape[0]
    index = np.empty((m, width), dtype=np.int64)
    if m == 0:
        return np.empty(0, dtype=np.int64), index
    # The grid's plane: the least crowded (ties keep x-y, then x-z, then y-z), judged on ≤ 16,384 points.
    step = -(-m // 16384)
    planes = ((0, 1), (0, 2), (1, 2))
    axes = np.array(min(planes, key=lambda p: _crowding(points, p[0], p[1], CELL_POINTS, step)), dtype=np.int64)
    order = knn_kernel(points, axes, width, index)
    return order, index


def knn_index(points: np.ndarray, k: int) -> np.ndarray:
    """(m, min(k, m)) int64: each point's nearest points, itself first, then by distance, ties by index.

    ``points`` (m, 3) finite float64, preferably centred on the cloud (see the module); exact, deterministic.
    """
    order, index = knn_cell_order(points, k)
    result = np.empty_like(index)
    result[order] = order[index]
    return result
