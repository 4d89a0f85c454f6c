"""Compiled shortcutting of an 8-connected grid path (:meth:`Planner.plan` with ``smooth=True``).

An 8-connected path between cell centres runs in eight headings only: from one point to another at 20° off an
axis it takes a diagonal leg and a straight one, up to 8 % longer than the line between them, and where many
such paths cost the same the search returns one of them at random. A follower then drives the dog-leg.

:func:`shortcut` replaces runs of the path by straight segments. From each anchor it takes the furthest later
vertex that a straight segment reaches through passable cells at no higher cost than the path's own run
between them; the segment's cost is exact: each cell's per-metre cost times the length of the segment inside
it (an Amanatides–Woo walk), the same cost model as the search's edges ``ℓ · (c_a + c_b) / 2``, which between
two cell centres is the same integral on the straight edge. So the smoothed path never costs more than the
search's. Between its ends a segment crosses only cells whose eight neighbours are passable too: the search's
path runs through cell centres, a segment through any point of a cell, up to half a cell's diagonal nearer an
obstacle, and on 0.25 m cells that would eat a follower's 0.15 m margin (on 150 validation episodes the
sensed planner crashed into cells its map marked lethal, 4 times against 3, before this rule).
Coordinates here are in cells: cell (r, c) spans [c, c + 1) × [r, r + 1) in (x, y), its centre at +0.5.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, error_model="numpy")
def segment_cost(costs, clear, x0, y0, x1, y1):
    """∫ cost ds along the straight segment (x0, y0) → (x1, y1), in cells × per-metre cost; ``inf`` if it
    leaves the field, or crosses a cell that is not ``clear`` other than the ones it starts and ends in."""
    rows, cols = costs.shape
    dx = x1 - x0
    dy = y1 - y0
    length = math.hypot(dx, dy)
    col = int(math.floor(x0))
    row = int(math.floor(y0))
    last_col = int(math.floor(x1))
    last_row = int(math.floor(y1))
    if length == 0.0:
        return 0.0
    first_row, first_col = row, col
    step_c = 1 if dx > 0 else -1
    step_r = 1 if dy > 0 else -1
    t_next_x = ((col + (1 if dx > 0 else 0)) - x0) / dx if dx != 0.0 else math.inf
    t_next_y = ((row + (1 if dy > 0 else 0)) - y0) / dy if dy != 0.0 else math.inf
    t_delta_x = abs(1.0 / dx) if dx != 0.0 else math.inf
    t_delta_y = abs(1.0 / dy) if dy != 0.0 else math.inf
    total = 0.0
    t = 0.0
    for _ in range(abs(last_col - col) + abs(last_row - row) + 1):
        if row < 0 or row >= rows or col < 0 or col >= cols:
            return math.inf
        c = costs[row, col]
        if not math.isfinite(c) or not (clear[row, col] or (row == first_row and col == first_col)
                                        or (row == last_row and col == last_col)):
            return math.inf
        t_out = min(t_next_x, t_next_y, 1.0)
        total += c * (t_out - t) * length
        t = t_out
        if t >= 1.0:
            break
        if t_next_x < t_next_y:
            col += step_c
            t_next_x += t_delta_x
        else:
            row += step_r
            t_next_y += t_delta_y
    return total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def shortcut(costs, clear, cells):
    """The vertices (indices into ``cells``, (K, 2) row, col of a connected path) of the shortcut path, and its
    cost in cells × per-metre cost; segments cross only ``clear`` cells between their ends. See the module
    docstring."""
    n = cells.shape[0]
    # the path's own cost up to each vertex, with the search's edge cost
    run = np.zeros(n)
    for k in range(1, n):
        r0, c0 = cells[k - 1, 0], cells[k - 1, 1]
        r1, c1 = cells[k, 0], cells[k, 1]
        run[k] = run[k - 1] + 0.5 * (costs[r0, c0] + costs[r1, c1]) * math.hypot(r1 - r0, c1 - c0)
    keep = np.empty(n, np.int64)
    keep[0] = 0
    kept = 1
    total = 0.0
    anchor = 0
    while anchor < n - 1:
        ax = cells[anchor, 1] + 0.5
        ay = cells[anchor, 0] + 0.5
        best = anchor + 1
        best_cost = run[anchor + 1] - run[anchor]
        for j in range(n - 1, anchor + 1, -1):
            own = run[j] - run[anchor]
            cost = segment_cost(costs, clear, ax, ay, cells[j, 1] + 0.5, cells[j, 0] + 0.5)
            # a hair of slack: on uniform ground the segment and the run cost the same up to round-off
            if cost <= own * (1.0 + 1e-12):
                best = j
                best_cost = cost
                break
        total += best_cost
        keep[kept] = best
        kept += 1
        anchor = best
    return keep[:kept], total
