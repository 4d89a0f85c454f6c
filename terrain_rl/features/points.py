"""Per-point saliency features (Vandapel et al. 2004) at one or more neighbourhood scales.

For every point, the covariance of its neighbourhood (radii: a ``scipy.spatial.cKDTree``; k nearest: the exact
compiled grid search of :mod:`._knn`, about 4 × faster than the tree's query) gives eigenvalues
λ0 ≥ λ1 ≥ λ2 and the λ2 eigenvector (the normal). From them: scatter λ2, linear λ0 − λ1, surface λ1 − λ2
(divided by λ0 when ``normalize``), verticality 1 − |n_z|, and height statistics of the neighbourhood.

Why compiled kernels: the k-d tree's ``query_pairs`` at the largest radius lists each neighbouring pair once
(about 5 × faster than per-point neighbour lists); one pass over the pairs adds each point's offset to the
other's moments at every scale it falls within. Deviations are taken from the point that owns the moments, so
projected coordinates of 10^6 m lose no precision (the difference of two nearby doubles is exact). The
eigen-solver is the foundation's closed-form ``eigh3`` kernel.

``point_features(..., grid=...)`` also attaches each point's per-cell features
(:func:`~terrain_rl.features.cells.cell_features_of_points`).
"""

from __future__ import annotations

import warnings

import numba
import numpy as np
from scipy.ndimage import minimum_filter
from scipy.spatial import cKDTree

from ..errors import InputError
from ..grid import GridSpec, as_points
from ._eigen_kernel import eigh3_kernel
from ._knn import knn_cell_order
from .cells import cell_features_of_points
from .eigen import saliencies
from .grid import bin_points
from .table import FeatureTable

#: Fewest neighbours (the point included) whose covariance has a meaningful λ2: a plane needs 3.
DEFAULT_MIN_NEIGHBORS = 5

#: The radii (m) and nearest-neighbour counts ``point_features`` uses when given neither: the best multi-scale
#: set measured leave-one-file-out on the CMU Oakland part-2 files (boosted trees; one subsample draw, level with
#: the 1/2/4 m radii over two: docs/results/oakland.md). Fixed radii see a shape at a known size; nearest
#: neighbours adapt to density, so a sparse wire 8 m up, which a 0.5 m ball holds a handful of points of, still
#: gets a neighbourhood of its own points.
DEFAULT_SCALES = (0.5, 1.0, 2.0)
DEFAULT_K = (10, 25, 50)

#: Per-scale point feature names, in column order (each gets an ``@<scale>`` suffix).

POINT_FEATURES = ("linear", "surface", "scatter", "verticality", "z_std", "z_range", "z_above_min",
                  "z_below_max")


@numba.njit(cache=True, nogil=True)
def pair_moments_kernel(points, pairs, radii2, moments, z_lo, z_hi):
    """Accumulate neighbourhood moments from the k-d tree's pairs within the largest radius.

    ``pairs`` (P, 2) holds each unordered pair once; both points gain the other as a neighbour, at every scale
    s (``radii2`` ascending) with |d|² ≤ radii2[s]. ``moments`` (N, S, 10) must start as count 1 (the point
    itself) and zeros: count, Σdx, Σdy, Σdz, Σdx², Σdxdy, Σdxdz, Σdy², Σdydz, Σdz², with d taken from the
    point that owns the row, so offsets of the cloud never enter. ``z_lo``/``z_hi`` (N, S) start at 0.
    """
    scales = radii2.shape[0]
    for p in range(pairs.shape[0]):
        a = pairs[p, 0]
        b = pairs[p, 1]
        dx = points[b, 0] - points[a, 0]
        dy = points[b, 1] - points[a, 1]
        dz = points[b, 2] - points[a, 2]
        d2 = dx * dx + dy * dy + dz * dz
        xx = dx * dx
        xy = dx * dy
        xz = dx * dz
        yy = dy * dy
        yz = dy * dz
        zz = dz * dz
        s = scales - 1
        while s >= 0 and d2 <= radii2[s]:
            ma = moments[a, s]
            mb = moments[b, s]
            ma[0] += 1.0
            mb[0] += 1.0
            ma[1] += dx
            mb[1] -= dx
            ma[2] += dy
            mb[2] -= dy
            ma[3] += dz
            mb[3] -= dz
            ma[4] += xx
            mb[4] += xx
            ma[5] += xy
            mb[5] += xy
            ma[6] += xz
            mb[6] += xz
            ma[7] += yy
            mb[7] += yy
            ma[8] += yz
            mb[8] += yz
            ma[9] += zz
            mb[9] += zz
            if dz < z_lo[a, s]:
                z_lo[a, s] = dz
            if dz > z_hi[a, s]:
                z_hi[a, s] = dz
            if -dz < z_lo[b, s]:
                z_lo[b, s] = -dz
            if -dz > z_hi[b, s]:
                z_hi[b, s] = -dz
            s -= 1


@numba.njit(cache=True, nogil=True)
def knn_moments_kernel(points, index, limits, moments, z_lo, z_hi):
    """Moments (as in :func:`pair_moments_kernel`) over each point's nearest neighbours, sorted by distance.

    ``index`` (N, K) from a nearest-neighbour search, the point itself first; scale s uses the first ``limits[s]``.
    """
    n = points.shape[0]
    width = index.shape[1]
    scales = limits.shape[0]
    for i in range(n):
        px = points[i, 0]
        py = points[i, 1]
        pz = points[i, 2]
        for t in range(width):
            j = index[i, t]
            if j >= n or j == i:
                continue
            dx = points[j, 0] - px
            dy = points[j, 1] - py
            dz = points[j, 2] - pz
            for s in range(scales):
                if t >= limits[s]:
                    continue
                m = moments[i, s]
                m[0] += 1.0
                m[1] += dx
                m[2] += dy
                m[3] += dz
                m[4] += dx * dx
                m[5] += dx * dy
                m[6] += dx * dz
                m[7] += dy * dy
                m[8] += dy * dz
                m[9] += dz * dz
                if dz < z_lo[i, s]:
                    z_lo[i, s] = dz
                if dz > z_hi[i, s]:
                    z_hi[i, s] = dz


@numba.njit(cache=True, nogil=True)
def moments_to_covariance_kernel(moments, cov):
    """Population covariance (S, N, 6) packed xx, xy, xz, yy, yz, zz from (N, S, 10) moments."""
    n = moments.shape[0]
    scales = moments.shape[1]
    for i in range(n):
        for s in range(scales):
            m = moments[i, s]
            c = m[0]
            mx = m[1] / c
            my = m[2] / c
            mz = m[3] / c
            cov[s, i, 0] = m[4] / c - mx * mx
            cov[s, i, 1] = m[5] / c - mx * my
            cov[s, i, 2] = m[6] / c - mx * mz
            cov[s, i, 3] = m[7] / c - my * my
            cov[s, i, 4] = m[8] / c - my * mz
            cov[s, i, 5] = m[9] / c - mz * mz


def _radii(radius, scales, k):
    """Validated radii (ascending, metres) and their labels; none when only k is given."""
    if scales is None and radius is None:
        if k is not None:
            return (), ()
        scales = DEFAULT_SCALES
    elif scales is None:
        scales = (radius,)
    elif radius is not None:
        raise InputError("give either radius (one scale) or scales (several radii), not both")
    radii = (scales,) if np.ndim(scales) == 0 else tuple(scales)
    if not radii or any(not (np.isfinite(r) and r > 0) for r in radii):
        raise InputError(f"neighbourhood radii must be positive numbers of metres, got {scales}")
    radii = tuple(sorted(float(r) for r in radii))
    return radii, tuple(f"{r:g}" for r in radii)


def _neighbor_counts(radius, scales, k):
    """Validated nearest-neighbour counts (ascending) and their labels; with neither radius, scales nor k the
    defaults, :data:`DEFAULT_K`; none when only radii are given."""
    if k is None:
        if radius is not None or scales is not None:
            return (), ()
        k = DEFAULT_K
    ks = (k,) if np.ndim(k) == 0 else tuple(k)
    if not ks or any(isinstance(v, bool) or int(v) != v or v < 2 for v in ks):
        raise InputError(f"k must be one or more integers ≥ 2 (neighbours, the point included), got {k}")
    ks = tuple(sorted(int(v) for v in ks))
    return ks, tuple(f"k{v}" for v in ks)


def _empty_moments(m, scales_n):
    moments = np.zeros((m, scales_n, 10))
    moments[:, :, 0] = 1.0
    return moments, np.zeros((m, scales_n)), np.zeros((m, scales_n))


def _radius_moments(centred, radii):
    """(moments (N, S, 10), z_lo, z_hi (N, S)) within each radius (ascending)."""
    moments, z_lo, z_hi = _empty_moments(centred.shape[0], radii.size)
    pairs = cKDTree(centred).query_pairs(float(radii.max()), output_type="ndarray")
    pair_moments_kernel(centred, pairs.astype(np.int64, copy=False), np.square(radii), moments, z_lo, z_hi)
    return moments, z_lo, z_hi


def _knn_moments(centred, ks):
    """The same over each point's ``ks`` (ascending) nearest neighbours, the point included."""
    m = centred.shape[0]
    moments, z_lo, z_hi = _empty_moments(m, ks.size)
    # The exact grid search (_knn), in its own cell order: consecutive rows are neighbours, so the moments
    # kernel finds their points in cache; the moments then go back to the points' order (np.take is several
    # times faster than fancy indexing here).
    order, index = knn_cell_order(centred, min(int(ks.max()), m))
    knn_moments_kernel(np.take(centred, order, axis=0), index, ks, moments, z_lo, z_hi)
    rank = np.empty(m, dtype=np.int64)
    rank[order] = np.arange(m)
    return tuple(np.take(a, rank, axis=0) for a in (moments, z_lo, z_hi))


def point_features(points, radius: float | None = None, scales=None, *, k=None,
                   min_neighbors: int = DEFAULT_MIN_NEIGHBORS, normalize: bool = True, grid: GridSpec | None = None,
                   ground_window: float | None = None, ground_cell: float = 1.0, warn: bool = True) -> FeatureTable:
    """Saliency features of every point's neighbourhood at one or more scales.

    Args:
        points: (N, 3) x, y, z in metres; rows with NaN/inf get NaN features.
        radius: one neighbourhood radius in metres. With neither radius, scales nor k: the radii
            :data:`DEFAULT_SCALES` and the nearest-neighbour counts :data:`DEFAULT_K`.
        scales: several radii in metres (multi-scale features), instead of ``radius``.
        k: nearest-neighbour neighbourhoods: an int or several ints (the point included); alone, or beside
            ``radius``/``scales`` (their columns come first).
        min_neighbors: fewer neighbours (the point included) than this give NaN features; such points are
            counted in ``info["too_few_neighbors"]`` and reported with a warning. No identity or zero
            covariance is ever substituted.
        normalize: divide linear, surface and scatter by λ0 (scale-free, in [0, 1]); else they are in m².
        grid: also attach the per-cell features (:data:`~terrain_rl.features.cells.CELL_FEATURES`) of each
            point's cell in this grid, computed by the same ``grid_features`` path cost maps use; points
            outside get NaN.
        ground_window: also add ``height_above_ground``: z minus the lowest point within a square window of
            this side (metres), from a ``ground_cell`` grid of minimum heights.
        warn: warn about points with too few neighbours.

    Returns:
        a :class:`FeatureTable`: columns ``<feature>@<scale>`` for each of :data:`POINT_FEATURES` and scale
        (``@0.5`` for a radius, ``@k20`` for 20 nearest neighbours; radii first, ascending), then the optional
        extras. ``neighbors`` (N, scales) holds each scale's neighbour count.
    """
    array = as_points(points)
    radii, radius_labels = _radii(radius, scales, k)
    ks, k_labels = _neighbor_counts(radius, scales, k)
    labels = radius_labels + k_labels
    if int(min_neighbors) != min_neighbors or min_neighbors < 3:
        raise InputError(f"min_neighbors must be an integer ≥ 3 (a plane needs 3 points), got {min_neighbors}")
    n = array.shape[0]
    if n == 0:
        raise InputError("the point cloud is empty: there are no points to compute features for")
    finite = np.isfinite(array).all(axis=1)
    if not finite.any():
        raise InputError(f"all {n} points have NaN or infinite coordinates: there are no features to compute")
    # Centre on a point of the cloud so the searches' squared distances keep their digits at 10^6 m offsets.
    kept = array if finite.all() else array[finite]
    centred = np.ascontiguousarray(kept - kept[0])
    m = centred.shape[0]
    parts = []
    if radii:
        parts.append(_radius_moments(centred, np.array(radii)))
    if ks:
        parts.append(_knn_moments(centred, np.array(ks, dtype=np.int64)))
    moments, z_lo, z_hi = (np.concatenate(arrays, axis=1) for arrays in zip(*parts, strict=True))
    scales_n = len(labels)
    cov = np.empty((scales_n, m, 6))
    moments_to_covariance_kernel(moments, cov)
    counts = moments[:, :, 0].T.astype(np.int64)
    z_lo = z_lo.T
    z_hi = z_hi.T
    columns, names = [], []
    for s, label in enumerate(labels):
        enough = counts[s] >= min_neighbors
        eig = np.empty((m, 3))
        normal = np.empty((m, 3))
        c = cov[s]
        c[~enough] = np.nan
        eigh3_kernel(*(np.ascontiguousarray(c[:, j]) for j in range(6)), eig, normal)
        # Round-off can leave a planar neighbourhood's λ2 a hair below zero; a variance is never negative.
        eig = np.maximum(eig, 0.0)
        salient = saliencies(eig, normalize=normalize)
        linear, surface, scatter = salient["linear"], salient["surface"], salient["scatter"]
        z_lo_s = np.where(enough, z_lo[s], np.nan)
        z_hi_s = np.where(enough, z_hi[s], np.nan)
        per_scale = (linear, surface, scatter, 1.0 - np.abs(normal[:, 2]), np.sqrt(np.maximum(c[:, 5], 0.0)),
                     z_hi_s - z_lo_s, -z_lo_s, z_hi_s)
        columns.extend(per_scale)
        names.extend(f"{feature}@{label}" for feature in POINT_FEATURES)
    values = np.column_stack(columns)
    if m < n:
        values, kept_values = np.full((n, len(columns)), np.nan), values
        values[finite] = kept_values
    neighbors = np.zeros((n, scales_n), dtype=np.int64)
    neighbors[finite] = counts.T
    table = FeatureTable(values, tuple(names), neighbors)
    too_few = int(np.count_nonzero(finite & (neighbors < min_neighbors).any(axis=1)))
    table.info = {"too_few_neighbors": too_few, "nonfinite_points": int(n - np.count_nonzero(finite)),
                  "scales": list(labels), "min_neighbors": int(min_neighbors), "normalize": bool(normalize)}
    if too_few and warn:
        warnings.warn(f"{too_few} of {n} points have fewer than {min_neighbors} neighbours at some scale "
                      f"({', '.join(labels)}); their features are NaN", stacklevel=2)
    if ground_window is not None:
        table = table.join(_height_above_ground(array, finite, ground_window, ground_cell))
    if grid is not None:
        table = table.join(cell_features_of_points(array, grid))
    return table


def _height_above_ground(points, finite, window, cell) -> FeatureTable:
    """z above the lowest point within a square window (a grey erosion of the grid of lowest points).

    The window must be wider than the widest building or canopy, or their tops become "ground". An opening
    (erosion then dilation) would keep sloping ground level, but it turns a building that runs off the edge
    of the data back into ground, so the plain erosion is used; on a slope of gradient g it reads up to
    g × window / 2 too high.
    """
    if not (np.isfinite(window) and window > 0 and np.isfinite(cell) and 0 < cell <= window):
        raise InputError(f"ground_window must be a positive number of metres ≥ ground_cell, got "
                         f"ground_window={window}, ground_cell={cell}")
    grid = GridSpec.covering(points, resolution=cell)
    stats = bin_points(points, grid)
    z_min = np.where(np.isfinite(stats.z_min), stats.z_min, np.inf)
    size = max(1, int(round(window / cell)) | 1)
    ground = minimum_filter(z_min, size=size, mode="nearest").ravel()
    ground = np.where(np.isfinite(ground), ground, np.nan)
    out = np.full(points.shape[0], np.nan)
    idx = stats.cell_index
    inside = idx >= 0
    out[inside] = points[inside, 2] - ground[idx[inside]]
    out[~finite] = np.nan
    return FeatureTable(out[:, None], ("height_above_ground",))
