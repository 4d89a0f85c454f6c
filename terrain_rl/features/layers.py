"""Feature layers of a binned cloud: roughness, saliencies, slope, continuity, steps and hole filling.

All functions take grid-shaped arrays (rows = y, cols = x) where NaN means unknown, and return the same.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ._eigen_kernel import CELL_EIGEN_LAYERS, cell_eigen_kernel
from ._layer_kernels import fill_holes_kernel, gradient_kernel, height_steps_kernel
from .grid import GridStats

#: The paper: PCA is unstable in bins with too few points (its edge spikes); below this, roughness is NaN.
DEFAULT_MIN_POINTS = 5

def _grid(values, name: str) -> np.ndarray:
    array = np.ascontiguousarray(values, dtype=np.float64)
    if array.ndim != 2:
        raise InputError(f"{name} must be a 2-D grid, got shape {array.shape}")
    return array


def height_steps(height) -> dict[str, np.ndarray]:
    """The paper's continuity metric and its signed parts, over the 8 neighbours.

    * ``step_up``: the largest rise from the cell to a neighbour (≥ 0);
    * ``drop``: the largest fall from the cell to a neighbour (≥ 0);
    * ``continuity``: the largest absolute height difference, max(step_up, drop).

    An unknown neighbour (NaN height, or past the border) is *excluded*: it is neither a zero gradient,
    which would hide a cliff behind a shadow, nor a step, which would make every scan edge an obstacle.
    A known cell whose eight neighbours are all unknown has NaN (unknown) continuity; unknown cells stay NaN.
    """
    h = _grid(height, "height")
    continuity, step_up, drop = np.empty_like(h), np.empty_like(h), np.empty_like(h)
    height_steps_kernel(h, continuity, step_up, drop)
    return {"continuity": continuity, "step_up": step_up, "drop": drop}


def gradient_magnitude(height, resolution: float) -> np.ndarray:
    """|∇h| (rise over run) by central differences where both neighbours are known, one-sided otherwise."""
    h = _grid(height, "height")
    out = np.empty_like(h)
    gradient_kernel(h, float(resolution), out)
    return out


def fill_holes(values):
    """The paper's bilinear hole filling: each unknown cell inside known data gets a value.

    An unknown cell is interpolated linearly along its row between the nearest known cells left and right,
    and along its column between those below and above; where both exist they are blended with weights
    inversely proportional to their spans (the nearer support counts more), which reproduces a plane exactly.
    Gaps open on a side in both directions (past the data's edge) stay NaN: this fills, it does not
    extrapolate. Returns (filled values, filled mask).
    """
    v = _grid(values, "fill_holes input")
    filled = np.empty_like(v)
    mask = np.empty(v.shape, dtype=np.bool_)
    fill_holes_kernel(v, filled, mask)
    return filled, mask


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
    count = stats.count.reshape(-1)
    size = count.size
    eigen = np.empty((len(CELL_EIGEN_LAYERS), size))
    cell_eigen_kernel(count, stats.covariance.reshape(size, 6), int(min_points), eigen)
    shape = stats.grid.shape
    layers: dict[str, np.ndarray] = {name: eigen[i].reshape(shape) for i, name in enumerate(CELL_EIGEN_LAYERS)}
    layers["roughness"] = layers["lambda2"]
    measured = np.ascontiguousarray(stats.mean[..., 2])
    layers["measured_elevation"] = measured
    layers["z_min"] = stats.z_min
    layers["z_max"] = stats.z_max
    layers["certainty"] = stats.count.astype(np.float64)
    layers.update(height_steps(measured))
    if fill:
        elevation, filled = fill_holes(measured)
    else:
        elevation, filled = measured, np.zeros(shape, dtype=bool)
    layers["elevation"] = elevation
    layers["filled"] = filled.astype(np.float64)
    layers["gradient"] = gradient_magnitude(elevation, stats.grid.resolution)
    return layers
