"""Compiled kernels behind binning, the 3 × 3 eigen-solver and the grid layers.

numpy's ``bincount`` binning takes about 8 ms for 72,000 points on the CI machines and ``eigvalsh`` about 5 ms
for 10,000 matrices, while the whole map has a budget of about 1 ms (500× the per-cell loop). These kernels make
one pass over the data in compiled code (numba, cached on disk after the first call). The public, validated
entry points are ``grid.bin_points``, ``eigen.eigh3`` and the functions of ``layers``.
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
        out[6, k] = math.acos(min(1.0, abs(nz)))
        out[7, k] = l2
        out[8, k] = l0 - l1
        out[9, k] = l1 - l2


@numba.njit(cache=True, nogil=True, error_model="numpy")
def finite_bounds_kernel(points):
    """(x_min, x_max, y_min, y_max, finite count) over the rows with three finite coordinates."""
    x_min = np.inf
    x_max = -np.inf
    y_min = np.inf
    y_max = -np.inf
    n_finite = 0
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(points[i, 2]):
            n_finite += 1
            x_min = min(x_min, x)
            x_max = max(x_max, x)
            y_min = min(y_min, y)
            y_max = max(y_max, y)
    return x_min, x_max, y_min, y_max, n_finite


@numba.njit(cache=True, nogil=True, error_model="numpy")
def height_steps_kernel(h, continuity, step_up, drop):
    """Largest rise, fall and absolute step from each cell to its known 8-neighbours (NaN if none known)."""
    rows, cols = h.shape
    for r in range(rows):
        for c in range(cols):
            center = h[r, c]
            rise = -np.inf
            fall = -np.inf
            if math.isfinite(center):
                for dr in range(-1, 2):
                    rr = r + dr
                    if rr < 0 or rr >= rows:
                        continue
                    for dc in range(-1, 2):
                        cc = c + dc
                        if (dr == 0 and dc == 0) or cc < 0 or cc >= cols:
                            continue
                        other = h[rr, cc]
                        if math.isfinite(other):
                            d = other - center
                            if d > rise:
                                rise = d
                            if -d > fall:
                                fall = -d
            if rise == -np.inf:
                continuity[r, c] = np.nan
                step_up[r, c] = np.nan
                drop[r, c] = np.nan
            else:
                up = max(rise, 0.0)
                down = max(fall, 0.0)
                step_up[r, c] = up
                drop[r, c] = down
                continuity[r, c] = max(up, down)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _interpolate_lines(values, out, span):
    """Per row: linear interpolation of NaN gaps closed on both sides; span = gap support in cells."""
    rows, cols = values.shape
    for r in range(rows):
        last = -1
        for c in range(cols):
            if math.isfinite(values[r, c]):
                if last >= 0 and c - last > 1:
                    v0 = values[r, last]
                    v1 = values[r, c]
                    width = c - last
                    for k in range(last + 1, c):
                        t = (k - last) / width
                        out[r, k] = v0 + t * (v1 - v0)
                        span[r, k] = width
                last = c


@numba.njit(cache=True, nogil=True, error_model="numpy")
def fill_holes_kernel(values, filled, mask):
    """Bilinear hole filling: row and column interpolants blended by inverse support span."""
    rows, cols = values.shape
    horizontal = np.full((rows, cols), np.nan)
    span_h = np.zeros((rows, cols))
    _interpolate_lines(values, horizontal, span_h)
    vertical_t = np.full((cols, rows), np.nan)
    span_v_t = np.zeros((cols, rows))
    _interpolate_lines(values.T.copy(), vertical_t, span_v_t)
    for r in range(rows):
        for c in range(cols):
            v = values[r, c]
            if math.isfinite(v):
                filled[r, c] = v
                mask[r, c] = False
                continue
            weight = 0.0
            total = 0.0
            if math.isfinite(horizontal[r, c]):
                w = 1.0 / span_h[r, c]
                weight += w
                total += w * horizontal[r, c]
            if math.isfinite(vertical_t[c, r]):
                w = 1.0 / span_v_t[c, r]
                weight += w
                total += w * vertical_t[c, r]
            if weight > 0.0:
                filled[r, c] = total / weight
                mask[r, c] = True
            else:
                filled[r, c] = np.nan
                mask[r, c] = False


@numba.njit(cache=True, nogil=True, error_model="numpy")
def gradient_kernel(h, resolution, out):
    """|∇h| by central differences, one-sided where a neighbour is unknown; NaN where h is unknown."""
    rows, cols = h.shape
    for r in range(rows):
        for c in range(cols):
            center = h[r, c]
            if not math.isfinite(center):
                out[r, c] = np.nan
                continue
            right = h[r, c + 1] if c + 1 < cols else np.nan
            left = h[r, c - 1] if c > 0 else np.nan
            up = h[r + 1, c] if r + 1 < rows else np.nan
            down = h[r - 1, c] if r > 0 else np.nan
            if math.isfinite(right) and math.isfinite(left):
                gx = (right - left) / (2.0 * resolution)
            elif math.isfinite(right):
                gx = (right - center) / resolution
            elif math.isfinite(left):
                gx = (center - left) / resolution
            else:
                gx = np.nan
            if math.isfinite(up) and math.isfinite(down):
                gy = (up - down) / (2.0 * resolution)
            elif math.isfinite(up):
                gy = (up - center) / resolution
            elif math.isfinite(down):
                gy = (center - down) / resolution
            else:
                gy = np.nan
            out[r, c] = math.hypot(gx, gy)
