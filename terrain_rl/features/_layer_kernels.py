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
