"""Per-cell classifier features, derived from :func:`~terrain_rl.features.layers.grid_features` layers: the
same code path cost maps use, so a classifier sees a cell as the cost map does.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter, minimum_filter, uniform_filter

from ..errors import InputError
from ..grid import GridSpec
from .eigen import saliencies
from .grid import bin_points
from .layers import grid_features
from .table import FeatureTable

#: Per-cell features derived from ``grid_features`` layers, in column order.
CELL_FEATURES = ("cell:log_roughness", "cell:linear", "cell:surface", "cell:scatter", "cell:slope",
                 "cell:continuity", "cell:step_up", "cell:drop", "cell:z_range", "cell:gradient",
                 "cell:relief@3", "cell:relief@7", "cell:relief@11", "cell:rise@5", "cell:fall@5", "cell:empty@5",
                 "cell:slope@7", "cell:grade@7", "cell:grade@11")

#: Context windows (cells) of the neighbourhood features: local relief, rise/fall, emptiness and slope.
CONTEXT_WINDOWS = {"relief": (3, 7, 11), "step": 5, "empty": 5, "slope": 7, "grade": (7, 11)}
#: Cells either side of a cell that its context features read: half the widest window.
CONTEXT_REACH_CELLS = max(max(sizes) if isinstance(sizes, tuple) else sizes for sizes in CONTEXT_WINDOWS.values()) // 2

#: λ floor (m²) inside logs, well below a LIDAR's range noise squared, so a perfect plane is finite.
LOG_FLOOR = 1e-8


def cell_feature_table(layers: dict, mask=None) -> FeatureTable:
    """Per-cell classifier features (:data:`CELL_FEATURES`) from ``grid_features`` layers, one row per cell.

    Rows are the grid's cells in row-major order (or those selected by the boolean grid ``mask``). Cells with
    too few points for PCA have NaN eigen features; cells without a known neighbour have NaN continuity.
    """
    missing = [k for k in ("lambda0", "lambda1", "lambda2", "slope", "continuity", "step_up", "drop", "z_min",
                           "z_max", "gradient") if k not in layers]
    if missing:
        raise InputError(f"cell features need the grid_features layers {missing}; compute them with "
                         "terrain_rl.features.grid_features(stats)")
    lam0 = np.asarray(layers["lambda0"], dtype=np.float64)
    lam1 = np.asarray(layers["lambda1"], dtype=np.float64)
    lam2 = np.asarray(layers["lambda2"], dtype=np.float64)
    salient = saliencies(np.stack([lam0, lam1, lam2], axis=-1), normalize=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        columns = (
            np.log10(np.maximum(lam2, 0.0) + LOG_FLOOR),
            salient["linear"],
            salient["surface"],
            salient["scatter"],
            layers["slope"],
            layers["continuity"],
            layers["step_up"],
            layers["drop"],
            np.asarray(layers["z_max"]) - np.asarray(layers["z_min"]),
            layers["gradient"],
        )
        columns = columns + _context_columns(layers)
    values = np.stack([np.asarray(c, dtype=np.float64) for c in columns], axis=-1)
    values = values.reshape(-1, len(CELL_FEATURES))
    if mask is not None:
        values = values[np.asarray(mask, dtype=bool).ravel()]
    return FeatureTable(values, CELL_FEATURES)


def _window_mean(values, size):
    """NaN-aware mean over a size × size window (NaN where the window holds no known value)."""
    known = np.isfinite(values)
    total = uniform_filter(np.where(known, values, 0.0), size=size, mode="constant")
    count = uniform_filter(known.astype(np.float64), size=size, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 1e-9, total / np.maximum(count, 1e-12), np.nan), count


def _context_columns(layers) -> tuple:
    """Neighbourhood context of each cell: what a ditch rim, a rock's shadow or a slope look like around it.

    ``relief@w``: height above the mean of the w × w window; ``rise@5``/``fall@5``: highest rise / deepest
    fall to any cell of the 5 × 5 window; ``grade@w``: arctan of the mean height gradient over the w × w
    window (rad, the rover-scale slope); ``empty@5``: share of the window without points (occlusion
    shadows behind rocks and inside ditches); ``slope@7``: mean surface slope over the 7 × 7 window (rad).
    """
    h = np.asarray(layers["measured_elevation"] if "measured_elevation" in layers else layers["elevation"],
                   dtype=np.float64)
    known = np.isfinite(h)
    out = []
    for size in CONTEXT_WINDOWS["relief"]:
        mean, _ = _window_mean(h, size)
        out.append(np.where(known, h - mean, np.nan))
    size = CONTEXT_WINDOWS["step"]
    high = maximum_filter(np.where(known, h, -np.inf), size=size, mode="constant", cval=-np.inf)
    low = minimum_filter(np.where(known, h, np.inf), size=size, mode="constant", cval=np.inf)
    out.append(np.where(known, high - h, np.nan))
    out.append(np.where(known, h - low, np.nan))
    _, count = _window_mean(h, CONTEXT_WINDOWS["empty"])
    out.append(np.where(known, 1.0 - count, np.nan))
    slope, _ = _window_mean(np.asarray(layers["slope"], dtype=np.float64), CONTEXT_WINDOWS["slope"])
    out.append(np.where(known, slope, np.nan))
    for size in CONTEXT_WINDOWS["grade"]:
        grade, _ = _window_mean(np.asarray(layers["gradient"], dtype=np.float64), size)
        out.append(np.where(known, np.arctan(grade), np.nan))
    return tuple(out)


def cell_features_of_points(points, grid: GridSpec) -> FeatureTable:
    """The :data:`CELL_FEATURES` of each point's cell in ``grid`` (NaN outside it), by the cost maps' path."""
    stats = bin_points(points, grid)
    cells = cell_feature_table(grid_features(stats, fill=False))
    out = np.full((points.shape[0], len(CELL_FEATURES)), np.nan)
    inside = stats.cell_index >= 0
    out[inside] = cells.values[stats.cell_index[inside]]
    return FeatureTable(out, CELL_FEATURES)
