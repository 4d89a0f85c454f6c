"""Compiled binning: per-cell counts, means, z range and covariance in one pass, and per-point cell indices.

numpy's ``bincount`` binning takes about 8 ms for 72,000 points on the CI machines, against a budget of about
1 ms for the whole map (500× the per-cell loop); this is one pass in compiled code (numba, cached on disk after
the first call). The validated entry point is ``features.grid.bin_points``.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract", "arcp"})
def bin_kernel(points, x0, y0, resolution, rows, cols):
    """Per-cell count, mean, z range and covariance in one pass; see ``grid.bin_points``.

    Sums are taken relative to a shift (the "shifted data" algorithm): the cell's own lower-left corner for x
    and y, so x-y deviations are bounded by the cell size whatever the coordinates' offset (10^6 m in projected
    LAS files), and the cloud's first finite height for z, so a translation of the whole cloud changes nothing.
    The z-variance then carries an absolute round-off of about 2.2e-16 · Δz² (Δz: the cell's height above or
    below that reference), 5e-13 m² for 50 m of relief, far below any surface's roughness.

    Returns (count, mean (size, 3) absolute, z_min, z_max, covariance (size, 6) as xx, xy, xz, yy, yz, zz,
    dropped, outside).
    """
    n = points.shape[0]
    size = rows * cols
    inv = 1.0 / resolution
    count = np.zeros(size, np.int64)
    acc = np.zeros((size, 9))  # Σdx Σdy Σdz Σdx² Σdxdy Σdxdz Σdy² Σdydz Σdz²
    z_min = np.full(size, np.inf)
    z_max = np.full(size, -np.inf)
    z_ref = 0.0
    for i in range(n):
        if math.isfinite(points[i, 0]) and math.isfinite(points[i, 1]) and math.isfinite(points[i, 2]):
            z_ref = points[i, 2]
            break
    dropped = 0
    outside = 0
    for i in range(n):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            dropped += 1
            continue
        fc = (x - x0) * inv
        fr = (y - y0) * inv
        if fc < 0.0 or fr < 0.0 or fc >= cols or fr >= rows:
            outside += 1
            continue
        # 0 ≤ fc < cols here, so int() (truncation) is the floor and stays inside the grid
        c = int(fc)
        r = int(fr)
        k = r * cols + c
        count[k] += 1
        z_min[k] = min(z_min[k], z)
        z_max[k] = max(z_max[k], z)
        dx = (x - x0) - c * resolution
        dy = (y - y0) - r * resolution
        dz = z - z_ref
        acc[k, 0] += dx
        acc[k, 1] += dy
        acc[k, 2] += dz
        acc[k, 3] += dx * dx
        acc[k, 4] += dx * dy
        acc[k, 5] += dx * dz
        acc[k, 6] += dy * dy
        acc[k, 7] += dy * dz
        acc[k, 8] += dz * dz
    mean = np.full((size, 3), np.nan)
    cov = np.full((size, 6), np.nan)
    for k in range(size):
        m = count[k]
        if m == 0:
            z_min[k] = np.nan
            z_max[k] = np.nan
            continue
        mx = acc[k, 0] / m
        my = acc[k, 1] / m
        mz = acc[k, 2] / m
        mean[k, 0] = x0 + (k % cols) * resolution + mx
        mean[k, 1] = y0 + (k // cols) * resolution + my
        mean[k, 2] = z_ref + mz
        cov[k, 0] = acc[k, 3] / m - mx * mx
        cov[k, 1] = acc[k, 4] / m - mx * my
        cov[k, 2] = acc[k, 5] / m - mx * mz
        cov[k, 3] = acc[k, 6] / m - my * my
        cov[k, 4] = acc[k, 7] / m - my * mz
        cov[k, 5] = acc[k, 8] / m - mz * mz
    return count, mean, z_min, z_max, cov, dropped, outside


@numba.njit(cache=True, nogil=True, error_model="numpy")
def cell_index_kernel(points, x0, y0, resolution, rows, cols):
    """Flat cell index of every point (row * cols + col), −1 outside the grid, −2 for NaN/inf rows."""
    n = points.shape[0]
    inv = 1.0 / resolution
    out = np.empty(n, np.int64)
    for i in range(n):
        x = points[i, 0]
        y = points[i, 1]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(points[i, 2])):
            out[i] = -2
            continue
        fc = (x - x0) * inv
        fr = (y - y0) * inv
        if fc < 0.0 or fr < 0.0 or fc >= cols or fr >= rows:
            out[i] = -1
            continue
        out[i] = int(fr) * cols + int(fc)
    return out
