"""The grid every cost map lives on, and the binning of points into it.

``GridSpec`` follows nav_msgs/OccupancyGrid: ``origin`` is the (x, y) of the lower-left corner of cell (0, 0),
rows follow y and columns follow x, and arrays are row-major with x fastest. Cells are square.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import InputError
from ._binning import bin_kernel, cell_index_kernel, finite_bounds_kernel


def as_points(points, name: str = "points") -> np.ndarray:
    """Validate an (N, 3) array of coordinates and return it as float64 (NaN/inf rows kept)."""
    try:
        array = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric (N, 3) array of x, y, z in metres ({exc})") from exc
    if array.ndim != 2 or array.shape[1] != 3:
        raise InputError(
            f"{name} must have shape (N, 3) (x, y, z in metres), got shape {array.shape}; "
            "stack the coordinates as columns"
        )
    return array


@dataclass(frozen=True)
class GridSpec:
    """A regular grid of square cells.

    Args:
        origin: (x0, y0) in metres, the lower-left corner of cell (0, 0).
        resolution: cell side in metres, > 0.
        shape: (rows, cols); rows follow y, columns follow x.
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self):
        try:
            origin = (float(self.origin[0]), float(self.origin[1]))
            shape = (int(self.shape[0]), int(self.shape[1]))
            resolution = float(self.resolution)
        except (TypeError, ValueError, IndexError) as exc:
            raise InputError(
                "GridSpec needs origin=(x0, y0), resolution=r and shape=(rows, cols)"
            ) from exc
        if len(self.origin) != 2 or len(self.shape) != 2:
            raise InputError("GridSpec needs origin=(x0, y0) and shape=(rows, cols)")
        if not (math.isfinite(origin[0]) and math.isfinite(origin[1])):
            raise InputError(f"grid origin must be finite, got {origin}")
        if not math.isfinite(resolution) or resolution <= 0:
            raise InputError(f"grid resolution must be a positive number of metres, got {self.resolution}")
        if shape[0] != self.shape[0] or shape[1] != self.shape[1] or shape[0] <= 0 or shape[1] <= 0:
            raise InputError(f"grid shape must be two positive integers (rows, cols), got {self.shape}")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "resolution", resolution)

    @classmethod
    def covering(cls, points, cells: int | None = 100, resolution: float | None = None,
                 margin: float = 0.0) -> GridSpec:
        """The grid over a cloud's x-y extent.

        With ``cells`` (the paper's 100 × 100 by default) the grid is ``cells × cells`` square cells whose side
        fits the longer extent, centred on the shorter one. With ``resolution`` instead, the shape follows
        from the extent. NaN/inf points are ignored.
        """
        array = np.ascontiguousarray(as_points(points))
        x_min, x_max, y_min, y_max, n_finite = finite_bounds_kernel(array)
        if n_finite == 0:
            raise InputError("cannot build a grid over an empty cloud (no finite points)")
        lo = np.array([x_min, y_min]) - margin
        hi = np.array([x_max, y_max]) + margin
        extent = hi - lo
        if resolution is not None:
            if not np.isfinite(resolution) or resolution <= 0:
                raise InputError(f"grid resolution must be a positive number of metres, got {resolution}")
            # +1 cell so a point on the upper edge still falls inside.
            cols, rows = (np.floor(extent / resolution).astype(int) + 1).tolist()
            return cls(origin=(lo[0], lo[1]), resolution=resolution, shape=(rows, cols))
        if cells is None or int(cells) != cells or cells <= 0:
            raise InputError(f"the number of cells must be a positive integer, got {cells}")
        side = float(extent.max())
        if side <= 0:
            raise InputError(
                "the cloud has zero x-y extent, so a cells × cells grid is undefined; pass a resolution"
            )
        # Widen by a relative hair so the farthest point lands in the last cell, not one past it.
        res = side / cells * (1.0 + 1e-9)
        center = (lo + hi) / 2.0
        x0, y0 = center - res * cells / 2.0
        return cls(origin=(x0, y0), resolution=res, shape=(int(cells), int(cells)))

    @property
    def rows(self) -> int:
        return self.shape[0]

    @property
    def cols(self) -> int:
        return self.shape[1]

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) in metres, as matplotlib's ``extent`` with ``origin="lower"``."""
        x0, y0 = self.origin
        return (x0, x0 + self.cols * self.resolution, y0, y0 + self.rows * self.resolution)

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """x of each column's centre and y of each row's centre."""
        x = self.origin[0] + (np.arange(self.cols) + 0.5) * self.resolution
        y = self.origin[1] + (np.arange(self.rows) + 0.5) * self.resolution
        return x, y

    def world_to_cell(self, x, y):
        """(row, col) integer indices of world coordinates, and a mask of those inside the grid."""
        col = np.floor((np.asarray(x, dtype=float) - self.origin[0]) / self.resolution)
        row = np.floor((np.asarray(y, dtype=float) - self.origin[1]) / self.resolution)
        with np.errstate(invalid="ignore"):
            inside = (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)
        row = np.where(inside, row, 0).astype(np.intp)
        col = np.where(inside, col, 0).astype(np.intp)
        return row, col, inside

    def cell_to_world(self, row, col):
        """World (x, y) of cell centres."""
        x = self.origin[0] + (np.asarray(col, dtype=float) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(row, dtype=float) + 0.5) * self.resolution
        return x, y

    def contains(self, x, y) -> np.ndarray:
        return self.world_to_cell(x, y)[2]

    def to_dict(self) -> dict:
        return {"origin": list(self.origin), "resolution": self.resolution, "shape": list(self.shape)}

    @classmethod
    def from_dict(cls, data: dict) -> GridSpec:
        return cls(origin=tuple(data["origin"]), resolution=data["resolution"], shape=tuple(data["shape"]))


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
