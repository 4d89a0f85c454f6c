"""GridSpec: the grid's geometry, worked by hand, and its refusals of bad arguments."""

import numpy as np
import pytest

import terrain_rl
from terrain_rl import GridSpec, InputError
from terrain_rl.grid import as_points

nan = np.nan


@pytest.fixture
def grid():
    # 3 rows along y from y0 = -2, 4 columns along x from x0 = 10, cells of 0.5 m: x 10 … 12, y -2 … -0.5
    return GridSpec((10.0, -2.0), 0.5, (3, 4))


def test_size_extent_and_centres_of_a_rectangular_grid(grid):
    assert (grid.rows, grid.cols, grid.size) == (3, 4, 12)
    assert grid.extent == (10.0, 12.0, -2.0, -0.5)
    x, y = grid.cell_centers()
    np.testing.assert_array_equal(x, [10.25, 10.75, 11.25, 11.75])
    np.testing.assert_array_equal(y, [-1.75, -1.25, -0.75])
    np.testing.assert_array_equal(grid.cell_to_world([0, 2], [3, 0]), ([11.75, 10.25], [-1.75, -0.75]))


def test_world_to_cell_uses_half_open_cells_and_zero_indices_outside(grid):
    x = np.array([10.0, 11.999, 12.0, 9.999, 10.5, 11.0, nan])
    y = np.array([-2.0, -0.501, -1.0, -1.0, -0.5, -2.001, -1.0])
    row, col, inside = grid.world_to_cell(x, y)
    np.testing.assert_array_equal(inside, [True, True, False, False, False, False, False])
    np.testing.assert_array_equal(row[:2], [0, 2])
    np.testing.assert_array_equal(col[:2], [0, 3])
    # outside points index cell (0, 0), so grid[row, col] is always a valid lookup under the mask
    np.testing.assert_array_equal(row[2:], 0)
    np.testing.assert_array_equal(col[2:], 0)
    assert row.dtype == np.intp and col.dtype == np.intp
    np.testing.assert_array_equal(grid.contains(x, y), inside)


def test_cell_of_one_point_is_world_to_cell_of_it(grid):
    x = [10.0, 11.999, 12.0, 9.999, 10.5, 11.0, nan, 10.2, float("inf")]
    y = [-2.0, -0.501, -1.0, -1.0, -0.5, -2.001, -1.0, nan, -1.0]
    assert [grid.cell_of(a, b) for a, b in zip(x, y, strict=True)] == [(0, 0), (2, 3)] + [None] * 7
    rng = np.random.default_rng(1)
    xs, ys = rng.uniform(9.5, 12.5, 300), rng.uniform(-2.5, 0.0, 300)
    row, col, inside = grid.world_to_cell(xs, ys)
    expected = [(int(r), int(c)) if i else None for r, c, i in zip(row, col, inside, strict=True)]
    assert [grid.cell_of(float(a), float(b)) for a, b in zip(xs, ys, strict=True)] == expected
    assert 0 < inside.sum() < 300


def test_round_trip_through_a_dict(grid):
    assert GridSpec.from_dict(grid.to_dict()) == grid
    assert grid.to_dict() == {"origin": [10.0, -2.0], "resolution": 0.5, "shape": [3, 4]}


@pytest.mark.parametrize("kwargs, word", [
    (dict(origin=(0.0,), resolution=1.0, shape=(2, 2)), "origin"),
    (dict(origin=None, resolution=1.0, shape=(2, 2)), "origin"),
    (dict(origin=(0.0, "x"), resolution=1.0, shape=(2, 2)), "origin"),
    (dict(origin=(0.0, 0.0), resolution="fine", shape=(2, 2)), "resolution"),
    (dict(origin=(nan, 0.0), resolution=1.0, shape=(2, 2)), "finite"),
    (dict(origin=(0.0, np.inf), resolution=1.0, shape=(2, 2)), "finite"),
    (dict(origin=(0.0, 0.0, 0.0), resolution=1.0, shape=(2, 2)), "origin"),
    (dict(origin=(0.0, 0.0), resolution=0.0, shape=(2, 2)), "resolution"),
    (dict(origin=(0.0, 0.0), resolution=-0.5, shape=(2, 2)), "resolution"),
    (dict(origin=(0.0, 0.0), resolution=np.inf, shape=(2, 2)), "resolution"),
    (dict(origin=(0.0, 0.0), resolution=1.0, shape=(0, 2)), "shape"),
    (dict(origin=(0.0, 0.0), resolution=1.0, shape=(2, 0)), "shape"),
    (dict(origin=(0.0, 0.0), resolution=1.0, shape=(2.5, 2)), "shape"),
    (dict(origin=(0.0, 0.0), resolution=1.0, shape=(2,)), "shape"),
])
def test_bad_grids_are_refused_by_name(kwargs, word):
    with pytest.raises(InputError, match=word):
        GridSpec(**kwargs)


def test_a_one_cell_grid_is_a_grid():
    one = GridSpec((0.0, 0.0), 0.1, (1, 1))
    assert one.size == 1 and one.contains(0.05, 0.05)


def test_covering_with_a_resolution_reaches_the_farthest_point_and_the_margin():
    cloud = np.array([[1.0, 2.0, 0.0], [3.0, 2.5, 0.0]])
    grid = GridSpec.covering(cloud, resolution=0.5, margin=0.25)
    assert grid.origin == (0.75, 1.75)
    # x extent 0.75 … 3.25 is 5 cells wide, plus one so a point on the upper edge is inside
    assert grid.shape == (3, 6)
    assert grid.contains(cloud[:, 0], cloud[:, 1]).all()
    for bad in (0.0, -1.0, nan):
        with pytest.raises(InputError, match="resolution"):
            GridSpec.covering(cloud, resolution=bad)


def test_covering_with_cells_is_square_centred_and_holds_every_point():
    cloud = np.array([[0.0, 0.0, 0.0], [4.0, 1.0, 0.0], [2.0, 0.5, 0.0]])
    grid = GridSpec.covering(cloud, cells=8, margin=0.0)
    assert grid.shape == (8, 8)
    assert grid.resolution == pytest.approx(0.5, rel=1e-8) and grid.resolution > 0.5  # widened by a hair
    x0, x1, y0, y1 = grid.extent
    assert (x0 + x1) / 2 == pytest.approx(2.0, abs=1e-12) and (y0 + y1) / 2 == pytest.approx(0.5, abs=1e-12)
    assert grid.contains(cloud[:, 0], cloud[:, 1]).all()
    assert GridSpec.covering(cloud, cells=1).shape == (1, 1)
    for bad in (0, -3, 2.5, None):
        with pytest.raises(InputError, match="cells"):
            GridSpec.covering(cloud, cells=bad)


def test_covering_a_cloud_of_one_spot_needs_a_resolution():
    spot = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.3]])
    with pytest.raises(InputError, match="zero x-y extent"):
        GridSpec.covering(spot)
    assert GridSpec.covering(np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]), cells=2).resolution > 0.25


def test_a_cloud_wider_than_any_survey_is_refused_and_trimming_keeps_its_bulk():
    # one corrupt coordinate (a 1e300 from a broken record) used to overflow the features deep inside numpy
    rng = np.random.default_rng(0)
    cloud = np.column_stack([rng.uniform(0, 10, (2000, 2)), rng.normal(0, 0.01, 2000)])
    cloud[7] = (1e300, 5.0, 0.0)
    for kwargs in ({}, {"resolution": 0.5}):
        with pytest.raises(InputError, match=r"spans 1e\+300 m × 9.99 m in x-y.*trim=0.001"):
            GridSpec.covering(cloud, **kwargs)
    with pytest.raises(InputError, match="more than any survey"):
        terrain_rl.build_costmap(cloud)
    grid = GridSpec.covering(cloud, resolution=0.5, trim=0.001)
    assert grid.extent[1] < 12.0  # the bulk, 0 … 10 m, not the outlier
    wide = np.array([[0.0, 0.0, 0.0], [3.9e6, 1.0, 0.0]])  # a country-wide span is still a grid
    assert GridSpec.covering(wide, cells=10).resolution == pytest.approx(3.9e5, rel=1e-6)


@pytest.mark.parametrize("bad, word", [(np.zeros((3, 2)), "shape"), (np.zeros(3), "shape"),
                                       ([["a", "b", "c"]], "numeric"), ([[1.0, 2.0, {}]], "numeric")])
def test_as_points_refuses_what_is_not_n_by_3_numbers(bad, word):
    with pytest.raises(InputError, match=word):
        as_points(bad)
