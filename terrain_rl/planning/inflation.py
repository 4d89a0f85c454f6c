"""Footprint inflation exactly as Nav2's ``InflationLayer``.

Nav2 (``nav2_costmap_2d/inflation_layer.hpp`` / ``.cpp``), checked against its sources:

* every ``LETHAL_OBSTACLE`` (254) cell of the master grid is a source; ``d`` is the Euclidean distance in cells
  between cell centres to the nearest source;
* ``computeCost(d)``: 254 if ``d == 0``; 253 (``INSCRIBED_INFLATED_OBSTACLE``) if ``d · resolution ≤
  inscribed_radius``; otherwise ``(unsigned char)(252 · exp(−cost_scaling_factor · (d · resolution −
  inscribed_radius)))`` (truncated, not rounded);
* only cells with ``d ≤ cell_inflation_radius = ceil(inflation_radius / resolution)`` are touched;
* a touched cell becomes ``max(old, cost)``, except that a ``NO_INFORMATION`` (255) cell becomes ``cost`` only
  when ``cost ≥ 253`` (or ``cost > 0`` with ``inflate_unknown``) and otherwise stays unknown.

The same rule works on float cost (:meth:`Inflation.inflate`, what the planner uses): lethal cells and cells
within the inscribed radius are blocked, and within ``inflation_radius`` a cell's cost (0 … 1) becomes
``max(cost, exp(−cost_scaling_factor · (d · resolution − inscribed_radius)))``, the decay that Nav2 scales by 252
and truncates. The uint8 form (:meth:`Inflation.apply`) is that decay written as Nav2 writes it, for the
costmap_2d export.

Parameter names are Nav2's: ``inflation_radius`` (default 0.55 m), ``cost_scaling_factor`` (default 10.0),
``inflate_unknown`` (default false); ``inscribed_radius`` comes from the footprint (here a
:class:`~terrain_rl.rover.RoverProfile`).

One deliberate difference: Nav2 finds the nearest source with a wavefront over the grid, which in rare
configurations settles on a source slightly farther than the true nearest one; this module uses the exact
Euclidean distance transform (what ``scipy.ndimage.distance_transform_edt`` gives, computed within the
inflation radius of the lethal cells only), i.e. the distance Nav2 intends.
``exp`` may differ from glibc's by an ulp, which can move a truncated cost by one only when the product lands
exactly on an integer.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numba
import numpy as np

from ..errors import InputError
from ..rover import K10, RoverProfile
from .costvalues import FREE_SPACE, INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION


@numba.njit(cache=True, nogil=True)
def bounded_distance_kernel(lethal, reach, out):
    """Euclidean distance in cells (between centres) from every cell to the nearest ``lethal`` one, written
    where it is at most ``reach`` and ``inf`` elsewhere: the distance transform the inflation reads, computed
    around the lethal cells only. The nearest lethal cell of a free cell always has a free 8-neighbour (the
    neighbour one step towards the free cell is strictly nearer to it), so only those border cells are stamped
    from. Equal to ``scipy.ndimage.distance_transform_edt(~lethal)`` within the reach (the same ``sqrt`` of the
    same whole number)."""
    rows, cols = lethal.shape
    out[:] = np.inf
    limit = reach * reach
    for r in range(rows):
        for c in range(cols):
            if not lethal[r, c]:
                continue
            out[r, c] = 0.0
            border = False
            for dr in range(-1, 2):
                for dc in range(-1, 2):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < rows and 0 <= cc < cols and not lethal[rr, cc]:
                        border = True
            if not border:
                continue
            for rr in range(max(r - reach, 0), min(r + reach + 1, rows)):
                di = rr - r
                for cc in range(max(c - reach, 0), min(c + reach + 1, cols)):
                    dj = cc - c
                    squared = di * di + dj * dj
                    if squared <= limit:
                        d = math.sqrt(squared)
                        if d < out[rr, cc]:
                            out[rr, cc] = d


@dataclass(frozen=True)
class Inflation:
    """Nav2 inflation-layer parameters.

    Args:
        inflation_radius: m, how far from a lethal cell costs are raised (Nav2 default 0.55).
        cost_scaling_factor: 1/m, the exponential decay rate beyond the inscribed radius (Nav2 default 10).
        inscribed_radius: m, the footprint's inscribed radius; default the K10 rover's (0.45).
        inflate_unknown: also raise unknown cells (Nav2's ``inflate_unknown``).
    """

    inflation_radius: float = 0.55
    cost_scaling_factor: float = 10.0
    inscribed_radius: float = K10.inscribed_radius
    inflate_unknown: bool = False

    def __post_init__(self):
        for name in ("inflation_radius", "cost_scaling_factor", "inscribed_radius"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise InputError(f"Inflation.{name} must be a finite number ≥ 0, got {value!r}")

    @classmethod
    def from_rover(cls, rover: RoverProfile = K10, inflation_radius: float | None = None,
                   cost_scaling_factor: float = 10.0, inflate_unknown: bool = False) -> Inflation:
        """Inflation for a rover's footprint: the inscribed radius is the rover's; ``inflation_radius``
        defaults to its circumscribed radius, so every cell where the footprint could touch an obstacle
        carries a cost (Nav2's tuning advice)."""
        if not isinstance(rover, RoverProfile):
            raise InputError(f"rover must be a RoverProfile, got {type(rover).__name__}")
        radius = rover.circumscribed_radius if inflation_radius is None else inflation_radius
        return cls(inflation_radius=radius, cost_scaling_factor=cost_scaling_factor,
                   inscribed_radius=rover.inscribed_radius, inflate_unknown=inflate_unknown)

    def cell_inflation_radius(self, resolution: float) -> int:
        """Nav2's ``cellDistance(inflation_radius)``: ``ceil(radius / resolution)`` cells."""
        return int(max(0.0, math.ceil(self.inflation_radius / resolution)))

    def decay(self, distance_cells, resolution: float) -> np.ndarray:
        """The inflation cost on the cost map's 0 … 1 scale for distances in cells (array-valued, float64):
        ``exp(−cost_scaling_factor · (d · resolution − inscribed_radius))``, at most 1 (so 1 within the
        inscribed radius). The reach (``inflation_radius``) is the caller's: see :meth:`inflate`."""
        metres = np.asarray(distance_cells, dtype=np.float64) * resolution
        with np.errstate(over="ignore"):
            factor = np.exp(-1.0 * self.cost_scaling_factor * (metres - self.inscribed_radius))
        return np.minimum(factor, 1.0)

    def compute_cost(self, distance_cells, resolution: float) -> np.ndarray:
        """Nav2's ``computeCost`` for distances in cells (array-valued), as uint8: :meth:`decay` × 252 truncated,
        253 within the inscribed radius, 254 at distance 0."""
        d = np.asarray(distance_cells, dtype=np.float64)
        decayed = np.trunc((INSCRIBED_INFLATED_OBSTACLE - 1) * self.decay(d, resolution))
        cost = np.where(d * resolution <= self.inscribed_radius, INSCRIBED_INFLATED_OBSTACLE, decayed)
        cost = np.where(d == 0, LETHAL_OBSTACLE, cost)
        return cost.astype(np.uint8)

    def _reach(self, lethal: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
        """(distance in cells to the nearest lethal cell, the cells within ``inflation_radius`` of one); the
        distance is exact within that reach and ``inf`` beyond it, where nothing reads it."""
        distance = np.empty(lethal.shape)
        bounded_distance_kernel(np.ascontiguousarray(lethal, dtype=np.bool_),
                                self.cell_inflation_radius(resolution), distance)
        return distance, np.isfinite(distance)

    def inflation_costs(self, lethal: np.ndarray, resolution: float) -> np.ndarray:
        """The inflation layer's own costs (uint8, 0 where no lethal cell is within reach)."""
        lethal = np.asarray(lethal, dtype=bool)
        out = np.zeros(lethal.shape, dtype=np.uint8)
        if not lethal.any():
            return out
        distance, reach = self._reach(lethal, resolution)
        out[reach] = self.compute_cost(distance[reach], resolution)
        return out

    def inflate(self, cost, lethal, resolution: float, *, unknown=None) -> tuple[np.ndarray, np.ndarray]:
        """Inflate a float cost grid (0 free … 1 worst) around its ``lethal`` cells: Nav2's rule on float cost.

        Args:
            cost: 2-D costs; NaN allowed (an unknown cell's cost).
            lethal: the lethal cells (bool, same shape).
            resolution: metres per cell.
            unknown: the unknown cells (bool); default where ``cost`` is NaN.

        Returns ``(cost, blocked)``, a new float64 array and a bool mask. ``blocked`` holds the lethal cells and
        every cell within the inscribed radius of one (Nav2's 254 and 253). Elsewhere within
        ``inflation_radius`` of a lethal cell the cost becomes ``max(cost, decay(d))`` (:meth:`decay`; d the
        Euclidean distance between cell centres to the nearest lethal cell), on an unknown cell only with
        ``inflate_unknown`` (a NaN cost then becomes the decay). Cells out of reach keep their cost.
        """
        cost = np.array(cost, dtype=np.float64)
        lethal = np.asarray(lethal, dtype=bool)
        if cost.ndim != 2 or lethal.shape != cost.shape:
            raise InputError(f"inflation needs a 2-D cost grid and a lethal mask of its shape, got {cost.shape} "
                             f"and {lethal.shape}")
        if not math.isfinite(resolution) or resolution <= 0:
            raise InputError(f"resolution must be a positive number of metres, got {resolution}")
        unknown = np.isnan(cost) if unknown is None else np.asarray(unknown, dtype=bool)
        blocked = lethal.copy()
        if not lethal.any():
            return cost, blocked
        distance, reach = self._reach(lethal, resolution)
        blocked |= reach & (distance * resolution <= self.inscribed_radius)
        raised = reach & ~blocked
        if not self.inflate_unknown:
            raised &= ~unknown
        cost[raised] = np.fmax(cost[raised], self.decay(distance[raised], resolution))
        return cost, blocked

    def apply(self, values: np.ndarray, resolution: float) -> np.ndarray:
        """Inflate a costmap_2d uint8 array (a new array) with Nav2's update rule."""
        values = np.asarray(values)
        if values.dtype != np.uint8 or values.ndim != 2:
            raise InputError("inflation needs a 2-D uint8 costmap_2d array")
        if not math.isfinite(resolution) or resolution <= 0:
            raise InputError(f"resolution must be a positive number of metres, got {resolution}")
        cost = self.inflation_costs(values == LETHAL_OBSTACLE, resolution)
        unknown = values == NO_INFORMATION
        out = np.maximum(values, cost)
        threshold = (cost > FREE_SPACE) if self.inflate_unknown else (cost >= INSCRIBED_INFLATED_OBSTACLE)
        out[unknown] = np.where(threshold[unknown], cost[unknown], NO_INFORMATION)
        return out

    def to_dict(self) -> dict:
        return asdict(self)
