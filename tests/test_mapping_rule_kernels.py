"""The world map's depression and shadow rules, kernel by kernel, against plain readings of their definitions.

Each kernel is called directly on random layers (so only its own code is compiled: the rules' mutation target
runs these first), and compared with a NumPy statement of what its docstring says, written without its loops.
"""

import math

import numpy as np
import pytest

from terrain_rl.mapping._kernels import depression_kernel, negative_obstacle_kernel

LINES = ((0, 1), (1, 0), (1, 1), (1, -1))  # the axes and the diagonals


def shifted(values, dr, dc):
    """``values`` moved so that cell (r, c) holds values[r + dr, c + dc], NaN where that lies off the array."""
    rows, cols = values.shape
    out = np.full(values.shape, np.nan)
    r0, r1 = max(0, -dr), min(rows, rows - dr)
    c0, c1 = max(0, -dc), min(cols, cols - dc)
    if r0 < r1 and c0 < c1:
        out[r0:r1, c0:c1] = values[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
    return out


def side_highest(elevation, dr, dc, steps):
    """The highest known cell 1 … ``steps`` cells along (dr, dc) from each cell (NaN where none is known)."""
    stack = np.stack([shifted(elevation, k * dr, k * dc) for k in range(1, steps + 1)])
    with np.errstate(all="ignore"):
        best = np.nanmax(np.where(np.isnan(stack), -np.inf, stack), axis=0)
    return np.where(np.isfinite(best), best, np.nan)


def depression_by_definition(elevation, radius):
    """The depth of each known cell below the lower of the highest known cells either side of it, up to
    ``radius`` cells along an axis (the nearest whole number of diagonal steps to the same distance along a
    diagonal, at least one), on the line where that is deepest; 0 where no line has known cells on both sides
    or every line rises on one side only; NaN where the cell itself is unknown."""
    depth = np.zeros(elevation.shape)
    for dr, dc in LINES:
        steps = radius if 0 in (dr, dc) else max(1, round(radius / math.sqrt(2.0)))
        a, b = side_highest(elevation, dr, dc, steps), side_highest(elevation, -dr, -dc, steps)
        both = np.isfinite(a) & np.isfinite(b)
        depth = np.where(both, np.maximum(depth, np.fmin(a, b) - elevation), depth)
    return np.where(np.isfinite(elevation), depth, np.nan)


def depression(elevation, radius):
    out = np.full(elevation.shape, -7.0)  # never a depth: every cell must be written
    depression_kernel(np.ascontiguousarray(elevation), radius, out)
    return out


@pytest.mark.parametrize("radius", [1, 2, 3, 4, 6])
def test_the_depression_is_the_depth_below_the_lower_side_along_the_deepest_line(radius):
    rng = np.random.default_rng(radius)
    deep = 0
    for k in range(25):
        shape = (int(rng.integers(1, 19)), int(rng.integers(1, 19)))
        elevation = rng.normal(0.0, 0.2, shape)
        if k % 3 == 0:
            elevation = np.round(elevation, 1)  # ties between sides and the cell
        elevation[rng.random(shape) < rng.uniform(0.0, 0.6)] = np.nan
        want = depression_by_definition(elevation, radius)
        np.testing.assert_allclose(depression(elevation, radius), want, rtol=0, atol=1e-12, err_msg=f"map {k}")
        deep += int(np.sum(want > 0))
    assert deep > 100


def test_a_trench_is_as_deep_as_its_lower_bank_within_reach_and_a_slope_is_no_trench():
    elevation = np.zeros((9, 9))
    elevation[:, 4] = -0.3  # a trench along the columns
    elevation[:, 2] = 0.2  # its far bank's crest, two cells out
    got = depression(elevation, 2)
    np.testing.assert_allclose(got[:, 4], 0.3)  # the lower bank (0) sets the depth, not the crest
    got = depression(elevation, 1)
    np.testing.assert_allclose(got[:, 4], 0.3)
    np.testing.assert_allclose(got[:, 3], 0.0)  # one cell out: above the trench on one side
    ramp = np.add.outer(np.arange(7) * 0.1, np.arange(7) * 0.05)
    np.testing.assert_allclose(depression(ramp, 3), 0.0)


def test_a_side_with_nothing_known_says_nothing_however_deep_the_cell():
    elevation = np.full((5, 5), np.nan)
    elevation[2, 2] = -1.0
    elevation[2, 0:2] = 0.5  # known on the left only
    got = depression(elevation, 2)
    assert got[2, 2] == 0.0 and np.isnan(got[0, 0])
    elevation[2, 4] = 0.4  # and now on the right, at the reach's end
    assert depression(elevation, 2)[2, 2] == pytest.approx(1.4)
    assert depression(elevation, 1)[2, 2] == 0.0  # out of a one-cell reach


def test_a_diagonal_reads_the_nearest_whole_number_of_steps_to_the_reach():
    # radius 3 along an axis is 2 diagonal steps (3 / sqrt 2 = 2.12); radius 4 is 3 (2.83)
    for radius, steps in ((3, 2), (4, 3)):
        elevation = np.full((9, 9), np.nan)
        elevation[4, 4] = 0.0
        elevation[4 - steps, 4 - steps] = elevation[4 + steps, 4 + steps] = 0.5
        elevation[4 - steps - 1, 4 - steps - 1] = elevation[4 + steps + 1, 4 + steps + 1] = 2.0
        assert depression(elevation, radius)[4, 4] == pytest.approx(0.5)


def negative_by_definition(count, elevation, upper, resolution, tan_slope, max_step, radius):
    """1 where a cell without points has a finite upper bound more than ``max_step`` below the highest known
    height within ``radius`` cells (the square), each lowered by ``tan_slope`` times its distance; else 0."""
    ground = np.full(count.shape, -np.inf)
    for dr in range(-radius, radius + 1):
        for dc in range(-radius, radius + 1):
            h = shifted(elevation, dr, dc) - math.hypot(dr, dc) * resolution * tan_slope
            ground = np.where(np.isfinite(h), np.maximum(ground, h), ground)
    with np.errstate(invalid="ignore"):
        marked = (count == 0) & np.isfinite(upper) & np.isfinite(ground) & (upper < ground - max_step)
    return marked.astype(float)


def negative(count, elevation, upper, resolution, tan_slope, max_step, radius):
    out = np.full(count.shape, -7.0)
    negative_obstacle_kernel(count, elevation, upper, resolution, tan_slope, max_step, radius, out)
    return out


@pytest.mark.parametrize("radius", [1, 2, 4])
def test_a_shadow_is_a_negative_obstacle_when_its_bound_lies_a_step_below_the_ground_less_the_slope(radius):
    rng = np.random.default_rng(10 + radius)
    marked = unmarked_shadows = 0
    for k in range(30):
        shape = (int(rng.integers(1, 21)), int(rng.integers(1, 21)))
        count = np.where(rng.random(shape) < 0.5, rng.integers(1, 9, shape), 0).astype(np.int64)
        elevation = np.where(count > 0, rng.normal(0.0, 0.15, shape), np.nan)
        elevation[(count > 0) & (rng.random(shape) < 0.1)] = np.nan  # seen, but no height (not ground)
        upper = rng.normal(-0.2, 0.3, shape)
        upper[rng.random(shape) < 0.2] = np.inf  # no ray passed over
        resolution, tan_slope = float(rng.choice([0.1, 0.25, 0.5])), math.tan(math.radians(rng.uniform(5, 30)))
        args = (count, elevation, upper, resolution, tan_slope, 0.1, radius)
        want = negative_by_definition(*args)
        np.testing.assert_array_equal(negative(*args), want, err_msg=f"map {k}")
        marked += int(want.sum())
        unmarked_shadows += int(np.sum((want == 0) & (count == 0) & np.isfinite(upper)))
    assert marked > 50 and unmarked_shadows > 50


def test_far_ground_must_clear_the_bound_by_the_slope_it_would_climb_on_the_way():
    count = np.zeros((1, 5), np.int64)
    count[0, 0] = 3
    elevation = np.full((1, 5), np.nan)
    elevation[0, 0] = 0.0
    upper = np.full((1, 5), -0.35)
    # 0.25 m cells, 20 % grade: the ground four cells (1 m) off falls to -0.2, a step more is -0.3
    got = negative(count, elevation, upper, 0.25, 0.2, 0.1, 4)
    np.testing.assert_array_equal(got, [[0, 1, 1, 1, 1]])
    upper[0, 4] = -0.29  # above that, so the far shadow may be a slope down
    assert negative(count, elevation, upper, 0.25, 0.2, 0.1, 4)[0, 4] == 0
    upper[0, 4] = -0.35
    assert negative(count, elevation, upper, 0.25, 0.2, 0.1, 3)[0, 4] == 0  # and beyond a 3-cell reach
    # a bound exactly a step below the ground is a drop the rover can take: deeper than a step, not as deep
    flat = np.full((1, 3), 0.25)
    flat[0, 0] = np.nan
    np.testing.assert_array_equal(negative(count[:, :3], np.array([[0.5, np.nan, np.nan]]), flat, 0.25, 0.0, 0.25,
                                           2), [[0, 0, 0]])
    flat[0, 2] = 0.125
    np.testing.assert_array_equal(negative(count[:, :3], np.array([[0.5, np.nan, np.nan]]), flat, 0.25, 0.0, 0.25,
                                           2), [[0, 0, 1]])
