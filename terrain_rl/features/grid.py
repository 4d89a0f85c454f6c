"""The binning of points into a grid: per-cell statistics (:class:`GridStats`) in one compiled pass.

The grid itself, :class:`~terrain_rl.grid.GridSpec`, is a shared type of the core (:mod:`terrain_rl.grid`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import InputError
from ..grid import GridSpec, as_points
from ._binning import bin_kernel, cell_index_kernel


@dataclass
class GridStats:
    """Per-cell statistics of the points binned into a grid.

    Attributes (arrays of the grid's shape unless noted):
        grid: the GridSpec.
        count: int64 number of points per cell.
        mean: (rows, cols, 3) mean x, y, z; NaN where the cell is empty.
        z_min, z_max: lowest and highest z; NaN where empty.
        covariance: (rows, cols, 6) population covariance (divided by n) packed as xx, xy, xz, yy, yz, zz;
            NaN where empty. ``covariance_matrix()`` unpacks it to (rows, cols, 3, 3).
        points_used: points that fell inside the grid.
        points_dropped_nonfinite: rows with NaN/inf coordinates.
        points_outside: finite points outside the grid.
    """

    grid: GridSpec
    count: np.ndarray
    mean: np.ndarray
    z_min: np.ndarray
    z_max: np.ndarray
    covariance: np.ndarray
    points_used: int
    points_dropped_nonfinite: int
    points_outside: int
    points: np.ndarray | None = field(default=None, repr=False)

    def covariance_matrix(self) -> np.ndarray:
        c = self.covariance
        return np.stack([c[..., [0, 1, 2]], c[..., [1, 3, 4]], c[..., [2, 4, 5]]], axis=-2)

    @cached_property
    def cell_index(self) -> np.ndarray:
        """(N,) flat cell index of every binned point (row * cols + col), −1 outside the grid, −2 for NaN/inf
        rows; lets per-point code share the grid's statistics."""
        if self.points is None:
            raise InputError("these statistics were built without their points; pass them to bin_points")
        g = self.grid
        return cell_index_kernel(self.points, g.origin[0], g.origin[1], g.resolution, g.rows, g.cols)


def bin_points(points, grid: GridSpec) -> GridStats:
    """Bin points into ``grid``: per-cell count, mean xyz, min/max z and 3 × 3 covariance.

    One compiled pass, with sums taken relative to each cell's first point (shifted-data covariance), so offsets
    of 10^6 m (projected LAS coordinates) cost no precision. Rows with NaN/inf are dropped and counted. Raises
    ``InputError`` for an empty cloud or when no point lies inside the grid.
    """
    if not isinstance(grid, GridSpec):
        raise InputError(f"grid must be a GridSpec, got {type(grid).__name__}")
    array = np.ascontiguousarray(as_points(points))
    if array.shape[0] == 0:
        raise InputError("the point cloud is empty: there is nothing to bin")
    rows, cols = grid.shape
    count, mean, z_min, z_max, cov, dropped, outside = bin_kernel(
        array, grid.origin[0], grid.origin[1], grid.resolution, rows, cols
    )
    used = array.shape[0] - dropped - outside
    if dropped == array.shape[0]:
        raise InputError(f"all {dropped} points have NaN or infinite coordinates: there is nothing to bin")
    if used == 0:
        raise InputError(
            f"none of the {array.shape[0] - dropped} finite points lies inside the grid "
            f"x {grid.extent[0]:g} … {grid.extent[1]:g}, y {grid.extent[2]:g} … {grid.extent[3]:g}; "
            "check the grid origin and resolution, or build it with GridSpec.covering(points)"
        )
    return GridStats(
        grid=grid,
        count=count.reshape(rows, cols),
        mean=mean.reshape(rows, cols, 3),
        z_min=z_min.reshape(rows, cols),
        z_max=z_max.reshape(rows, cols),
        covariance=cov.reshape(rows, cols, 6),
        points_used=int(used),
        points_dropped_nonfinite=int(dropped),
        points_outside=int(outside),
        points=array,
    )
