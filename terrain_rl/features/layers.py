"""Feature layers of a binned cloud: roughness, saliencies, slope, continuity, steps and hole filling.

All functions take grid-shaped arrays (rows = y, cols = x) where NaN means unknown, and return the same.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ._eigen_kernel import CELL_EIGEN_LAYERS, cell_eigen_kernel
from ._layer_kernels import fill_holes_kernel, gradient_kernel, height_steps_kernel, plane_steps_kernel
from .grid import GridStats

#: The paper: PCA is unstable in bins with too few points (its edge spikes); below this, roughness is NaN.
DEFAULT_MIN_POINTS = 5
#: A cell's PCA plane is used for the plane-removed step only where its points spread at least side / this
#: across their main direction (√λ1): a uniformly covered cell spreads side / √12 ≈ side / 3.5.
PLANE_SPREAD = 8.0
#: Points from which a cell's own plane gives its slope alone (fewer: checked against its neighbours' heights).
PLANE_POINTS = 10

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


def plane_steps(height, mean_x, mean_y, z_max, normals, grid) -> dict[str, np.ndarray]:
    """The step test with the local slope removed, and the small-obstacle test on each cell's highest point.

    * ``step_plane``: the largest height step down to a known 8-neighbour after removing the local plane (a step
      is flagged on the cell on top), each pair judged with both cells' PCA planes (the smaller residual counts;
      see the kernel). On a smooth ramp
      it is zero at any cell size, where the paper's continuity is the ramp's rise per cell.
    * ``max_rise``: how far the cell's highest point rises above the ground its neighbours' planes predict
      at the cell, less what the flattest plane itself climbs inside the cell: a rock whose points share a
      cell with ground points, hidden from the mean, shows here.

    ``normals`` is the (normal_x, normal_y, normal_z) triple of grids; NaN cells are unknown.
    """
    h = _grid(height, "height")
    arrays = [_grid(a, name) for a, name in ((mean_x, "mean_x"), (mean_y, "mean_y"), (z_max, "z_max"))]
    nx, ny, nz = (_grid(n, "normal") for n in normals)
    step_plane, max_rise = np.empty_like(h), np.empty_like(h)
    plane_steps_kernel(h, *arrays, nx, ny, nz, float(grid.origin[0]), float(grid.origin[1]),
                       float(grid.resolution), step_plane, max_rise)
    return {"step_plane": step_plane, "max_rise": max_rise}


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
    ``continuity``/``step_up``/``drop`` (on measured heights), ``step_plane``/``max_rise`` (the step with
    the local plane removed, and the rise of the highest point; :func:`plane_steps`), ``gradient``
    (|∇h| of the elevation) and ``surface_slope`` (rad: the cell's PCA slope where at least
    :data:`PLANE_POINTS` points spread in two directions, else the gentler of it and arctan of the measured
    heights' gradient).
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
    # a cell's points fix its plane only if they spread in two directions: along one scan line they fix a line,
    # and the normal about it is noise (λ1 of a uniformly covered cell is side² / 12; one line gives ≈ 0)
    spread = layers["lambda1"] >= (stats.grid.resolution / PLANE_SPREAD) ** 2
    normals = tuple(np.where(spread, layers[name], np.nan) for name in ("normal_x", "normal_y", "normal_z"))
    layers.update(plane_steps(measured, stats.mean[..., 0], stats.mean[..., 1], stats.z_max, normals, stats.grid))
    if fill:
        elevation, filled = fill_holes(measured)
    else:
        elevation, filled = measured, np.zeros(shape, dtype=bool)
    layers["elevation"] = elevation
    layers["filled"] = filled.astype(np.float64)
    layers["gradient"] = gradient_magnitude(elevation, stats.grid.resolution)
    # the surface's tilt: the cell's own plane where enough points fix one; with a few noisy points that plane
    # tilts at random, so there the gentler of it and the gradient between the cells' mean heights
    between = np.arctan(gradient_magnitude(measured, stats.grid.resolution))
    own = np.where(spread, layers["slope"], np.nan)
    gentler = np.where(np.isnan(own), between, np.where(np.isnan(between), own, np.minimum(own, between)))
    layers["surface_slope"] = np.where(spread & (stats.count >= PLANE_POINTS), own, gentler)
    return layers
