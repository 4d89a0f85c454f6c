import numpy as np
import pytest
from conftest import dyadic
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from terrain_rl import GridSpec, InputError, bin_points


def test_gridspec_conventions():
    grid = GridSpec(origin=(1.0, -2.0), resolution=0.5, shape=(4, 6))
    assert grid.extent == (1.0, 4.0, -2.0, 0.0)
    row, col, inside = grid.world_to_cell([1.1, 3.9, 0.9], [-1.9, -0.1, -1.0])
    # rows follow y, columns follow x; cell (0, 0) is the lower-left one
    assert row.tolist()[:2] == [0, 3] and col.tolist()[:2] == [0, 5]
    assert inside.tolist() == [True, True, False]
    x, y = grid.cell_to_world(0, 0)
    assert (x, y) == (1.25, -1.75)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(origin=(0, 0), resolution=0.0, shape=(2, 2)), "resolution"),
        (dict(origin=(0, 0), resolution=-1.0, shape=(2, 2)), "resolution"),
        (dict(origin=(0, 0), resolution=1.0, shape=(0, 2)), "shape"),
        (dict(origin=(np.nan, 0), resolution=1.0, shape=(2, 2)), "origin"),
    ],
)
def test_gridspec_rejects_bad_parameters(kwargs, message):
    with pytest.raises(InputError, match=message):
        GridSpec(**kwargs)


def test_covering_is_the_papers_100_by_100(rng):
    points = rng.uniform([0, 0, 0], [8, 3, 1], size=(5000, 3))
    grid = GridSpec.covering(points)
    assert grid.shape == (100, 100)
    assert np.all(grid.contains(points[:, 0], points[:, 1]))
    stats = bin_points(points, grid)
    assert stats.count.sum() == 5000 and stats.points_outside == 0


def test_covering_with_resolution_and_errors(rng):
    points = rng.uniform(0, 4, size=(100, 3))
    grid = GridSpec.covering(points, resolution=0.5)
    assert grid.resolution == 0.5 and np.all(grid.contains(points[:, 0], points[:, 1]))
    with pytest.raises(InputError, match="zero cells|positive integer"):
        GridSpec.covering(points, cells=0)
    with pytest.raises(InputError, match="resolution"):
        GridSpec.covering(points, resolution=-0.1)
    with pytest.raises(InputError, match="zero x-y extent"):
        GridSpec.covering(np.ones((3, 3)))


def test_bin_points_matches_per_cell_numpy(rng):
    points = rng.normal(size=(3000, 3)) * [2, 2, 0.1]
    grid = GridSpec.covering(points, cells=8)
    stats = bin_points(points, grid)
    row, col, inside = grid.world_to_cell(points[:, 0], points[:, 1])
    for r, c in [(3, 3), (4, 5), (2, 4)]:
        member = points[inside & (row == r) & (col == c)]
        assert stats.count[r, c] == len(member)
        np.testing.assert_allclose(stats.mean[r, c], member.mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(stats.covariance_matrix()[r, c], np.cov(member.T, bias=True), atol=1e-14)
        assert stats.z_min[r, c] == member[:, 2].min() and stats.z_max[r, c] == member[:, 2].max()
    empty = stats.count == 0
    assert np.isnan(stats.mean[empty]).all() and np.isnan(stats.covariance[empty]).all()


def test_shift_by_a_million_metres_changes_nothing(rng):
    points = dyadic(rng.normal(size=(20000, 3)) * [3, 3, 0.05])
    grid = GridSpec(origin=(-10.0, -10.0), resolution=0.25, shape=(80, 80))
    shift = np.array([1e6, 1e6, 1e6])
    base = bin_points(points, grid)
    moved = bin_points(points + shift, GridSpec((grid.origin[0] + 1e6, grid.origin[1] + 1e6), 0.25, (80, 80)))
    np.testing.assert_array_equal(base.count, moved.count)
    occupied = base.count > 0
    scale = np.nanmax(np.abs(base.covariance))
    assert np.nanmax(np.abs(base.covariance - moved.covariance)) <= 1e-9 * scale
    rel = np.abs((moved.mean[occupied] - shift) - base.mean[occupied]) / (np.abs(base.mean[occupied]) + 1.0)
    assert rel.max() <= 1e-9
    np.testing.assert_allclose(moved.z_min[occupied] - 1e6, base.z_min[occupied], atol=1e-9)


def test_nonfinite_points_are_dropped_and_counted(rng):
    points = rng.uniform(0, 1, size=(100, 3))
    points[[3, 7, 9], [0, 2, 1]] = [np.nan, np.inf, -np.inf]
    grid = GridSpec((0, 0), 0.25, (4, 4))
    stats = bin_points(points, grid)
    assert stats.points_dropped_nonfinite == 3 and stats.count.sum() == 97


@pytest.mark.parametrize(
    "points, message",
    [
        (np.empty((0, 3)), "empty"),
        (np.full((5, 3), np.nan), "NaN"),
        (np.ones((5, 2)), r"shape \(N, 3\)"),
        (np.array([[100.0, 100.0, 0.0]]), "none of the"),
    ],
)
def test_bad_clouds_give_clear_errors(points, message):
    with pytest.raises(ValueError, match=message):
        bin_points(points, GridSpec((0, 0), 1.0, (3, 3)))


finite = st.floats(-50, 50, allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 300), st.just(3)), elements=finite))
def test_counts_sum_to_points_inside(points):
    grid = GridSpec((-20.0, -20.0), 2.0, (20, 20))
    inside = grid.contains(points[:, 0], points[:, 1])
    if not inside.any():
        with pytest.raises(InputError):
            bin_points(points, grid)
        return
    stats = bin_points(points, grid)
    assert stats.count.sum() == inside.sum() == stats.points_used
    assert stats.points_outside == len(points) - inside.sum()


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_point_order_changes_no_layer(seed):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(500, 3))
    grid = GridSpec((-3.0, -3.0), 0.5, (12, 12))
    a = bin_points(points, grid)
    b = bin_points(points[rng.permutation(len(points))], grid)
    np.testing.assert_array_equal(a.count, b.count)
    np.testing.assert_allclose(a.mean, b.mean, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-9, atol=1e-14)
    np.testing.assert_array_equal(a.z_min, b.z_min)
