"""Compiled 8-connected A* over a per-metre cost field (the planner's default search).

The graph and edge cost are ``skimage.graph.MCP_Geometric``'s with ``fully_connected=True``: a step between
neighbouring cells a → b of length ℓ (1, or √2 diagonally, in cells) costs ``0.5 · (c_a + c_b) · ℓ``, cells
with ``c = ∞`` are never entered, and the start costs 0. The heuristic is the octile distance × the smallest
per-metre cost on the map: no step is cheaper than its length × that minimum and the octile distance is the
shortest 8-connected length, so the heuristic is admissible and consistent and the first time the goal leaves
the open list its cost is optimal. A node is expanded again if a cheaper way to it turns up later, so
rounding in the heuristic cannot cost optimality either.

The open list is a 4-ary heap of (f, g, node) in preallocated numpy arrays with lazy deletion (an entry whose g
is no longer the node's best is skipped); ties on f go to the larger g, towards the goal, which keeps the
search narrow on uniform ground. The heap grows outside the search loop: reassigning arrays inside a numba
loop costs about half the search time (measured). The cost field carries a one-cell border of ``inf`` so
neighbours need no bounds checks.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_SQRT2 = math.sqrt(2.0)
_FOUND, _EXHAUSTED, _HEAP_FULL = 0, 1, 2


def pad_costs(costs: np.ndarray) -> np.ndarray:
    """The cost field with a one-cell border of ``inf`` (C-contiguous float64), as :func:`astar` expects."""
    return np.pad(np.asarray(costs, dtype=np.float64), 1, constant_values=np.inf)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _search(flat, cols, goal, goal_row, goal_col, h_scale, g, parent, heap_f, heap_g, heap_node, size):
    """Run A* from the current open list until the goal is closed, the list is empty or the heap may overflow.

    Returns ``(status, size, expanded)``.
    """
    offsets = np.array([-cols - 1, -cols, -cols + 1, -1, 1, cols - 1, cols, cols + 1])
    lengths = np.array([_SQRT2, 1.0, _SQRT2, 1.0, 1.0, _SQRT2, 1.0, _SQRT2])
    capacity = heap_f.size
    expanded = 0
    while size > 0:
        if size + 8 > capacity:
            return _HEAP_FULL, size, expanded
        node = heap_node[0]
        g_node = heap_g[0]
        size -= 1
        if size > 0:  # move the last entry to the root and sift it down
            last_f = heap_f[size]
            last_g = heap_g[size]
            last_node = heap_node[size]
            i = 0
            while True:
                first = 4 * i + 1
                if first >= size:
                    break
                best = first
                best_f = heap_f[first]
                best_g = heap_g[first]
                for j in range(first + 1, min(first + 4, size)):
                    fj = heap_f[j]
                    if fj < best_f or (fj == best_f and heap_g[j] > best_g):
                        best = j
                        best_f = fj
                        best_g = heap_g[j]
                if not (best_f < last_f or (best_f == last_f and best_g > last_g)):
                    break
                heap_f[i] = best_f
                heap_g[i] = best_g
                heap_node[i] = heap_node[best]
                i = best
            heap_f[i] = last_f
            heap_g[i] = last_g
            heap_node[i] = last_node
        if g_node != g[node]:
            continue  # superseded by a cheaper entry
        if node == goal:
            return _FOUND, size, expanded
        expanded += 1
        here = flat[node]
        for k in range(8):
            other = node + offsets[k]
            there = flat[other]
            if there == np.inf:
                continue
            candidate = g_node + 0.5 * (here + there) * lengths[k]
            if candidate >= g[other]:
                continue
            g[other] = candidate
            parent[other] = node
            row = other // cols
            dr = abs(row - goal_row)
            dc = abs(other - row * cols - goal_col)
            f = candidate + h_scale * (abs(dr - dc) + _SQRT2 * min(dr, dc))
            i = size
            size += 1
            while i > 0:  # sift up
                up = (i - 1) >> 2
                up_f = heap_f[up]
                if not (f < up_f or (f == up_f and candidate > heap_g[up])):
                    break
                heap_f[i] = up_f
                heap_g[i] = heap_g[up]
                heap_node[i] = heap_node[up]
                i = up
            heap_f[i] = f
            heap_g[i] = candidate
            heap_node[i] = other
    return _EXHAUSTED, size, expanded


@numba.njit(cache=True, nogil=True, error_model="numpy")
def astar(padded, start_row, start_col, goal_row, goal_col, h_scale, capacity=1 << 14):
    """Minimum-cost path on ``padded`` (from :func:`pad_costs`) between cells of the unpadded grid.

    ``h_scale`` is the smallest per-metre cost of a passable cell (any positive lower bound keeps the search
    optimal; 0 makes it Dijkstra). Returns ``(cost, cells, expanded)``: the path cost in cell units (``inf`` if
    none), the (K, 2) row, col of the cells from start to goal ((0, 2) if none) and the number of expansions.
    ``capacity`` is the heap's initial size; it doubles whenever an expansion might not fit.
    """
    cols = padded.shape[1]
    flat = padded.ravel()
    g = np.full(flat.size, np.inf)
    parent = np.empty(flat.size, dtype=np.int32)
    start = (start_row + 1) * cols + start_col + 1
    goal = (goal_row + 1) * cols + goal_col + 1
    capacity = max(capacity, 1)
    heap_f = np.empty(capacity)
    heap_g = np.empty(capacity)
    heap_node = np.empty(capacity, dtype=np.int32)
    dr = abs(start_row - goal_row)
    dc = abs(start_col - goal_col)
    g[start] = 0.0
    parent[start] = start
    heap_f[0] = h_scale * (abs(dr - dc) + _SQRT2 * min(dr, dc))
    heap_g[0] = 0.0
    heap_node[0] = start
    size = 1
    expanded = 0
    while True:
        status, size, count = _search(flat, cols, goal, goal_row + 1, goal_col + 1, h_scale, g, parent,
                                      heap_f, heap_g, heap_node, size)
        expanded += count
        if status != _HEAP_FULL:
            break
        capacity *= 2
        grown_f = np.empty(capacity)
        grown_g = np.empty(capacity)
        grown_node = np.empty(capacity, dtype=np.int32)
        grown_f[:size] = heap_f[:size]
        grown_g[:size] = heap_g[:size]
        grown_node[:size] = heap_node[:size]
        heap_f, heap_g, heap_node = grown_f, grown_g, grown_node
    if status != _FOUND:
        return np.inf, np.zeros((0, 2), dtype=np.int64), expanded
    count = 1
    node = goal
    while node != start:
        node = parent[node]
        count += 1
    cells = np.empty((count, 2), dtype=np.int64)
    node = goal
    for i in range(count - 1, -1, -1):
        row = node // cols
        cells[i, 0] = row - 1
        cells[i, 1] = node - row * cols - 1
        node = parent[node]
    return g[goal], cells, expanded
