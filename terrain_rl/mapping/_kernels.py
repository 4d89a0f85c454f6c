"""Compiled passes of the world map: fusing a scan's points into per-cell sufficient statistics, walking its
rays through the grid, and finding the shadows deeper than a step.

The validated entry point is :class:`~terrain_rl.mapping.terrain_map.TerrainMap`. Cells are flat indices
``row * cols + col``; x-y means are kept relative to each cell's lower-left corner so that projected
coordinates (10^6 m) cost no precision, z means are absolute.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_DIAGONAL = math.sqrt(2.0)  # hypot(1, 1), without a call per neighbour


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cell(x, y, x0, y0, inv, rows, cols):
    fc = (x - x0) * inv
    fr = (y - y0) * inv
    if fc < 0.0 or fr < 0.0 or fc >= cols or fr >= rows:
        return -1
    return int(fr) * cols + int(fc)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _ground_bound(k, ox, oy, oz, x0, y0, resolution, rows, cols, z_min, stamp, scan_low, scan_id, tan_slope,
                  sensor_height):
    """The highest the ground under cell k can be: the lowest surface seen in it or its 8 neighbours (this
    scan's points included), raised by the steepest slope the rover climbs over the distance between them,
    and, when the sensor's height is known, the ground under the sensor raised the same way."""
    r = k // cols
    c = k - r * cols
    reach = resolution * math.sqrt(2.0) * tan_slope
    bound = math.inf
    for dr in range(-1, 2):
        rr = r + dr
        if rr < 0 or rr >= rows:
            continue
        for dc in range(-1, 2):
            cc = c + dc
            if cc < 0 or cc >= cols:
                continue
            j = rr * cols + cc
            low = z_min[j]
            if stamp[j] == scan_id and scan_low[j] < low:
                low = scan_low[j]
            if low < math.inf:
                candidate = low + (_DIAGONAL if dr != 0 and dc != 0 else 1.0 if dr != 0 or dc != 0 else 0.0) \
                    * resolution * tan_slope + reach
                if candidate < bound:
                    bound = candidate
    if math.isfinite(sensor_height):
        cx = x0 + (c + 0.5) * resolution
        cy = y0 + (r + 0.5) * resolution
        candidate = oz - sensor_height + (math.hypot(cx - ox, cy - oy) + resolution) * tan_slope
        if candidate < bound:
            bound = candidate
    return bound


@numba.njit(cache=True, nogil=True, error_model="numpy")
def integrate_kernel(points, origins, point_line, x0, y0, resolution, rows, cols, count, mean, m2, z_min, z_max,
                     overhead, overhang, stamp, scan_low, ground_stamp, ground, scan_id, tan_slope, clearance, height,
                     max_obstacle_height, sensor_height):
    """Fuse one scan's points into the running per-cell statistics; point i came from ``origins[point_line[i]]``.

    Pass 1 takes each touched cell's lowest point of this scan; pass 2 bounds each touched cell's ground
    from those and the map (:func:`_ground_bound`), keeps points more than ``max_obstacle_height`` above it out
    of the surface (``overhang``), counts those between the rover's clearance and its height (``overhead``,
    the entangle band) and folds the rest in with Welford's update: count, mean, and the co-moment sums m2
    (xx, xy, xz, yy, yz, zz), then the z range.

    Returns (points fused into the surface, rows dropped as NaN/inf, points outside the grid, overhangs).
    """
    n = points.shape[0]
    inv = 1.0 / resolution
    cells = np.empty(n, np.int64)
    dropped = 0
    outside = 0
    for i in range(n):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            cells[i] = -2
            dropped += 1
            continue
        k = _cell(x, y, x0, y0, inv, rows, cols)
        cells[i] = k
        if k < 0:
            outside += 1
            continue
        if stamp[k] != scan_id:
            stamp[k] = scan_id
            scan_low[k] = z
        elif z < scan_low[k]:
            scan_low[k] = z
    fused = 0
    above = 0
    for i in range(n):
        k = cells[i]
        if k < 0:
            continue
        if ground_stamp[k] != scan_id:
            ground_stamp[k] = scan_id
            o = point_line[i]
            ground[k] = _ground_bound(k, origins[o, 0], origins[o, 1], origins[o, 2], x0, y0, resolution, rows,
                                      cols, z_min, stamp, scan_low, scan_id, tan_slope, sensor_height)
        z = points[i, 2]
        rise = z - ground[k]
        if rise > max_obstacle_height:
            overhang[k] += 1
            above += 1
            continue
        if clearance < rise <= height:
            overhead[k] += 1
        r = k // cols
        dx = (points[i, 0] - x0) - (k - r * cols) * resolution
        dy = (points[i, 1] - y0) - r * resolution
        m = count[k] + 1
        count[k] = m
        ex = dx - mean[k, 0]
        ey = dy - mean[k, 1]
        ez = z - mean[k, 2]
        mean[k, 0] += ex / m
        mean[k, 1] += ey / m
        mean[k, 2] += ez / m
        fx = dx - mean[k, 0]
        fy = dy - mean[k, 1]
        fz = z - mean[k, 2]
        m2[k, 0] += ex * fx
        m2[k, 1] += ex * fy
        m2[k, 2] += ex * fz
        m2[k, 3] += ey * fy
        m2[k, 4] += ey * fz
        m2[k, 5] += ez * fz
        if z < z_min[k]:
            z_min[k] = z
        if z > z_max[k]:
            z_max[k] = z
        fused += 1
    return fused, dropped, outside, above


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _clip_axis(o, d, inv_d, lower, upper, t0, t1):
    """(t0, t1) narrowed to where o + t·d lies in [lower, upper) on one axis (``inv_d`` = 1/d); an empty interval
    (t0 ≥ t1) when a ray parallel to the axis lies outside."""
    if d == 0.0:
        return (t0, t1) if lower <= o < upper else (1.0, 0.0)
    a = (lower - o) * inv_d
    b = (upper - o) * inv_d
    return max(t0, min(a, b)), min(t1, max(a, b))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cell_at(x, y, dx, dy, x0, y0, inv, rows, cols, toward):
    """(col, row) of a point on a ray's clipped segment, nudged a hair along the ray (``toward`` = 1, at its
    entry) or back (−1, at its exit) so that a point on a cell border counts in the cell the segment is in."""
    fx = (x - x0) * inv
    fy = (y - y0) * inv
    col = int(math.floor(fx + toward * 1e-9 * (1.0 if dx > 0 else -1.0 if dx < 0 else 0.0)))
    row = int(math.floor(fy + toward * 1e-9 * (1.0 if dy > 0 else -1.0 if dy < 0 else 0.0)))
    return min(max(col, 0), cols - 1), min(max(row, 0), rows - 1)


#: Side of the blocks of cells (a power of two, 2 ** BLOCK_SHIFT) over which the walk keeps the highest upper bound.
BLOCK_SHIFT = 3


def block_count(rows: int, cols: int) -> int:
    """How many blocks of 2 ** BLOCK_SHIFT × 2 ** BLOCK_SHIFT cells cover a grid of rows × cols (the last row and
    column of blocks cut by the grid's edge)."""
    side = 1 << BLOCK_SHIFT
    return ((rows + side - 1) // side) * ((cols + side - 1) // side)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def block_max_kernel(upper, rows, cols, out):
    """``out[b]``: the highest upper bound in block b (blocks row-major, :func:`block_count` of them)."""
    _refresh_blocks(upper, rows, cols, out, np.arange(out.shape[0]), out.shape[0])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _refresh_blocks(upper, rows, cols, block_max, touched, n_touched):
    """Recompute the highest upper bound of the ``n_touched`` blocks listed in ``touched`` (their cells may
    have been lowered)."""
    block_cols = (cols + (1 << BLOCK_SHIFT) - 1) >> BLOCK_SHIFT
    side = 1 << BLOCK_SHIFT
    for j in range(n_touched):
        b = touched[j]
        br = b // block_cols
        bc = b - br * block_cols
        high = -math.inf
        for r in range(br * side, min((br + 1) * side, rows)):
            for c in range(bc * side, min((bc + 1) * side, cols)):
                v = upper[r * cols + c]
                if v > high:
                    high = v
        block_max[b] = high


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _toward(last, current, step):
    """The last index of a walk's axis, never behind the first in the walk's direction: a ray that runs along a
    cell border can have its two ends' cells on either side of it, and the walk must only go forward."""
    if step > 0:
        return max(last, current)
    if step < 0:
        return min(last, current)
    return current


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _border_t(origin, inv_d, lower, index, step, size):
    """t at the border a ray (origin + t·d, ``inv_d`` = 1/d) crosses next leaving cell ``index`` of ``size`` along
    one axis, in the direction ``step``; inf when the ray does not move along it."""
    if step > 0:
        return (lower + (index + 1) * size - origin) * inv_d
    if step < 0:
        return (lower + index * size - origin) * inv_d
    return math.inf


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _entry_index(coordinate, lower, inv, current_low, current_high, last, step):
    """The cell index of ``coordinate`` on the axis a ray did not enter a block by, held inside the block
    (current_low … current_high) and not past the last cell in the walk's direction (round-off at a corner)."""
    index = int(math.floor((coordinate - lower) * inv))
    index = min(max(index, current_low), current_high)
    return min(index, last) if step > 0 else max(index, last) if step < 0 else index


@numba.njit(cache=True, nogil=True, error_model="numpy")
def walk_kernel(origins, ray_line, ends, hits, x0, y0, resolution, rows, cols, upper, block_max):
    """Walk each ray ``origins[ray_line[i]]`` → ``ends[i]`` through the grid (Amanatides & Woo) and lower
    each cell's upper bound to the lowest height the ray has over it. A ray that ended on a surface
    (``hits``) leaves the cell it ended in alone: that cell is seen, not passed over. Returns the number of
    cell visits (every cell a ray crossed, jumped over or not).

    ``block_max`` holds, for each block of 2 ** BLOCK_SHIFT cells a side, a bound at or above the highest upper
    bound among its cells (:func:`block_max_kernel`). The ray is walked block by block (the same walk on the
    coarse grid); where its lowest height inside a block is no lower than the block's bound, it cannot lower
    any of the block's cells and goes on to the next block. Only the other blocks are walked cell by cell, and
    get their bound recomputed at the end. In a map that has seen the ground before, most of a ray's length
    runs high over cells whose bounds lower rays already set, so most of it is crossed block by block."""
    visits = 0
    x1 = x0 + cols * resolution
    y1 = y0 + rows * resolution
    inv = 1.0 / resolution
    side = 1 << BLOCK_SHIFT
    block_cols = (cols + side - 1) >> BLOCK_SHIFT
    block_side = side * resolution
    touched = np.empty(block_max.shape[0], np.int64)
    marked = np.zeros(block_max.shape[0], np.bool_)
    n_touched = 0
    for i in range(ends.shape[0]):
        o = ray_line[i]
        ox = origins[o, 0]
        oy = origins[o, 1]
        oz = origins[o, 2]
        dx = ends[i, 0] - ox
        dy = ends[i, 1] - oy
        dz = ends[i, 2] - oz
        if not (math.isfinite(dx) and math.isfinite(dy) and math.isfinite(dz)):
            continue
        # one reciprocal per axis: a ray's setup is a good part of its cost once most blocks are crossed whole
        inv_dx = 1.0 / dx if dx != 0.0 else math.inf
        inv_dy = 1.0 / dy if dy != 0.0 else math.inf
        # clip t ∈ [0, 1] to the grid's rectangle (Liang–Barsky), one axis at a time
        t0, t1 = _clip_axis(ox, dx, inv_dx, x0, x1, 0.0, 1.0)
        t0, t1 = _clip_axis(oy, dy, inv_dy, y0, y1, t0, t1)
        if t0 >= t1:
            continue
        col, row = _cell_at(ox + t0 * dx, oy + t0 * dy, dx, dy, x0, y0, inv, rows, cols, 1)
        last_col, last_row = _cell_at(ox + t1 * dx, oy + t1 * dy, dx, dy, x0, y0, inv, rows, cols, -1)
        step_c = 1 if dx > 0.0 else -1 if dx < 0.0 else 0
        step_r = 1 if dy > 0.0 else -1 if dy < 0.0 else 0
        t_next_x = _border_t(ox, inv_dx, x0, col, step_c, resolution)
        t_next_y = _border_t(oy, inv_dy, y0, row, step_r, resolution)
        t_delta_x = resolution * abs(inv_dx)
        t_delta_y = resolution * abs(inv_dy)
        last_col = _toward(last_col, col, step_c)
        last_row = _toward(last_row, row, step_r)
        # a 4-connected walk crosses exactly this many cells, so the loop needs no bounds tests; a ray that
        # ended on a surface inside the grid leaves its last cell, the one it ended in, alone
        skip_last = 1 if hits[i] and t1 >= 1.0 else 0
        walked = abs(last_col - col) + abs(last_row - row) + 1 - skip_last
        if walked <= 0:
            continue
        visits += walked
        row_step = step_r * cols
        rising = dz >= 0.0
        last_bc = last_col >> BLOCK_SHIFT
        last_br = last_row >> BLOCK_SHIFT
        bc = col >> BLOCK_SHIFT
        br = row >> BLOCK_SHIFT
        t_bx = _border_t(ox, inv_dx, x0, bc, step_c, block_side)
        t_by = _border_t(oy, inv_dy, y0, br, step_r, block_side)
        t_delta_bx = side * t_delta_x
        t_delta_by = side * t_delta_y
        t = t0
        k = row * cols + col
        on_cell = True  # col, row, k and t_next_* are the cell the ray is in at t
        entered_x = True
        while True:
            # block by block while the ray cannot lower a cell of the block: on to the next block, along the
            # axis whose border comes first, never past the last block's column or row (selects, as below)
            while bc != last_bc or br != last_br:
                if oz + (t if rising else min(t_bx, t_by)) * dz < block_max[br * block_cols + bc]:
                    break
                entered_x = ((t_bx < t_by) & (bc != last_bc)) | (br == last_br)
                t = t_bx if entered_x else t_by
                bc = bc + step_c if entered_x else bc
                br = br if entered_x else br + step_r
                t_bx = t_bx + t_delta_bx if entered_x else t_bx
                t_by = t_by if entered_x else t_by + t_delta_by
                on_cell = False
            b = br * block_cols + bc
            if not on_cell:
                # the cell the ray enters the block by
                if entered_x:
                    col = bc * side if step_c > 0 else min((bc + 1) * side, cols) - 1
                    row = _entry_index(oy + t * dy, y0, inv, br * side, min((br + 1) * side, rows) - 1, last_row,
                                       step_r)
                else:
                    row = br * side if step_r > 0 else min((br + 1) * side, rows) - 1
                    col = _entry_index(ox + t * dx, x0, inv, bc * side, min((bc + 1) * side, cols) - 1, last_col,
                                       step_c)
                t_next_x = _border_t(ox, inv_dx, x0, col, step_c, resolution)
                t_next_y = _border_t(oy, inv_dy, y0, row, step_r, resolution)
                k = row * cols + col
            if not marked[b]:
                marked[b] = True
                touched[n_touched] = b
                n_touched += 1
            remaining = abs(last_col - col) + abs(last_row - row) + 1 - skip_last
            while remaining > 0:
                # the ray leaves this cell at its next border, or at t1 in the last cell (its borders lie
                # beyond)
                t_out = min(t_next_x, t_next_y, t1)
                low = oz + (t if rising else t_out) * dz
                bound = upper[k]
                upper[k] = low if low < bound else bound
                t = t_out
                remaining -= 1
                # step along x when its border comes first, but never past the last column (nor, so, past the
                # last row): round-off at a corner cannot walk the ray out of its box, or out of the grid.
                # Selects, not branches: which border comes first is a coin toss on a diagonal ray, and a
                # mispredicted branch costs more than the cell's whole update
                along_x = ((t_next_x < t_next_y) & (col != last_col)) | (row == last_row)
                col = col + step_c if along_x else col
                row = row if along_x else row + step_r
                k = k + (step_c if along_x else row_step)
                t_next_x = t_next_x + t_delta_x if along_x else t_next_x
                t_next_y = t_next_y if along_x else t_next_y + t_delta_y
                if (col >> BLOCK_SHIFT) != bc or (row >> BLOCK_SHIFT) != br:
                    break
            if remaining <= 0:
                break
            # the walk stepped into the next block, on a known cell
            on_cell = True
            bc = col >> BLOCK_SHIFT
            br = row >> BLOCK_SHIFT
            t_bx = _border_t(ox, inv_dx, x0, bc, step_c, block_side)
            t_by = _border_t(oy, inv_dy, y0, br, step_r, block_side)
    _refresh_blocks(upper, rows, cols, block_max, touched, n_touched)
    return visits


@numba.njit(cache=True, nogil=True, error_model="numpy")
def image_rays_kernel(ranges, valid, no_echo, origins, directions, rotation, translation, max_range):
    """A range image's rays in the world frame: the echoes' points with their line, the no-echo beams' far
    ends (``max_range`` along the beam) with theirs, and the lines' origins. ``origins`` (lines, 3) and
    ``directions`` (lines, beams, 3) are in the base frame; the pose maps p to rotation @ p + translation."""
    lines, beams = ranges.shape
    n = 0
    m = 0
    for i in range(lines):
        for j in range(beams):
            if valid[i, j]:
                n += 1
            elif no_echo[i, j]:
                m += 1
    world_origins = np.empty((lines, 3))
    for i in range(lines):
        for d in range(3):
            world_origins[i, d] = translation[d] + rotation[d, 0] * origins[i, 0] + rotation[d, 1] * origins[i, 1] \
                + rotation[d, 2] * origins[i, 2]
    points = np.empty((n, 3))
    point_line = np.empty(n, np.int64)
    far = np.empty((m, 3))
    far_line = np.empty(m, np.int64)
    a = 0
    b = 0
    for i in range(lines):
        r00 = rotation[0, 0]
        for j in range(beams):
            if not (valid[i, j] or no_echo[i, j]):
                continue
            ux = directions[i, j, 0]
            uy = directions[i, j, 1]
            uz = directions[i, j, 2]
            wx = r00 * ux + rotation[0, 1] * uy + rotation[0, 2] * uz
            wy = rotation[1, 0] * ux + rotation[1, 1] * uy + rotation[1, 2] * uz
            wz = rotation[2, 0] * ux + rotation[2, 1] * uy + rotation[2, 2] * uz
            if valid[i, j]:
                rho = ranges[i, j]
                points[a, 0] = world_origins[i, 0] + rho * wx
                points[a, 1] = world_origins[i, 1] + rho * wy
                points[a, 2] = world_origins[i, 2] + rho * wz
                point_line[a] = i
                a += 1
            else:
                far[b, 0] = world_origins[i, 0] + max_range * wx
                far[b, 1] = world_origins[i, 1] + max_range * wy
                far[b, 2] = world_origins[i, 2] + max_range * wz
                far_line[b] = i
                b += 1
    return points, point_line, far, far_line, world_origins


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _grow(box, x, y):
    box[0] = min(box[0], x)
    box[1] = max(box[1], x)
    box[2] = min(box[2], y)
    box[3] = max(box[3], y)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def extend_box_kernel(rows, box):
    """Grow ``box`` (x min, x max, y min, y max) to hold the x-y of every row of ``rows`` (N, ≥ 2) whose
    coordinates are all finite."""
    for i in range(rows.shape[0]):
        finite = True
        for j in range(rows.shape[1]):
            if not math.isfinite(rows[i, j]):
                finite = False
        if not finite:
            continue
        _grow(box, rows[i, 0], rows[i, 1])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reaches_kernel(points, point_line, far, far_line, origins, x0, x1, y0, y1, box):
    """(finite points, whether any finite point lies in the window or any ray's x-y box overlaps it), and
    ``box`` (x min, x max, y min, y max) grown to hold the x-y of every finite point, far end and origin: the
    scan's points land, and its rays pass, only inside it. One pass, where a second over the same rows would
    cost a twentieth of the whole fusion."""
    finite = 0
    reaches = False
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(points[i, 2])):
            continue
        finite += 1
        _grow(box, x, y)
        if reaches:
            continue
        if x0 <= x < x1 and y0 <= y < y1:
            reaches = True
            continue
        o = point_line[i]
        if max(x, origins[o, 0]) >= x0 and min(x, origins[o, 0]) < x1 and max(y, origins[o, 1]) >= y0 \
                and min(y, origins[o, 1]) < y1:
            reaches = True
    for i in range(far.shape[0]):
        x = far[i, 0]
        y = far[i, 1]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(far[i, 2])):
            continue
        _grow(box, x, y)
        if reaches:
            continue
        o = far_line[i]
        if max(x, origins[o, 0]) >= x0 and min(x, origins[o, 0]) < x1 and max(y, origins[o, 1]) >= y0 \
                and min(y, origins[o, 1]) < y1:
            reaches = True
    for o in range(origins.shape[0]):
        _grow(box, origins[o, 0], origins[o, 1])
    return finite, reaches


@numba.njit(cache=True, nogil=True, error_model="numpy")
def negative_obstacle_kernel(count, elevation, upper, resolution, tan_slope, max_step, radius, out):
    """Mark the unseen cells (no points) whose upper bound lies deeper than ``max_step`` below some passable
    ground within ``radius`` cells, once that ground is lowered by the steepest slope the rover climbs over
    the distance: driving from there into the shadow would drop further than the rover can, whatever the
    surface under the rays is (it lies below them)."""
    rows, cols = count.shape
    # how far the rover's steepest climb lowers the ground over each offset, once (not once per cell)
    width = 2 * radius + 1
    fall = np.empty((width, width))
    for dr in range(-radius, radius + 1):
        for dc in range(-radius, radius + 1):
            fall[dr + radius, dc + radius] = math.hypot(dr, dc) * resolution * tan_slope
    for r in range(rows):
        for c in range(cols):
            out[r, c] = 0.0
            bound = upper[r, c]
            if count[r, c] > 0 or not math.isfinite(bound):
                continue
            ground = -math.inf
            for dr in range(-radius, radius + 1):
                rr = r + dr
                if rr < 0 or rr >= rows:
                    continue
                for dc in range(-radius, radius + 1):
                    cc = c + dc
                    if cc < 0 or cc >= cols:
                        continue
                    h = elevation[rr, cc]
                    if math.isfinite(h):
                        lowered = h - fall[dr + radius, dc + radius]
                        if lowered > ground:
                            ground = lowered
            if ground > -math.inf and bound < ground - max_step:
                out[r, c] = 1.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def hidden_kernel(seen, lethal, cells, out):
    """The unseen cells within ``cells`` (Chebyshev distance) of a seen lethal cell: what a binary dilation of
    ``seen & lethal`` by the 3 × 3 square, ``cells`` times, keeps outside ``seen``."""
    rows, cols = seen.shape
    out[:] = False
    for r in range(rows):
        for c in range(cols):
            if not (seen[r, c] and lethal[r, c]):
                continue
            for rr in range(max(r - cells, 0), min(r + cells + 1, rows)):
                for cc in range(max(c - cells, 0), min(c + cells + 1, cols)):
                    if not seen[rr, cc]:
                        out[rr, cc] = True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _side_max(elevation, r, c, dr, dc, radius):
    """The highest known cell along the ray from (r, c) in steps (dr, dc), up to ``radius`` steps; NaN if none."""
    rows, cols = elevation.shape
    best = np.nan
    for k in range(1, radius + 1):
        rr = r + k * dr
        cc = c + k * dc
        if rr < 0 or rr >= rows or cc < 0 or cc >= cols:
            break
        v = elevation[rr, cc]
        if math.isfinite(v) and not (v <= best):
            best = v
    return best


@numba.njit(cache=True, nogil=True, error_model="numpy")
def depression_kernel(elevation, radius, out):
    """How far each known cell lies below the lower of the two highest points either side of it, along the
    line (of four: the axes and the diagonals) where that is deepest: the depth of a bowl or trench up to twice
    ``radius`` cells wide. Along a plane one side always runs downhill, so a slope has none; a line with no
    known cell on one side (the edge of what was seen) says nothing."""
    rows, cols = elevation.shape
    for r in range(rows):
        for c in range(cols):
            h = elevation[r, c]
            if not math.isfinite(h):
                out[r, c] = np.nan
                continue
            depth = 0.0
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                steps = radius if dr == 0 or dc == 0 else max(1, int(radius / math.sqrt(2.0) + 0.5))
                a = _side_max(elevation, r, c, dr, dc, steps)
                b = _side_max(elevation, r, c, -dr, -dc, steps)
                if math.isfinite(a) and math.isfinite(b):
                    depth = max(depth, min(a, b) - h)
            out[r, c] = depth


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _heap_push(levels, cells, size, level, cell):
    """Push (level, cell) onto the binary min-heap of the first ``size`` entries; returns the new size."""
    k = size
    while k > 0:
        parent = (k - 1) // 2
        if levels[parent] <= level:
            break
        levels[k] = levels[parent]
        cells[k] = cells[parent]
        k = parent
    levels[k] = level
    cells[k] = cell
    return size + 1


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _heap_pop(levels, cells, size):
    """Remove the lowest entry of the heap (read it from ``levels[0]``, ``cells[0]`` first); returns the new size."""
    size -= 1
    last_level = levels[size]
    last_cell = cells[size]
    k = 0
    while True:
        child = 2 * k + 1
        if child >= size:
            break
        if child + 1 < size and levels[child + 1] < levels[child]:
            child += 1
        if levels[child] >= last_level:
            break
        levels[k] = levels[child]
        cells[k] = cells[child]
        k = child
    if size > 0:
        levels[k] = last_level
        cells[k] = last_cell
    return size


@numba.njit(cache=True, nogil=True, error_model="numpy")
def spill_level_kernel(surface, out):
    """The level water poured on each cell of ``surface`` would stand at before it spilled: the least, over
    every 8-connected path of known cells from the cell to an outlet, of the highest surface on the path. An
    outlet is a known cell on the grid's edge or beside an unknown one (NaN), where water may run off into
    ground nobody has seen; unknown cells get NaN. The priority flood (each outlet at its own height, the
    lowest of the front taken next, a neighbour raised to the level it was reached at) gives every cell its
    level in one pass, O(n log n); a neighbour under the water goes to a plain queue at that level instead of
    the heap, so a basin's floor costs O(1) a cell (Barnes et al. 2014)."""
    rows, cols = surface.shape
    n = rows * cols
    levels = np.empty(n)
    cells = np.empty(n, np.int64)
    flooded = np.empty(n, np.int64)  # the plain queue: cells at the level of the cell that reached them
    done = np.zeros(n, np.bool_)
    size = 0
    for r in range(rows):
        for c in range(cols):
            out[r, c] = np.nan
            h = surface[r, c]
            if not math.isfinite(h):
                continue
            outlet = r == 0 or c == 0 or r == rows - 1 or c == cols - 1
            for dr in range(-1, 2):
                for dc in range(-1, 2):
                    if not outlet and not math.isfinite(surface[r + dr, c + dc]):
                        outlet = True
            if outlet:
                done[r * cols + c] = True
                out[r, c] = h
                size = _heap_push(levels, cells, size, h, r * cols + c)
    head = tail = 0
    while size > 0 or head < tail:
        if head < tail:
            cell = flooded[head]
            head += 1
        else:
            cell = cells[0]
            size = _heap_pop(levels, cells, size)
        r = cell // cols
        c = cell - r * cols
        level = out[r, c]
        for rr in range(max(r - 1, 0), min(r + 2, rows)):
            for cc in range(max(c - 1, 0), min(c + 2, cols)):
                k = rr * cols + cc
                h = surface[rr, cc]
                if done[k] or not math.isfinite(h):
                    continue
                done[k] = True
                if h <= level:
                    out[rr, cc] = level
                    flooded[tail] = k
                    tail += 1
                else:
                    out[rr, cc] = h
                    size = _heap_push(levels, cells, size, h, k)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def basin_kernel(count, mean, upper, obstacle, rows, cols, out):
    """``TerrainMap.basin``: each seen cell's depth below its spill level (:func:`spill_level_kernel`) over the
    surface of the seen cells' mean heights and the swept cells' upper bounds, an ``obstacle`` cell taken at the
    lowest height of the known ground beside it: an obstacle holds no water, the ground does (a closed room's
    walls are no crater rim, and a crater inside the room is still one). An obstacle with no known ground beside
    it (inside a boulder) takes the lowest height of the obstacles beside it that have one, ring by ring inward,
    so a boulder is no hole into unseen ground; one whose obstacles touch no known ground is unknown. NaN where
    not seen."""
    surface = np.empty((rows, cols))
    for k in range(rows * cols):
        # an obstacle's own height is never read: it stands where a ring below places it, or stays unknown
        surface[k // cols, k % cols] = (np.nan if obstacle[k] else mean[k, 2] if count[k] > 0
                                        else upper[k] if math.isfinite(upper[k]) else np.nan)
    # ring 0: the ground (known or not); ring 1: obstacles beside known ground; ring k: beside ring k - 1. Each
    # ring's cells are listed, so the rings cost O(cells) however thick an obstacle is.
    ring = np.where(obstacle, -1, 0).reshape(rows, cols)
    listed = np.empty(rows * cols, np.int64)  # the placed obstacles, ring after ring
    candidates = np.empty(rows * cols, np.int64)
    n_candidates = 0
    for k in range(rows * cols):
        if obstacle[k]:  # ring 1's candidates: every obstacle (one beside no known ground waits)
            candidates[n_candidates] = k
            n_candidates += 1
    size = current = 0
    while n_candidates:
        current += 1
        first = size
        for i in range(n_candidates):
            r, c = candidates[i] // cols, candidates[i] % cols
            lowest = np.inf
            for rr in range(max(r - 1, 0), min(r + 2, rows)):
                for cc in range(max(c - 1, 0), min(c + 2, cols)):
                    h = surface[rr, cc]
                    # NaN compares False: unknown ground gives no height
                    if ring[rr, cc] == current - 1 and h < lowest:
                        lowest = h
            if lowest < np.inf:
                surface[r, c] = lowest
                listed[size] = candidates[i]
                size += 1
        for i in range(n_candidates):  # the rest wait for a later ring
            ring[candidates[i] // cols, candidates[i] % cols] = -1
        for i in range(first, size):  # the placed ones join this ring
            ring[listed[i] // cols, listed[i] % cols] = current
        n_candidates = 0
        for i in range(first, size):
            r, c = listed[i] // cols, listed[i] % cols
            for nr in range(max(r - 1, 0), min(r + 2, rows)):
                for nc in range(max(c - 1, 0), min(c + 2, cols)):
                    if ring[nr, nc] == -1:
                        ring[nr, nc] = -2  # a candidate of the next ring, listed once
                        candidates[n_candidates] = nr * cols + nc
                        n_candidates += 1
    spill_level_kernel(surface, out)
    for k in range(rows * cols):
        r = k // cols
        c = k - r * cols
        if count[k] == 0:
            out[r, c] = np.nan
        elif obstacle[k]:
            out[r, c] = 0.0
        else:
            out[r, c] -= surface[r, c]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def merge_cells_kernel(count, mean, m2, z_min, z_max, upper, overhead, overhang, cols, o_count, o_mean, o_m2,
                       o_z_min, o_z_max, o_upper, o_overhead, o_overhang, o_rows, o_cols, r0, c0):
    """Fold another map's cells into this one's (Chan's parallel update), the other's cell (i, j) being this
    map's cell (r0 + i, c0 + j): one pass over the other's window, no temporaries of either map's size. Both
    TerrainMap.merge (one grid) and merge_windows (a window inside the union) fold here, so a merge does not
    depend on how the two maps' windows lie."""
    for i in range(o_rows):
        for j in range(o_cols):
            s = i * o_cols + j
            d = (r0 + i) * cols + c0 + j
            nb = o_count[s]
            if nb > 0:
                na = count[d]
                if na == 0:
                    for k in range(3):
                        mean[d, k] = o_mean[s, k]
                    for k in range(6):
                        m2[d, k] = o_m2[s, k]
                else:
                    fa = float(na)
                    fb = float(nb)
                    n = fa + fb
                    weight = fa * fb / n
                    share = fb / n
                    dx = o_mean[s, 0] - mean[d, 0]
                    dy = o_mean[s, 1] - mean[d, 1]
                    dz = o_mean[s, 2] - mean[d, 2]
                    m2[d, 0] = m2[d, 0] + o_m2[s, 0] + dx * dx * weight
                    m2[d, 1] = m2[d, 1] + o_m2[s, 1] + dx * dy * weight
                    m2[d, 2] = m2[d, 2] + o_m2[s, 2] + dx * dz * weight
                    m2[d, 3] = m2[d, 3] + o_m2[s, 3] + dy * dy * weight
                    m2[d, 4] = m2[d, 4] + o_m2[s, 4] + dy * dz * weight
                    m2[d, 5] = m2[d, 5] + o_m2[s, 5] + dz * dz * weight
                    mean[d, 0] = mean[d, 0] + dx * share
                    mean[d, 1] = mean[d, 1] + dy * share
                    mean[d, 2] = mean[d, 2] + dz * share
                count[d] = na + nb
            if o_z_min[s] < z_min[d]:
                z_min[d] = o_z_min[s]
            if o_z_max[s] > z_max[d]:
                z_max[d] = o_z_max[s]
            if o_upper[s] < upper[d]:
                upper[d] = o_upper[s]
            overhead[d] += o_overhead[s]
            overhang[d] += o_overhang[s]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _median_sorted(values, n):
    """np.median of the first ``n`` values, from a sorted copy (NaN for none)."""
    if n == 0:
        return np.nan
    part = np.sort(values[:n])
    return (part[(n - 1) // 2] + part[n // 2]) / 2.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def pockets_kernel(lethal, size, elevation, use_height, rise, out):
    """``fill_pockets`` in one pass: the 4-connected groups of non-lethal cells (flood fill in row-major order of
    their first cell), each one's bounding box, and for the small inland ones the medians of their finite heights
    and of their lethal 4-neighbours'; ``out`` (rows, cols) bool is set where a pocket lies."""
    rows, cols = lethal.shape
    n = rows * cols
    label = np.full(n, -1, np.int64)
    stack = np.empty(n, np.int64)
    members = np.empty(n, np.int64)
    ring_mark = np.full(n, -1, np.int64)
    own = np.empty(n)
    around = np.empty(n)
    out[:, :] = False
    group = 0
    for seed in range(n):
        if lethal.flat[seed] or label[seed] >= 0:
            continue
        label[seed] = group
        top = 0
        stack[top] = seed
        top += 1
        count = 0
        r0, r1, c0, c1 = rows, -1, cols, -1
        while top > 0:
            top -= 1
            k = stack[top]
            members[count] = k
            count += 1
            r = k // cols
            c = k - r * cols
            r0, r1, c0, c1 = min(r0, r), max(r1, r), min(c0, c), max(c1, c)
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):  # 4-connected: no way between corner-to-corner cells
                rr, cc = r + dr, c + dc
                if rr < 0 or rr >= rows or cc < 0 or cc >= cols:
                    continue
                j = rr * cols + cc
                if not lethal.flat[j] and label[j] < 0:
                    label[j] = group
                    stack[top] = j
                    top += 1
        small = r1 - r0 < size and c1 - c0 < size
        inland = r0 > 0 and c0 > 0 and r1 < rows - 1 and c1 < cols - 1
        if small and inland:
            pocket = True
            if use_height:
                n_own = 0
                n_ring = 0
                for m in range(count):
                    k = members[m]
                    h = elevation.flat[k]
                    if math.isfinite(h):
                        own[n_own] = h
                        n_own += 1
                    r = k // cols
                    c = k - r * cols
                    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                        j = (r + dr) * cols + (c + dc)  # inland: every neighbour is inside the array
                        if lethal.flat[j] and ring_mark[j] != group:
                            ring_mark[j] = group
                            h = elevation.flat[j]
                            if math.isfinite(h):
                                around[n_ring] = h
                                n_ring += 1
                a = _median_sorted(own, n_own)
                b = _median_sorted(around, n_ring)
                pocket = not (math.isfinite(a) and math.isfinite(b) and abs(a - b) <= rise)
            if pocket:
                for m in range(count):
                    out.flat[members[m]] = True
        group += 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def stats_kernel(count, mean, m2, z_min, z_max, x0, y0, resolution, cols, mean_out, covariance_out, z_min_out,
                 z_max_out):
    """``TerrainMap.stats`` per cell: the absolute mean (the corner-relative x-y mean put back on its cell), the
    covariance (co-moments over the count) and the z range, NaN where a cell has no points."""
    for k in range(count.shape[0]):
        if count[k] == 0:
            for j in range(3):
                mean_out[k, j] = np.nan
            for j in range(6):
                covariance_out[k, j] = np.nan
            z_min_out[k] = np.nan
            z_max_out[k] = np.nan
            continue
        n = np.float64(count[k])
        mean_out[k, 0] = (x0 + (k % cols) * resolution) + mean[k, 0]
        mean_out[k, 1] = (y0 + (k // cols) * resolution) + mean[k, 1]
        mean_out[k, 2] = mean[k, 2]
        for j in range(6):
            covariance_out[k, j] = m2[k, j] / n
        z_min_out[k] = z_min[k]
        z_max_out[k] = z_max[k]
