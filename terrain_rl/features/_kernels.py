"""Compiled kernels behind binning and the 3 × 3 eigen-solver.

numpy's ``bincount`` binning takes about 8 ms for 72,000 points on the CI machines and ``eigvalsh`` about 5 ms
for 10,000 matrices, while the whole map has a 5 ms budget. These kernels make one or two passes over the data
in compiled code (numba, cached on disk after the first call). The public, validated entry points are
``grid.bin_points`` and ``eigen.eigh3``.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def bin_kernel(points, x0, y0, resolution, rows, cols):
    """Per-cell count, mean, z range and covariance sums; see ``grid.bin_points``.

    Returns (flat cell index per point, −1 outside / −2 non-finite), count, mean (size, 3) relative to
    (x0, y0, z_ref), z_min, z_max (absolute), covariance (size, 6) as xx, xy, xz, yy, yz, zz,
    z_ref, dropped, outside.
    """
    n = points.shape[0]
    size = rows * cols
    flat = np.empty(n, np.int64)
    count = np.zeros(size, np.int64)
    sums = np.zeros((size, 3))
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
            flat[i] = -2
            dropped += 1
            continue
        dx = x - x0
        dy = y - y0
        c = math.floor(dx / resolution)
        r = math.floor(dy / resolution)
        if r < 0 or r >= rows or c < 0 or c >= cols:
            flat[i] = -1
            outside += 1
            continue
        k = int(r) * cols + int(c)
        flat[i] = k
        count[k] += 1
        dz = z - z_ref
        sums[k, 0] += dx
        sums[k, 1] += dy
        sums[k, 2] += dz
        if z < z_min[k]:
            z_min[k] = z
        if z > z_max[k]:
            z_max[k] = z
    mean = np.full((size, 3), np.nan)
    for k in range(size):
        if count[k] > 0:
            for a in range(3):
                mean[k, a] = sums[k, a] / count[k]
    # Second pass over deviations from the cell mean (stable), with the rounding of the mean corrected.
    dev_sum = np.zeros((size, 3))
    prod = np.zeros((size, 6))
    for i in range(n):
        k = flat[i]
        if k < 0:
            continue
        ex = (points[i, 0] - x0) - mean[k, 0]
        ey = (points[i, 1] - y0) - mean[k, 1]
        ez = (points[i, 2] - z_ref) - mean[k, 2]
        dev_sum[k, 0] += ex
        dev_sum[k, 1] += ey
        dev_sum[k, 2] += ez
        prod[k, 0] += ex * ex
        prod[k, 1] += ex * ey
        prod[k, 2] += ex * ez
        prod[k, 3] += ey * ey
        prod[k, 4] += ey * ez
        prod[k, 5] += ez * ez
    cov = np.full((size, 6), np.nan)
    for k in range(size):
        m = count[k]
        if m == 0:
            continue
        sx = dev_sum[k, 0]
        sy = dev_sum[k, 1]
        sz = dev_sum[k, 2]
        cov[k, 0] = (prod[k, 0] - sx * sx / m) / m
        cov[k, 1] = (prod[k, 1] - sx * sy / m) / m
        cov[k, 2] = (prod[k, 2] - sx * sz / m) / m
        cov[k, 3] = (prod[k, 3] - sy * sy / m) / m
        cov[k, 4] = (prod[k, 4] - sy * sz / m) / m
        cov[k, 5] = (prod[k, 5] - sz * sz / m) / m
        mean[k, 0] += sx / m
        mean[k, 1] += sy / m
        mean[k, 2] += sz / m
    return flat, count, mean, z_min, z_max, cov, z_ref, dropped, outside


@numba.njit(cache=True, nogil=True, inline="always")
def _cross_norm2(ax, ay, az, bx, by, bz):
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    return cx, cy, cz, cx * cx + cy * cy + cz * cz


@numba.njit(cache=True, nogil=True)
def eigh3_kernel(a00, a01, a02, a11, a12, a22, eig, normal):
    """Eigenvalues (descending) and the λ2 eigenvector of symmetric 3 × 3 matrices given by their upper triangle.

    Trigonometric solution for the isolated eigenvalue only, refined by the Rayleigh quotient of its
    eigenvector; the other two come from the deflated 2 × 2 matrix (no cancellation). Accurate to ~1e-15 × λmax
    even with two equal eigenvalues, where the plain trigonometric formula loses half the digits.
    """
    n = a00.shape[0]
    for i in range(n):
        m00 = a00[i]
        m01 = a01[i]
        m02 = a02[i]
        m11 = a11[i]
        m12 = a12[i]
        m22 = a22[i]
        if not (math.isfinite(m00) and math.isfinite(m01) and math.isfinite(m02)
                and math.isfinite(m11) and math.isfinite(m12) and math.isfinite(m22)):
            for a in range(3):
                eig[i, a] = np.nan
                normal[i, a] = np.nan
            continue
        scale = max(abs(m00), abs(m01), abs(m02), abs(m11), abs(m12), abs(m22))
        if scale == 0.0:
            scale = 1.0
        m00 /= scale
        m01 /= scale
        m02 /= scale
        m11 /= scale
        m12 /= scale
        m22 /= scale
        q = (m00 + m11 + m22) / 3.0
        b00 = m00 - q
        b11 = m11 - q
        b22 = m22 - q
        p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (m01 * m01 + m02 * m02 + m12 * m12)
        p = math.sqrt(p2 / 6.0)
        if p == 0.0:
            for a in range(3):
                eig[i, a] = q * scale
            normal[i, 0] = 0.0
            normal[i, 1] = 0.0
            normal[i, 2] = 1.0
            continue
        c00 = b00 / p
        c11 = b11 / p
        c22 = b22 / p
        c01 = m01 / p
        c02 = m02 / p
        c12 = m12 / p
        det = c00 * (c11 * c22 - c12 * c12) - c01 * (c01 * c22 - c12 * c02) + c02 * (c01 * c12 - c11 * c02)
        r = min(1.0, max(-1.0, det / 2.0))
        phi = math.acos(r) / 3.0
        top = 2.0 * math.cos(phi)
        bottom = 2.0 * math.cos(phi + 2.0 * math.pi / 3.0)
        middle = -top - bottom
        top_isolated = (top - middle) >= (middle - bottom)
        iso = top if top_isolated else bottom
        # Rows of C − iso·I; their largest cross product is the isolated eigenvector.
        ux, uy, uz, n01 = _cross_norm2(c00 - iso, c01, c02, c01, c11 - iso, c12)
        wx, wy, wz, n02 = _cross_norm2(c00 - iso, c01, c02, c02, c12, c22 - iso)
        if n02 > n01:
            ux, uy, uz, n01 = wx, wy, wz, n02
        wx, wy, wz, n12 = _cross_norm2(c01, c11 - iso, c12, c02, c12, c22 - iso)
        if n12 > n01:
            ux, uy, uz, n01 = wx, wy, wz, n12
        inv = 1.0 / math.sqrt(n01)
        vx = ux * inv
        vy = uy * inv
        vz = uz * inv
        if abs(vx) > abs(vy):
            inv = 1.0 / math.sqrt(vx * vx + vz * vz)
            ux, uy, uz = -vz * inv, 0.0, vx * inv
        else:
            inv = 1.0 / math.sqrt(vy * vy + vz * vz)
            ux, uy, uz = 0.0, vz * inv, -vy * inv
        wx = vy * uz - vz * uy
        wy = vz * ux - vx * uz
        wz = vx * uy - vy * ux
        # Quadratic forms with the shifted matrix B (scaled units).
        bvx = b00 * vx + m01 * vy + m02 * vz
        bvy = m01 * vx + b11 * vy + m12 * vz
        bvz = m02 * vx + m12 * vy + b22 * vz
        lam_iso = vx * bvx + vy * bvy + vz * bvz
        bux = b00 * ux + m01 * uy + m02 * uz
        buy = m01 * ux + b11 * uy + m12 * uz
        buz = m02 * ux + m12 * uy + b22 * uz
        d_uu = ux * bux + uy * buy + uz * buz
        d_uw = wx * bux + wy * buy + wz * buz
        bwx = b00 * wx + m01 * wy + m02 * wz
        bwy = m01 * wx + b11 * wy + m12 * wz
        bwz = m02 * wx + m12 * wy + b22 * wz
        d_ww = wx * bwx + wy * bwy + wz * bwz
        half_sum = 0.5 * (d_uu + d_ww)
        radius = math.hypot(0.5 * (d_uu - d_ww), d_uw)
        hi = half_sum + radius
        lo = half_sum - radius
        if top_isolated:
            l0, l1, l2 = lam_iso, hi, lo
            angle = 0.5 * math.atan2(2.0 * d_uw, d_uu - d_ww)
            s = math.sin(angle)
            c = math.cos(angle)
            nx = -s * ux + c * wx
            ny = -s * uy + c * wy
            nz = -s * uz + c * wz
        else:
            l0, l1, l2 = hi, lo, lam_iso
            nx, ny, nz = vx, vy, vz
        # Guard the tie where the deflated pair straddles the isolated value.
        if l1 > l0:
            l0, l1 = l1, l0
        if l2 > l1:
            l1, l2 = l2, l1
            if l1 > l0:
                l0, l1 = l1, l0
        if nz < 0.0:
            nx, ny, nz = -nx, -ny, -nz
        eig[i, 0] = (l0 + q) * scale
        eig[i, 1] = (l1 + q) * scale
        eig[i, 2] = (l2 + q) * scale
        normal[i, 0] = nx
        normal[i, 1] = ny
        normal[i, 2] = nz
