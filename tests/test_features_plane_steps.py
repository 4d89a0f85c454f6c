"""The plane-removed step and the highest point's rise (``features.layers.plane_steps``) against a plain-Python
reading of their definitions, on random grids with holes, degenerate planes and off-centre means, and a
hand-worked tie between equally flat planes."""

import math

import numpy as np
import pytest

from terrain_rl.features.layers import plane_steps
from terrain_rl.grid import GridSpec

nan = math.nan


def gradient_of(normal):
    """The plane's (dz/dx, dz/dy) from its normal; None where the normal is unknown or (near) horizontal."""
    nx, ny, nz = normal
    if not math.isfinite(nz) or abs(nz) <= 1e-6:
        return None
    return -nx / nz, -ny / nz


def above(drop, plane, dx, dy):
    """How far a cell stands above its neighbour (``drop``, m) once ``plane``'s rise over (dx, dy) is taken off."""
    return drop + plane[0] * dx + plane[1] * dy


def reference(h, mean_x, mean_y, z_max, normals, grid):
    """Each cell's plane step and highest-point rise, from the definitions, cell by cell."""
    rows, cols = h.shape
    planes = [[gradient_of((normals[0][r, c], normals[1][r, c], normals[2][r, c])) for c in range(cols)]
              for r in range(rows)]
    step, rise = np.full(h.shape, nan), np.full(h.shape, nan)
    for r in range(rows):
        for c in range(cols):
            if not math.isfinite(h[r, c]):
                continue
            own = planes[r][c]
            residuals, predictions, candidates = [], [], [own] if own else []
            for rr in (r - 1, r, r + 1):  # row by row, as "first" is read below
                for cc in (c - 1, c, c + 1):
                    if (rr, cc) == (r, c) or not (0 <= rr < rows and 0 <= cc < cols) or not math.isfinite(h[rr, cc]):
                        continue
                    dx, dy = mean_x[rr, cc] - mean_x[r, c], mean_y[rr, cc] - mean_y[r, c]
                    drop = h[r, c] - h[rr, cc]  # how far this cell stands above the neighbour
                    other = planes[rr][cc]
                    if own and other:
                        residual = min(above(drop, own, dx, dy), above(drop, other, dx, dy))
                    elif own:
                        residual = above(drop, own, dx, dy)
                    elif other:
                        residual = min(above(drop, other, dx, dy), drop)
                    else:
                        residual = drop
                    residuals.append(max(residual, 0.0))
                    if other:
                        predictions.append(h[rr, cc] - other[0] * dx - other[1] * dy)
                        candidates.append(other)
                    else:
                        predictions.append(h[rr, cc])
            if residuals:
                step[r, c] = max(residuals)
            if not math.isfinite(z_max[r, c]):
                continue
            ground = min(h[r, c], float(np.median(predictions))) if predictions else h[r, c]
            # the flattest plane, the first one met at a tie (the cell's own, then its neighbours row by row)
            gx, gy = min(candidates, key=lambda g: math.hypot(*g)) if candidates else (0.0, 0.0)
            left, bottom = grid.origin[0] + c * grid.resolution, grid.origin[1] + r * grid.resolution
            reach_x = max(mean_x[r, c] - left, left + grid.resolution - mean_x[r, c])
            reach_y = max(mean_y[r, c] - bottom, bottom + grid.resolution - mean_y[r, c])
            rise[r, c] = max(z_max[r, c] - ground - abs(gx) * reach_x - abs(gy) * reach_y, 0.0)
    return step, rise


def random_grid(seed, shape, resolution, origin):
    rng = np.random.default_rng(seed)
    grid = GridSpec(origin, resolution, shape)
    rows, cols = shape
    xs, ys = grid.cell_centers()
    cx, cy = np.meshgrid(xs, ys)
    h = 0.3 * cx - 0.2 * cy + rng.normal(0.0, 0.05, shape) + np.where(rng.random(shape) < 0.15, 0.3, 0.0)
    h[rng.random(shape) < 0.3] = nan  # holes
    h[0:3, 0:3] = nan  # a cell with no known neighbour, and two with one each
    h[1, 1] = 0.4
    h[0:3, 4:8] = nan
    h[1, 5], h[1, 6] = 0.1, 0.5
    mean_x = cx + rng.uniform(-0.45, 0.45, shape) * resolution
    mean_y = cy + rng.uniform(-0.45, 0.45, shape) * resolution
    g = rng.normal(0.0, 0.4, (2,) + shape)
    normal = np.stack([-g[0], -g[1], np.ones(shape)]) / np.sqrt(g[0] ** 2 + g[1] ** 2 + 1.0)
    normal *= np.where(rng.random(shape) < 0.5, -1.0, 1.0)  # a PCA normal's sign is arbitrary
    pick = rng.random(shape)
    normal[:, pick < 0.1] = nan
    near_flat = (pick >= 0.1) & (pick < 0.25)  # planes at and beside the verticality cut-off
    normal[2, near_flat] = rng.choice([0.0, 1e-6, -1e-6, 1e-7, 2e-6], size=int(near_flat.sum()))
    normal[:, 1, 5:7] = nan  # the pair has no plane between them: their rise has no slack
    z_max = h + rng.uniform(0.0, 0.3, shape)
    z_max[rng.random(shape) < 0.1] = nan
    z_max[1, 1], z_max[1, 5], z_max[1, 6] = 0.4, 0.9, 0.55  # (1, 1): no rise at all
    return h, mean_x, mean_y, z_max, (normal[0], normal[1], normal[2]), grid


@pytest.mark.parametrize("seed, shape, resolution, origin", [
    (0, (9, 11), 0.25, (-3.7, 12.1)),
    (1, (12, 7), 1.3, (250.0, -40.5)),
    (2, (6, 9), 0.05, (0.0, 0.0)),
])
def test_plane_steps_follow_their_definitions_on_random_grids_with_holes_and_degenerate_planes(
        seed, shape, resolution, origin):
    h, mean_x, mean_y, z_max, normals, grid = random_grid(seed, shape, resolution, origin)
    out = plane_steps(h, mean_x, mean_y, z_max, normals, grid)
    step, rise = reference(h, mean_x, mean_y, z_max, normals, grid)
    np.testing.assert_allclose(out["step_plane"], step, rtol=0, atol=1e-12, equal_nan=True)
    np.testing.assert_allclose(out["max_rise"], rise, rtol=0, atol=1e-12, equal_nan=True)
    # the draw reaches every case: no known neighbour, one, many; rises above and at zero; planes too steep to use
    known = np.isfinite(h)
    neighbours = sum(np.roll(np.roll(np.pad(known, 1), dr, 0), dc, 1)[1:-1, 1:-1]
                     for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0))
    assert {0, 1, 2, 3, 4} <= set(neighbours[known].tolist())  # medians of odd and even counts
    assert np.any(rise > 0.01) and np.any(rise == 0.0) and np.any(step > 0.1)


@pytest.mark.parametrize("planes", [
    {(0, 1): (0.1, 0.0), (2, 1): (0.0, 0.1)},  # above and below the centre: the row below is met first
    {(1, 0): (0.1, 0.0), (1, 2): (0.0, 0.1)},  # left and right of it, in its own row: the left one first
], ids=["two rows", "one row"])
def test_at_a_tie_the_rise_takes_the_first_of_the_flattest_planes_row_by_row(planes):
    # 1 m cells; every height 0; the centre's mean sits 0.8 m from its cell's bottom edge, 0.5 m from its sides;
    # two equally flat planes, one tilted along x, one along y, so the slack tells which was taken
    grid = GridSpec((0.0, 0.0), 1.0, (3, 3))
    xs, ys = grid.cell_centers()
    mean_x, mean_y = np.meshgrid(xs, ys)
    mean_y[1, 1] = 1.8
    h = np.zeros((3, 3))
    z_max = np.full((3, 3), nan)
    z_max[1, 1] = 1.0
    normals = [np.full((3, 3), nan) for _ in range(3)]
    for (r, c), (gx, gy) in planes.items():
        norm = math.sqrt(gx * gx + gy * gy + 1.0)
        normals[0][r, c], normals[1][r, c], normals[2][r, c] = -gx / norm, -gy / norm, 1.0 / norm
    rise = plane_steps(h, mean_x, mean_y, z_max, normals, grid)["max_rise"][1, 1]
    # predictions: six flat neighbours 0 and the two planes' (at most 0.1 either way): their median 0, so the ground
    # is 0; the slack is the first plane's, tilted along x, 0.1 × the 0.5 m across: 1 − 0 − 0.05 (with the other,
    # along y, 0.1 × 0.8: 0.92)
    assert rise == pytest.approx(0.95, abs=1e-12)
