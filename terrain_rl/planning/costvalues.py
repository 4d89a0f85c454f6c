"""Nav2 ``costmap_2d`` cost values and the translations between them, occupancy grids and :class:`CostMap`.

Nav2 facts followed here (checked against the Nav2 sources: ``nav2_costmap_2d/cost_values.hpp``,
``costmap_2d_publisher.cpp``, ``plugins/static_layer.cpp`` and ``costmap_2d_ros.cpp``):

* costmap_2d cells are uint8: ``FREE_SPACE = 0``, ordinary costs 1 … ``MAX_NON_OBSTACLE = 252``,
  ``INSCRIBED_INFLATED_OBSTACLE = 253``, ``LETHAL_OBSTACLE = 254``, ``NO_INFORMATION = 255``.
* nav_msgs/OccupancyGrid cells are int8: −1 unknown, 0 free … 100 occupied.
* costmap → occupancy (``Costmap2DPublisher``'s ``cost_translation_table_``): 0 → 0, 253 → 99, 254 → 100,
  255 → −1, and 1 … 252 → ``1 + (97 · (i − 1)) / 251`` in integer arithmetic, i.e. 1 … 98.
* occupancy → costmap (``StaticLayer::interpretValue``, the cell read as ``unsigned char`` so −1 is 255), with
  the ``Costmap2DROS`` defaults ``track_unknown_space = false``, ``unknown_cost_value = 255``,
  ``inscribed_obstacle_cost_value = 99``, ``lethal_cost_threshold = 100``, ``trinary_costmap = true``, in
  this order: unknown value → 255 if tracking unknown space else 0; the inscribed value → 253;
  ≥ lethal threshold → 254; trinary → 0; otherwise ``(unsigned char)(value / lethal_threshold · 254)``
  (truncated). The inscribed-value rule exists in recent Nav2 (Jazzy and later); pass
  ``inscribed_obstacle_cost_value=None`` for older releases without it.

A :class:`~terrain_rl.costmap.CostMap` becomes costmap_2d values as: lethal (``passable == 0``) → 254,
unknown (``passable`` or ``cost`` NaN) → 255, otherwise ``round(cost · 252)`` clipped to 0 … 252, so cost 0 is
``FREE_SPACE`` and cost 1 the highest non-obstacle cost. Inflation (:mod:`terrain_rl.planning.inflation`) may
add 253s and raise costs around lethal cells.
"""

from __future__ import annotations

import numpy as np

from ..costmap import CostMap
from ..errors import InputError

FREE_SPACE = 0
MAX_NON_OBSTACLE = 252
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255

OCC_GRID_UNKNOWN = -1
OCC_GRID_FREE = 0
OCC_GRID_OCCUPIED = 100


def _publisher_table() -> np.ndarray:
    table = np.empty(256, dtype=np.int8)
    table[FREE_SPACE] = 0
    table[INSCRIBED_INFLATED_OBSTACLE] = 99
    table[LETHAL_OBSTACLE] = 100
    table[NO_INFORMATION] = -1
    i = np.arange(1, INSCRIBED_INFLATED_OBSTACLE)
    table[1:INSCRIBED_INFLATED_OBSTACLE] = 1 + (97 * (i - 1)) // 251
    return table


#: costmap_2d value → OccupancyGrid value, exactly Nav2's ``Costmap2DPublisher`` table.
COSTMAP_TO_OCCUPANCY = _publisher_table()
COSTMAP_TO_OCCUPANCY.setflags(write=False)


def costmap_values(cost_map: CostMap) -> np.ndarray:
    """The cost map as a Nav2 costmap_2d uint8 array of the grid's shape (row 0 = lowest y), no inflation."""
    if not isinstance(cost_map, CostMap):
        raise InputError(f"expected a CostMap, got {type(cost_map).__name__}")
    cost = cost_map.cost.astype(np.float64)
    passable = cost_map.passable
    values = np.full(cost.shape, NO_INFORMATION, dtype=np.uint8)
    with np.errstate(invalid="ignore"):
        known = (passable == 1) & np.isfinite(cost)
    values[known] = np.clip(np.rint(cost[known] * MAX_NON_OBSTACLE), 0, MAX_NON_OBSTACLE).astype(np.uint8)
    values[passable == 0] = LETHAL_OBSTACLE
    return values


def costmap_to_occupancy(values) -> np.ndarray:
    """costmap_2d uint8 values → OccupancyGrid int8 values (same shape), with Nav2's publisher table."""
    array = np.asarray(values)
    if array.dtype != np.uint8:
        if not np.issubdtype(array.dtype, np.integer) or array.min(initial=0) < 0 or array.max(initial=0) > 255:
            raise InputError("costmap_2d values must be integers 0 … 255 (uint8)")
        array = array.astype(np.uint8)
    return COSTMAP_TO_OCCUPANCY[array]


def occupancy_to_costmap(occupancy, *, track_unknown_space: bool = False, unknown_cost_value: int = 255,
                         inscribed_obstacle_cost_value: int | None = 99, lethal_cost_threshold: int = 100,
                         trinary_costmap: bool = True) -> np.ndarray:
    """OccupancyGrid int8 values → costmap_2d uint8 values as Nav2's ``StaticLayer`` reads a map.

    Defaults are Nav2's ``Costmap2DROS`` defaults; Nav2's bringup ``nav2_params.yaml`` sets
    ``track_unknown_space: true`` for the global costmap. Pass ``trinary_costmap=False`` to keep graded costs.
    """
    occ = np.asarray(occupancy)
    if not np.issubdtype(occ.dtype, np.integer) or occ.min(initial=0) < -128 or occ.max(initial=0) > 127:
        raise InputError("occupancy values must be int8 (−1 unknown, 0 … 100)")
    # Nav2 reads the int8 cell as unsigned char, so −1 becomes 255.
    value = occ.astype(np.int8).view(np.uint8).astype(np.int64)
    lethal_threshold = max(min(int(lethal_cost_threshold), 100), 0)  # Nav2 clamps it to 0 … 100
    unknown = value == (int(unknown_cost_value) & 0xFF)
    out = (value.astype(np.float64) / lethal_threshold * LETHAL_OBSTACLE) if lethal_threshold else \
        np.zeros(value.shape)
    out = np.trunc(out)
    if trinary_costmap:
        out[:] = FREE_SPACE
    out[value >= lethal_threshold] = LETHAL_OBSTACLE
    if inscribed_obstacle_cost_value is not None:
        out[value == (int(inscribed_obstacle_cost_value) & 0xFF)] = INSCRIBED_INFLATED_OBSTACLE
    out[unknown] = NO_INFORMATION if track_unknown_space else FREE_SPACE
    # (unsigned char) of a double above 255 is undefined in C++; Nav2 never produces one for 0 … 100.
    return np.clip(out, 0, 255).astype(np.uint8)
