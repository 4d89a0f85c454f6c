"""The compiled 3 × 3 symmetric eigen-solver and the per-cell eigen features built on it.

``numpy.linalg.eigvalsh`` costs a LAPACK call per matrix, about 5 ms for a 100 × 100 grid against a 1 ms budget
for the whole map. The validated entry points are ``eigen.eigh3`` and ``layers.grid_features``.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cross_norm2(ax, ay, az, bx, by, bz):
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    return cx, cy, cz, cx * cx + cy * cy + cz * cz


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _eigh3_one(m00, m01, m02, m11, m12, m22):
    """(λ0, λ1, λ2, nx, ny, nz) of one symmetric matrix: descending eigenvalues and the up-pointing λ2 vector.

    Trigonometric solution for the isolated eigenvalue only, refined by the Rayleigh quotient of its
    eigenvector; the other two come from the deflated 2 × 2 matrix (no cancellation). Accurate to ~1e-15 × λmax
    even with two equal eigenvalues, where the plain trigonometric formula loses half the digits.
    """
    scale = max(abs(m00), abs(m01), abs(m02), abs(m11), abs(m12), abs(m22))
    if scale == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 1.0
    inv_scale = 1.0 / scale
    m00 *= inv_scale
    m01 *= inv_scale
    m02 *= inv_scale
    m11 *= inv_scale
    m12 *= inv_scale
    m22 *= inv_scale
    q = (m00 + m11 + m22) / 3.0
    b00 = m00 - q
    b11 = m11 - q
    b22 = m22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (m01 * m01 + m02 * m02 + m12 * m12)
    if p2 == 0.0:
        lam = q * scale
        return lam, lam, lam, 0.0, 0.0, 1.0
    p = math.sqrt(p2 / 6.0)
    inv_p = 1.0 / p
    c00 = b00 * inv_p
    c11 = b11 * inv_p
    c22 = b22 * inv_p
    c01 = m01 * inv_p
    c02 = m02 * inv_p
    c12 = m12 * inv_p
    det = c00 * (c11 * c22 - c12 * c12) - c01 * (c01 * c22 - c12 * c02) + c02 * (c01 * c12 - c11 * c02)
    r = min(1.0, max(-1.0, det / 2.0))
    # r ≥ 0: the top eigenvalue is the isolated one (the other two are the closer pair).
    top_isolated = r >= 0.0
    phi = math.acos(r) / 3.0
    if top_isolated:
        iso = 2.0 * math.cos(phi)
    else:
        iso = 2.0 * math.cos(phi + 2.0 * math.pi / 3.0)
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
    half_diff = 0.5 * (d_uu - d_ww)
    radius = math.sqrt(half_diff * half_diff + d_uw * d_uw)
    hi = half_sum + radius
    lo = half_sum - radius
    if top_isolated:
        l0, l1, l2 = lam_iso, hi, lo
        # Eigenvector of the smaller 2 × 2 eigenvalue in the (u, w) plane, from the better-conditioned row.
        if half_diff >= 0.0:
            eu, ew = d_uw, lo - d_uu
        else:
            eu, ew = lo - d_ww, d_uw
        norm = math.sqrt(eu * eu + ew * ew)
        if norm == 0.0:
            eu, ew, norm = 0.0, 1.0, 1.0
        eu /= norm
        ew /= norm
        nx = eu * ux + ew * wx
        ny = eu * uy + ew * wy
        nz = eu * uz + ew * wz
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
    return (l0 + q) * scale, (l1 + q) * scale, (l2 + q) * scale, nx, ny, nz


@numba.njit(cache=True, nogil=True, error_model="numpy")
def eigh3_kernel(a00, a01, a02, a11, a12, a22, eig, normal):
    """Eigenvalues (descending) and the λ2 eigenvector of symmetric 3 × 3 matrices given by upper triangles."""
    for i in range(a00.shape[0]):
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
        l0, l1, l2, nx, ny, nz = _eigh3_one(m00, m01, m02, m11, m12, m22)
        eig[i, 0] = l0
        eig[i, 1] = l1
        eig[i, 2] = l2
        normal[i, 0] = nx
        normal[i, 1] = ny
        normal[i, 2] = nz


#: Rows of the array ``cell_eigen_kernel`` fills.
CELL_EIGEN_LAYERS = ("lambda0", "lambda1", "lambda2", "normal_x", "normal_y", "normal_z", "slope",
                     "scatter", "linear", "surface")


@numba.njit(cache=True, nogil=True, error_model="numpy")
def cell_eigen_kernel(count, cov, min_points, out):
    """Eigen features of every cell with at least ``min_points`` points (NaN elsewhere) into
    ``out`` (len(CELL_EIGEN_LAYERS), size). A variance is never negative: round-off below zero is clipped."""
    for k in range(count.shape[0]):
        if count[k] < min_points:
            for j in range(out.shape[0]):
                out[j, k] = np.nan
            continue
        l0, l1, l2, nx, ny, nz = _eigh3_one(cov[k, 0], cov[k, 1], cov[k, 2], cov[k, 3], cov[k, 4], cov[k, 5])
        l0 = max(l0, 0.0)
        l1 = max(l1, 0.0)
        l2 = max(l2, 0.0)
        out[0, k] = l0
        out[1, k] = l1
        out[2, k] = l2
        out[3, k] = nx
        out[4, k] = ny
        out[5, k] = nz
        # atan2 of the horizontal and vertical parts: exact for level ground, where acos(|nz|) loses half its digits
        out[6, k] = math.atan2(math.hypot(nx, ny), abs(nz))
        out[7, k] = l2
        out[8, k] = l0 - l1
        out[9, k] = l1 - l2
