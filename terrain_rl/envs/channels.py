"""The observation's map channels: a :class:`~terrain_rl.costmap.CostMap` as three uint8 planes.

:func:`encode_channels` is the one encoder from a cost map to what a policy sees; the sensed map (after every
scan) and the ground truth pooled onto the map grid (``sensing="oracle"``) both go through it, so the two
kinds of sensing encode alike. The planes, in :data:`CHANNELS` order:

* ``cost``: ``round(cost · 255)`` on passable cells (cost clipped to 0 … 1, an unknown cost counted as 1),
  255 on lethal cells, 0 on unknown ones;
* ``lethal``: 255 where ``passable == 0``, else 0;
* ``unknown``: 255 where passability is unknown (NaN), else 0.
"""

from __future__ import annotations

import numpy as np

from ..costmap import CostMap
from ..errors import InputError

#: The planes of the ``"map"`` observation, in order.
CHANNELS = ("cost", "lethal", "unknown")

#: The uint8 level of a full channel (cost 1, lethal, unknown).
FULL = 255


def encode_channels(cost_map: CostMap, out: np.ndarray | None = None) -> np.ndarray:
    """The (3, rows, cols) uint8 channels of ``cost_map`` (see the module docstring), written into ``out``
    (a (3, rows, cols) uint8 array or view, e.g. the env's padded map interior) when given."""
    if not isinstance(cost_map, CostMap):
        raise InputError(f"expected a CostMap, got {type(cost_map).__name__}")
    shape = (len(CHANNELS),) + cost_map.grid.shape
    if out is None:
        out = np.empty(shape, dtype=np.uint8)
    elif out.shape != shape or out.dtype != np.uint8:
        raise InputError(f"out must be a {shape} uint8 array, got {out.shape} {out.dtype}")
    return encode_layers(cost_map.cost, cost_map.passable, out)


def encode_layers(cost: np.ndarray, passable: np.ndarray, out: np.ndarray) -> np.ndarray:
    """:func:`encode_channels` of a cost map's ``cost`` and ``passable`` layers, into ``out``."""
    known = ~np.isnan(passable)
    lethal = passable == 0
    level = np.round(np.clip(np.nan_to_num(cost, nan=1.0), 0.0, 1.0) * FULL)
    out[0] = np.where(lethal, FULL, np.where(known, level, 0))
    out[1] = np.where(lethal, FULL, 0)
    out[2] = np.where(known, 0, FULL)
    return out
