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

Parameter names are Nav2's: ``inflation_radius`` (default 0.55 m), ``cost_scaling_factor`` (default 10.0),
``inflate_unknown`` (default false); ``inscribed_radius`` comes from the footprint (here a
:class:`~terrain_rl.rover.RoverProfile`).

One deliberate difference: Nav2 finds the nearest source with a wavefront over the grid, which in rare
configurations settles on a source slightly farther than the true nearest one; this module uses the exact
Euclidean distance transform (``scipy.ndimage.distance_transform_edt``), i.e. the distance Nav2 intends.
``exp`` may differ from glibc's by an ulp, which can move a truncated cost by one only when the product lands
exactly on an integer.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

from ..errors import InputError
from ..rover import K10, RoverProfile
from .costvalues import FREE_SPACE, INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION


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

    def compute_cost(self, distance_cells, resolution: float) -> np.ndarray:
        """Nav2's ``computeCost`` for distances in cells (array-valued), as uint8."""
        d = np.asarray(distance_cells, dtype=np.float64)
        metres = d * resolution
        with np.errstate(over="ignore"):
            factor = np.exp(-1.0 * self.cost_scaling_factor * (metres - self.inscribed_radius))
        decayed = np.trunc((INSCRIBED_INFLATED_OBSTACLE - 1) * np.minimum(factor, 1.0))
        cost = np.where(metres <= self.inscribed_radius, INSCRIBED_INFLATED_OBSTACLE, decayed)
        cost = np.where(d == 0, LETHAL_OBSTACLE, cost)
        return cost.astype(np.uint8)

    def inflation_costs(self, lethal: np.ndarray, resolution: float) -> np.ndarray:
        """The inflation layer's own costs (uint8, 0 where no lethal cell is within reach)."""
        lethal = np.asarray(lethal, dtype=bool)
        out = np.zeros(lethal.shape, dtype=np.uint8)
        if not lethal.any():
            return out
        distance = ndimage.distance_transform_edt(~lethal)
        reach = distance <= self.cell_inflation_radius(resolution)
        out[reach] = self.compute_cost(distance[reach], resolution)
        return out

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
