"""The egocentric crop: the hot path of every env step, as integer gathers from precomputed sampling grids.

The crop is ``size × size`` cells of the map grid, rotated to the rover's heading: row 0 is farthest ahead,
the rover sits ``back`` rows from the bottom, column 0 is on its left. For each of ``headings`` quantised
headings the (row, col) offsets of every crop cell from the rover, in map cells, are computed once; a step then
adds the rover's fractional cell position, truncates to integers and gathers from a padded, flattened copy of
the map channels. No trigonometry, no interpolation, no allocation beyond the output (nearest neighbour, with
the heading quantised to 360° / ``headings``).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..grid import GridSpec
from .channels import FULL

#: Pad values of the channels (cost, lethal, unknown) beyond the map: off the map is lethal.
OFF_MAP = (FULL, FULL, 0)


class CropSampler:
    """Precomputed sampling grids of the egocentric crop for one map grid (see the module docstring).

    Args:
        grid: the map grid the channels live on.
        size: crop side in cells.
        back: cells of the crop behind the rover.
        headings: number of quantised headings.
        slack: extra padding, metres, for a rover a little outside the map (it crashed there).
    """

    def __init__(self, grid: GridSpec, size: int = 32, back: int = 8, headings: int = 256, slack: float = 1.0):
        if int(size) != size or size < 4:
            raise InputError(f"crop_size must be a whole number of cells ≥ 4, got {size!r}")
        if int(back) != back or not 0 <= back < size:
            raise InputError(f"crop_back must be a whole number of cells in [0, crop_size), got {back!r}")
        self.grid = grid
        self.size = int(size)
        self.back = int(back)
        self.headings = int(headings)
        res = grid.resolution
        ahead = self.size - self.back
        forward = ahead - np.arange(self.size) - 0.5  # per crop row, in cells
        left = self.size / 2.0 - np.arange(self.size) - 0.5  # per crop column
        f, lat = np.meshgrid(forward, left, indexing="ij")
        radius = float(np.hypot(f, lat).max())
        self.pad = int(math.ceil(radius + slack / res)) + 2  # the crop of a rover ≤ slack off the map stays inside
        theta = 2.0 * math.pi * np.arange(self.headings) / self.headings
        c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
        f, lat = f.ravel()[None, :], lat.ravel()[None, :]
        # offsets in cells; + pad so that indices into the padded map are non-negative before truncation
        self.d_row = (f * s + lat * c + self.pad).astype(np.float32)
        self.d_col = (f * c - lat * s + self.pad).astype(np.float32)
        self.padded_shape = (grid.rows + 2 * self.pad, grid.cols + 2 * self.pad)
        self._inv_res = 1.0 / res
        self._x0, self._y0 = grid.origin
        self._scale = self.headings / (2.0 * math.pi)
        margin = slack / res
        self._lo = -margin
        self._hi_r = grid.rows + margin
        self._hi_c = grid.cols + margin

    def pad_channels(self, channels: np.ndarray) -> np.ndarray:
        """(3, rows, cols) uint8 → padded (3, rows + 2 pad, cols + 2 pad), off-map values outside."""
        out = np.empty((channels.shape[0],) + self.padded_shape, dtype=np.uint8)
        for k in range(channels.shape[0]):
            out[k] = OFF_MAP[k] if k < len(OFF_MAP) else 0
        p = self.pad
        out[:, p:p + self.grid.rows, p:p + self.grid.cols] = channels
        return out

    def interior(self, padded: np.ndarray) -> np.ndarray:
        """The view of a padded array that is the map itself (writes go through)."""
        p = self.pad
        return padded[..., p:p + self.grid.rows, p:p + self.grid.cols]

    def heading_index(self, yaw: float) -> int:
        return int(round(yaw * self._scale)) % self.headings

    def indices(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Flat indices into the padded map of every crop cell, (size²,)."""
        h = int(round(yaw * self._scale)) % self.headings
        # the padding covers the crop of a rover up to ``slack`` off the map; clamp a scalar, not the arrays
        fr = min(max((y - self._y0) * self._inv_res, self._lo), self._hi_r)
        fc = min(max((x - self._x0) * self._inv_res, self._lo), self._hi_c)
        rows = (self.d_row[h] + fr).astype(np.intp)
        cols = (self.d_col[h] + fc).astype(np.intp)
        return rows * self.padded_shape[1] + cols

    def crop(self, padded_flat: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
        """The crop (C, size, size) of padded, flattened channels (C, padded rows · padded cols)."""
        idx = self.indices(x, y, yaw)
        return padded_flat[:, idx].reshape(padded_flat.shape[0], self.size, self.size)

    def batch_indices(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """(N, size²) flat indices for N rovers."""
        h = np.rint(yaw * self._scale).astype(np.intp) % self.headings
        fr = np.clip((y - self._y0) * self._inv_res, self._lo, self._hi_r).astype(np.float32)[:, None]
        fc = np.clip((x - self._x0) * self._inv_res, self._lo, self._hi_c).astype(np.float32)[:, None]
        rows = (self.d_row[h] + fr).astype(np.intp)
        cols = (self.d_col[h] + fc).astype(np.intp)
        return rows * self.padded_shape[1] + cols
