"""Feature layers of a binned cloud: roughness, saliencies, slope, continuity, steps and hole filling.

All functions take grid-shaped arrays (rows = y, cols = x) where NaN means unknown, and return the same.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .eigen import eigh3_packed, saliencies, slope_from_normal
from .grid import GridStats

#: The paper: PCA is unstable in bins with too few points (its edge spikes); below this, roughness is NaN.
DEFAULT_MIN_POINTS = 5

_NEIGHBOURS = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


def _shifted(values: np.ndarray, dr: int, dc: int) -> np.ndarray:
    """values[r + dr, c + dc] at [r, c], NaN past the border."""
    out = np.full_like(values, np.nan)
    rows, cols = values.shape
    src_r = slice(max(dr, 0), rows + min(dr, 0))
    dst_r = slice(max(-dr, 0), rows + min(-dr, 0))
    src_c = slice(max(dc, 0), cols + min(dc, 0))
    dst_c = slice(max(-dc, 0), cols + min(-dc, 0))
    out[dst_r, dst_c] = values[src_r, src_c]
    return out


def height_steps(height) -> dict[str, np.ndarray]:
    """The paper's continuity metric and its signed parts, over the 8 neighbours.

    * ``step_up``: the largest rise from the cell to a neighbour (≥ 0);
    * ``drop``: the largest fall from the cell to a neighbour (≥ 0);
    * ``continuity``: the largest absolute height difference, max(step_up, drop).

    An unknown neighbour (NaN height) is *excluded*: it is neither a zero gradient, which would hide a cliff
    behind a shadow, nor a step, which would make every scan edge an obstacle. A known cell whose eight
    neighbours are all unknown has NaN (unknown) continuity; unknown cells stay NaN.
    """
    h = np.asarray(height, dtype=np.float64)
    if h.ndim != 2:
        raise InputError(f"height must be a 2-D grid, got shape {h.shape}")
    rows, cols = h.shape
    padded = np.full((rows + 2, cols + 2), np.nan)
    padded[1:-1, 1:-1] = h
    neighbours = np.stack(
        [padded[1 + dr: 1 + dr + rows, 1 + dc: 1 + dc + cols] for dr, dc in _NEIGHBOURS]
    )
    diff = neighbours - h[None]
    known = np.isfinite(diff)
    any_known = known.any(axis=0)
    rise = np.where(known, diff, -np.inf).max(axis=0)
    fall = np.where(known, -diff, -np.inf).max(axis=0)
    step_up = np.where(any_known, np.maximum(rise, 0.0), np.nan)
    drop = np.where(any_known, np.maximum(fall, 0.0), np.nan)
    continuity = np.where(any_known, np.maximum(step_up, drop), np.nan)
    return {"continuity": continuity, "step_up": step_up, "drop": drop}


def gradient_magnitude(height, resolution: float) -> np.ndarray:
    """|∇h| (rise over run) by central differences where both neighbours are known, one-sided otherwise."""
    h = np.asarray(height, dtype=np.float64)

    def axis_derivative(forward, backward):
        central = (forward - backward) / (2.0 * resolution)
        one_fwd = (forward - h) / resolution
        one_bwd = (h - backward) / resolution
        return np.where(np.isfinite(central), central, np.where(np.isfinite(one_fwd), one_fwd, one_bwd))

    gx = axis_derivative(_shifted(h, 0, 1), _shifted(h, 0, -1))
    gy = axis_derivative(_shifted(h, 1, 0), _shifted(h, -1, 0))
    magnitude = np.hypot(gx, gy)
    return np.where(np.isfinite(h), magnitude, np.nan)


def _interpolate_along_rows(values: np.ndarray):
    """Linear interpolation of NaN gaps within each row between the nearest known cells on both sides.

    Returns (interpolated values, span in cells); NaN/inf where a gap is open on one side.
    """
    rows, cols = values.shape
    known = np.isfinite(values)
    idx = np.broadcast_to(np.arange(cols), (rows, cols))
    left = np.maximum.accumulate(np.where(known, idx, -1), axis=1)
    right = np.minimum.accumulate(np.where(known, idx, cols)[:, ::-1], axis=1)[:, ::-1]
    closed = (left >= 0) & (right < cols)
    li = np.clip(left, 0, cols - 1)
    ri = np.clip(right, 0, cols - 1)
    row_idx = np.arange(rows)[:, None]
    vl = values[row_idx, li]
    vr = values[row_idx, ri]
    span = (ri - li).astype(float)
    t = np.where(span > 0, (idx - li) / np.where(span > 0, span, 1.0), 0.0)
    out = np.where(closed, vl + t * (vr - vl), np.nan)
    return out, np.where(closed, span, np.inf)


def fill_holes(values):
    """The paper's bilinear hole filling: each unknown cell inside known data gets a value.

    An unknown cell is interpolated linearly along its row between the nearest known cells left and right,
    and along its column between those below and above; where both exist they are blended with weights
    inversely proportional to their spans (the nearer support counts more), which is bilinear interpolation
    on a rectangle of support. Gaps open on a side in both directions (past the data's edge) stay NaN: this
    fills, it does not extrapolate. Returns (filled values, filled mask).
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2:
        raise InputError(f"fill_holes needs a 2-D grid, got shape {v.shape}")
    known = np.isfinite(v)
    horizontal, span_h = _interpolate_along_rows(v)
    vertical_t, span_v_t = _interpolate_along_rows(v.T)
    vertical, span_v = vertical_t.T, span_v_t.T
    w_h = np.divide(1.0, span_h, out=np.zeros_like(span_h), where=np.isfinite(horizontal) & (span_h > 0))
    w_v = np.divide(1.0, span_v, out=np.zeros_like(span_v), where=np.isfinite(vertical) & (span_v > 0))
    total = w_h + w_v
    with np.errstate(invalid="ignore"):
        blended = (np.nan_to_num(horizontal) * w_h + np.nan_to_num(vertical) * w_v) / total
    filled_mask = ~known & (total > 0)
    out = np.where(known, v, np.where(filled_mask, blended, np.nan))
    return out, filled_mask


def grid_features(stats: GridStats, min_points: int = DEFAULT_MIN_POINTS,
                  fill: bool = True) -> dict[str, np.ndarray]:
    """All per-cell feature layers of binned points (float64 grids, NaN = unknown).

    Layers: ``elevation`` (mean z, holes filled when ``fill``), ``measured_elevation`` (mean z, unfilled),
    ``filled`` (1 where elevation was interpolated), ``z_min``, ``z_max``, ``certainty`` (point count),
    ``lambda0``/``lambda1``/``lambda2`` (descending covariance eigenvalues), ``roughness`` (λ2, the paper's
    metric), ``scatter``/``linear``/``surface`` (Vandapel's saliencies), ``normal_x/y/z``, ``slope`` (rad),
    ``continuity``/``step_up``/``drop`` (on measured heights) and ``gradient`` (|∇h| of the elevation).
    Eigen features need ``min_points`` points in the cell, else NaN.
    """
    if int(min_points) != min_points or min_points < 3:
        raise InputError(f"min_points must be an integer ≥ 3 (PCA of a plane needs 3 points), got {min_points}")
    count = stats.count
    measured = stats.mean[..., 2].copy()
    eig, normal = eigh3_packed(stats.covariance)
    enough = count >= min_points
    eig[~enough] = np.nan
    normal[~enough] = np.nan
    # Round-off can leave a planar cell's λ2 a hair below zero; a variance is never negative.
    eig = np.where(eig < 0, 0.0, eig)
    layers: dict[str, np.ndarray] = {
        "measured_elevation": measured,
        "z_min": stats.z_min,
        "z_max": stats.z_max,
        "certainty": count.astype(np.float64),
        "lambda0": eig[..., 0],
        "lambda1": eig[..., 1],
        "lambda2": eig[..., 2],
        "roughness": eig[..., 2],
        "normal_x": normal[..., 0],
        "normal_y": normal[..., 1],
        "normal_z": normal[..., 2],
        "slope": slope_from_normal(normal),
    }
    layers.update(saliencies(eig))
    layers.update(height_steps(measured))
    if fill:
        elevation, filled = fill_holes(measured)
    else:
        elevation, filled = measured, np.zeros(measured.shape, dtype=bool)
    layers["elevation"] = elevation
    layers["filled"] = filled.astype(np.float64)
    layers["gradient"] = gradient_magnitude(elevation, stats.grid.resolution)
    return layers
