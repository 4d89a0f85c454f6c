"""The grid every cost map lives on: :class:`GridSpec`, and the validation of (N, 3) point arrays.

``GridSpec`` follows nav_msgs/OccupancyGrid: ``origin`` is the (x, y) of the lower-left corner of cell (0, 0),
rows follow y and columns follow x, and arrays are row-major with x fastest. Cells are square.

A shared type at the bottom of the house: the simulator's terrains, the feature layers, cost maps, planners
and environments all use it, so it imports nothing of terrain_rl but the errors. The binning of points into a
grid (``GridStats``, ``bin_points``) is a feature stage and lives in :mod:`terrain_rl.features.grid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .errors import InputError

#: The most cells a cost map or world map is built on unless the caller raises it (``--max-cells``): 10 M
#: cells, about 4 GiB at the peak of a cost-map build and 8 GiB for a world map's (measured: 420 and 800 bytes
#: a cell).
MAX_CELLS = 10_000_000
#: How far beyond a trimmed extent's quantiles the grid still reaches, as a share of their span.
TRIM_SLACK = 0.1
#: The widest x-y span, in metres, a grid may be sized from: a tenth of the Earth's circumference. A cloud wider
#: than that holds corrupt coordinates or is in the wrong units, and its squared offsets overflow the features.
MAX_EXTENT_M = 4e6
#: Peak bytes a cell of each build takes (tracemalloc over a 1000 × 1000 build), for the refusal's estimate.
COSTMAP_BYTES_PER_CELL = 420
WORLD_MAP_BYTES_PER_CELL = 800


def check_grid_size(shape, *, max_cells: int | None = MAX_CELLS, bytes_per_cell: int = COSTMAP_BYTES_PER_CELL,
                    what: str = "cost map") -> None:
    """Refuse, before anything is allocated, a grid of more than ``max_cells`` cells (``None``: no limit)."""
    if max_cells is None:
        return
    rows, cols = int(shape[0]), int(shape[1])
    cells = rows * cols
    if cells > max_cells:
        gib = cells * bytes_per_cell / 2**30
        raise InputError(f"a {rows} × {cols} {what} is {cells / 1e6:.3g} M cells (about {gib:.3g} GiB to build), "
                         f"above the limit of {max_cells / 1e6:.3g} M; use larger cells (--resolution, fewer "
                         "--cells), a smaller area (--bounds), or raise the limit (--max-cells N)")


# Compiled like the binning kernels (features/_binning.py): one pass over the cloud, no temporaries.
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
def cell_box_kernel(points, x0, y0, resolution, rows, cols):
    """(finite count, row min, row max, col min, col max) of the cells ``floor((x − x0) / resolution)``,
    ``floor((y − y0) / resolution)`` of the finite rows that fall inside a rows × cols grid; row max < row min
    when none does. One pass, where masks over the (N, 3) array cost as much as reading a tile."""
    n_finite = 0
    r0 = rows
    r1 = -1
    c0 = cols
    c1 = -1
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(points[i, 2])):
            continue
        n_finite += 1
        c = math.floor((x - x0) / resolution)
        r = math.floor((y - y0) / resolution)
        if 0 <= c < cols and 0 <= r < rows:
            r0 = min(r0, r)
            r1 = max(r1, r)
            c0 = min(c0, c)
            c1 = max(c1, c)
    return n_finite, r0, r1, c0, c1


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
                 margin: float = 0.0, *, trim: float = 0.0, max_cells: int | None = None,
                 what: str = "cost map") -> GridSpec:
        """The grid over a cloud's x-y extent.

        With ``cells`` (the paper's 100 × 100 by default) the grid is ``cells × cells`` square cells whose side
        fits the longer extent, centred on the shorter one. With ``resolution`` instead, the shape follows
        from the extent. NaN/inf points are ignored. ``trim`` (e.g. 0.001) takes the extent from the
        ``trim`` … ``1 − trim`` quantiles of x and of y, widened by :data:`TRIM_SLACK` of their span (never
        past the extremes), so that a few outliers do not stretch the grid while the cloud's own edge stays in
        (the points left outside are counted as outside by the binning). With
        ``max_cells``, a resolution that would give more cells is refused before anything is allocated (the
        error names the grid as ``what``).
        """
        array = np.ascontiguousarray(as_points(points))
        x_min, x_max, y_min, y_max, n_finite = finite_bounds_kernel(array)
        if n_finite == 0:
            raise InputError("cannot build a grid over an empty cloud (no finite points)")
        if not 0.0 <= trim < 0.5:
            raise InputError(f"trim must be a fraction in [0, 0.5), got {trim!r}")
        if trim > 0:
            # The quantiles find the bulk; widened by a tenth of its span (never past the extremes) they keep
            # the genuine edge of the cloud and leave out only points far from it.
            finite = array[np.isfinite(array).all(axis=1)]
            low, high = np.quantile(finite[:, :2], [trim, 1.0 - trim], axis=0)
            slack = TRIM_SLACK * (high - low)
            x_min, y_min = np.maximum([x_min, y_min], low - slack)
            x_max, y_max = np.minimum([x_max, y_max], high + slack)
        lo = np.array([x_min, y_min]) - margin
        hi = np.array([x_max, y_max]) + margin
        extent = hi - lo
        if not np.isfinite(extent).all() or extent.max() > MAX_EXTENT_M:
            raise InputError(f"the cloud spans {extent[0]:.3g} m × {extent[1]:.3g} m in x-y, more than any survey "
                             f"({MAX_EXTENT_M:.0e} m): some coordinates are corrupt or in the wrong units; leave the "
                             "outliers out of the extent (GridSpec.covering(points, trim=0.001), as `terrain-rl "
                             "costmap` does unless --full-extent), give the grid or its --bounds, or check the file's "
                             "scale and units")
        if resolution is not None:
            if not np.isfinite(resolution) or resolution <= 0:
                raise InputError(f"grid resolution must be a positive number of metres, got {resolution}")
            # +1 cell so a point on the upper edge still falls inside.
            cols, rows = (np.floor(extent / resolution) + 1).tolist()
            check_grid_size((rows, cols), max_cells=max_cells, what=what)
            return cls(origin=(lo[0], lo[1]), resolution=resolution, shape=(int(rows), int(cols)))
        if cells is None or int(cells) != cells or cells <= 0:
            raise InputError(f"the number of cells must be a positive integer, got {cells}")
        check_grid_size((cells, cells), max_cells=max_cells, what=what)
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
        """(row, col) integer indices of world coordinates, and a mask of those inside the grid. Points outside
        (or NaN) get index (0, 0), so ``layer[row, col]`` is always a valid lookup to combine with the mask."""
        col = np.floor((np.asarray(x, dtype=float) - self.origin[0]) / self.resolution)
        row = np.floor((np.asarray(y, dtype=float) - self.origin[1]) / self.resolution)
        with np.errstate(invalid="ignore"):
            inside = (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)
        row = np.where(inside, row, 0).astype(np.intp)
        col = np.where(inside, col, 0).astype(np.intp)
        return row, col, inside

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """The (row, col) of one point, as :meth:`world_to_cell` finds it, or None outside the grid (or NaN):
        without NumPy's per-call overhead, for callers that look up one position at a time."""
        col = math.floor((x - self.origin[0]) / self.resolution) if math.isfinite(x) else -1
        row = math.floor((y - self.origin[1]) / self.resolution) if math.isfinite(y) else -1
        return (row, col) if 0 <= row < self.rows and 0 <= col < self.cols else None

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
