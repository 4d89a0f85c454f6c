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

import math

import numba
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
    rows, cols = np.shape(passable)
    cost32 = np.asarray(cost, dtype=np.float32).reshape(rows, cols)
    passable32 = np.asarray(passable, dtype=np.float32).reshape(rows, cols)
    _encode_kernel(cost32, passable32, out)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _encode_cell(cost, passable, out, r, c):
    """The three channel values of one cell from its float32 cost and passability, as the module docstring
    says (the cost rounded in float32 arithmetic, as NumPy rounds a float32 layer times 255)."""
    if passable == 0:
        out[0, r, c] = FULL
        out[1, r, c] = FULL
        out[2, r, c] = 0
        return
    out[1, r, c] = 0
    if math.isnan(passable):
        out[0, r, c] = 0
        out[2, r, c] = FULL
        return
    level = np.float32(1.0) if math.isnan(cost) else min(max(cost, np.float32(0.0)), np.float32(1.0))
    out[0, r, c] = np.uint8(np.rint(level * np.float32(FULL)))
    out[2, r, c] = 0


@numba.njit(cache=True, nogil=True)
def _encode_kernel(cost, passable, out):
    rows, cols = passable.shape
    for r in range(rows):
        for c in range(cols):
            _encode_cell(cost[r, c], passable[r, c], out, r, c)


@numba.njit(cache=True, nogil=True)
def store_decision_kernel(passable, cost, visibility, passable_out, cost_out, visibility_out, channels):
    """A decided box (float64 layers) into the sensed map's float32 ``passable`` and ``cost``, int8 ``visibility``
    and uint8 channels, in one pass: passability as float32, the cost clipped to 0 … 1 (an unknown one counted
    as 1, a lethal cell's 1, an undecided cell's NaN), and the channels encoded from those stored values."""
    rows, cols = passable.shape
    for r in range(rows):
        for c in range(cols):
            p = np.float32(passable[r, c])
            raw = np.float32(cost[r, c])
            clipped = np.float32(1.0) if math.isnan(raw) else min(max(raw, np.float32(0.0)), np.float32(1.0))
            if math.isnan(p):
                stored = np.float32(np.nan)
            elif p == 0:
                stored = np.float32(1.0)
            else:
                stored = clipped
            passable_out[r, c] = p
            cost_out[r, c] = stored
            visibility_out[r, c] = np.int8(visibility[r, c])
            _encode_cell(stored, p, channels, r, c)
