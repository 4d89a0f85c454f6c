"""Compiled grid layers: continuity and its signed steps, bilinear hole filling and the height gradient.

The validated entry points are the functions of ``layers``.
"""

from __future__ import annotations

import math

import numba
import numpy as np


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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cell_gradient(nx, ny, nz, r, c):
    """(gx, gy) of the plane with the cell's PCA normal, or (NaN, NaN) without a usable normal."""
    z = nz[r, c]
    if not (math.isfinite(z) and abs(z) > 1e-6):
        return np.nan, np.nan
    return -nx[r, c] / z, -ny[r, c] / z


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _median_small(values, n):
    """np.median of ``values[:n]`` (n ≤ 8, finite), by an insertion sort in place: no copy per cell."""
    for i in range(1, n):
        v = values[i]
        j = i - 1
        while j >= 0 and values[j] > v:
            values[j + 1] = values[j]
            j -= 1
        values[j + 1] = v
    return (values[(n - 1) // 2] + values[n // 2]) / 2.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def plane_steps_kernel(h, mx, my, zmax, nx, ny, nz, x0, y0, resolution, step_plane, max_rise):
    """The height step after removing the local plane, and the rise of a cell's highest point over its ground.

    ``step_plane``: the largest (h_c − h_n) + g · (m_n − m_c), at least 0, over the known 8-neighbours n (NaN with
    none), where m are the cells' mean x-y and g the gradient of a cell's PCA plane: how far the cell stands above
    a neighbour once the plane is taken off, so a step is flagged on the cell on top. Each pair is judged with both
    cells' planes and counts the smaller residual, so a plane tilted by the step it straddles cannot hide nor
    invent one. A cell without a plane borrows its neighbour's, and counts the smaller of that residual and the
    raw drop h_c − h_n:
    a rock's steep flank, extended back under the ground cell beside it, would put that cell "above" the rock; a
    pair with neither plane is the paper's |h_n − h_c|.

    ``max_rise``: z_max − ground − slack, where ground is the median over the known neighbours of their plane
    extended to the cell's mean x-y (the cell's own mean where that is lower, or where no neighbour is known),
    and slack is how high the flattest of those planes (the cell's own and its known neighbours'; at a tie the
    first, the cell's own, then the neighbours row by row) climbs from the mean to the cell's farthest corner, 0
    with no plane. A plane whose normal is within 1e-6 of horizontal, or unknown, is no plane.
    """
    rows, cols = h.shape
    predictions = np.empty(8)
    # every cell's plane gradient once (each is read by its nine neighbourhoods)
    grad_x, grad_y = np.empty((rows, cols)), np.empty((rows, cols))
    for r in range(rows):
        for c in range(cols):
            grad_x[r, c], grad_y[r, c] = _cell_gradient(nx, ny, nz, r, c)
    for r in range(rows):
        for c in range(cols):
            hc = h[r, c]
            if not math.isfinite(hc):
                step_plane[r, c] = np.nan
                max_rise[r, c] = np.nan
                continue
            gcx, gcy = grad_x[r, c], grad_y[r, c]
            best = -1.0
            k = 0
            gmin = math.inf
            sx = 0.0
            sy = 0.0
            if math.isfinite(gcx):
                gmin = math.hypot(gcx, gcy)
                sx = gcx
                sy = gcy
            for dr in range(-1, 2):
                rr = r + dr
                if rr < 0 or rr >= rows:
                    continue
                for dc in range(-1, 2):
                    cc = c + dc
                    if cc < 0 or cc >= cols or (dr == 0 and dc == 0):
                        continue
                    hn = h[rr, cc]
                    if not math.isfinite(hn):
                        continue
                    dx = mx[rr, cc] - mx[r, c]
                    dy = my[rr, cc] - my[r, c]
                    gnx, gny = grad_x[rr, cc], grad_y[rr, cc]
                    drop = hc - hn
                    if math.isfinite(gcx) and math.isfinite(gnx):
                        residual = min(drop + gcx * dx + gcy * dy, drop + gnx * dx + gny * dy)
                    elif math.isfinite(gcx):
                        residual = drop + gcx * dx + gcy * dy
                    elif math.isfinite(gnx):
                        # a cell lower than its neighbour has no step down to it, whatever that plane says
                        residual = min(drop + gnx * dx + gny * dy, drop)
                    else:
                        residual = drop
                    residual = max(residual, 0.0)
                    if residual > best:
                        best = residual
                    if math.isfinite(gnx):
                        predictions[k] = hn - gnx * dx - gny * dy
                        magnitude = math.hypot(gnx, gny)
                        if magnitude < gmin:
                            gmin = magnitude
                            sx = gnx
                            sy = gny
                    else:
                        predictions[k] = hn
                    k += 1
            step_plane[r, c] = best if best >= 0.0 else np.nan
            top = zmax[r, c]
            if not math.isfinite(top):
                max_rise[r, c] = np.nan
                continue
            ground = hc
            if k > 0:
                median = _median_small(predictions, k)
                if median < ground:
                    ground = median
            left = x0 + c * resolution
            bottom = y0 + r * resolution
            reach_x = max(mx[r, c] - left, left + resolution - mx[r, c])
            reach_y = max(my[r, c] - bottom, bottom + resolution - my[r, c])
            slack = abs(sx) * reach_x + abs(sy) * reach_y
            max_rise[r, c] = max(top - ground - slack, 0.0)
