"""Per-point saliency features: agreement with a direct eigen-decomposition, scales, offsets, bad input."""

import warnings

import numpy as np
import pytest
from conftest import dyadic
from scipy.spatial import cKDTree

from terrain_rl.errors import InputError
from terrain_rl.features import bin_points, grid_features
from terrain_rl.features.cells import CELL_FEATURES, cell_feature_table
from terrain_rl.features.points import POINT_FEATURES, point_features
from terrain_rl.grid import GridSpec


def surface_cloud(rng, n=4000, size=6.0, noise=0.01):
    xy = rng.uniform(0, size, (n, 2))
    z = 0.2 * np.sin(xy[:, 0]) + 0.1 * np.cos(xy[:, 1]) + rng.normal(0, noise, n)
    return np.column_stack([xy, z])


def reference_features(neighbourhood, point):
    cov = np.cov(neighbourhood.T, bias=True)
    values, vectors = np.linalg.eigh(cov)
    lam = values[::-1]
    normal = vectors[:, 0]
    dz = neighbourhood[:, 2] - point[2]
    return np.array([(lam[0] - lam[1]) / lam[0], (lam[1] - lam[2]) / lam[0], lam[2] / lam[0],
                     1 - abs(normal[2]), np.sqrt(cov[2, 2]), dz.max() - dz.min(), -dz.min(), dz.max()])


def test_radius_features_match_direct_eigendecomposition(rng):
    points = surface_cloud(rng)
    table = point_features(points, radius=0.3)
    assert table.names == tuple(f"{f}@0.3" for f in POINT_FEATURES)
    tree = cKDTree(points)
    for i in rng.choice(len(points), 25, replace=False):
        members = tree.query_ball_point(points[i], 0.3)
        assert table.neighbors[i, 0] == len(members)
        np.testing.assert_allclose(table.values[i], reference_features(points[members], points[i]),
                                   rtol=1e-9, atol=1e-12)


def test_knn_features_match_direct_eigendecomposition(rng):
    points = surface_cloud(rng)
    table = point_features(points, k=12)
    _, index = cKDTree(points).query(points[:20], k=12)
    assert (table.neighbors[:, 0] == 12).all()
    for i in range(20):
        np.testing.assert_allclose(table.values[i], reference_features(points[index[i]], points[i]),
                                   rtol=1e-9, atol=1e-12)


def test_each_scale_of_a_multiscale_run_equals_its_single_scale_run(rng):
    points = surface_cloud(rng)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        multi = point_features(points, scales=(0.4, 0.2))
        for radius in (0.2, 0.4):
            single = point_features(points, radius=radius)
            cols = [multi.names.index(f"{f}@{radius:g}") for f in POINT_FEATURES]
            np.testing.assert_array_equal(multi.values[:, cols], single.values)


def test_projected_coordinate_offsets_change_nothing(rng):
    points = dyadic(surface_cloud(rng, n=2000))
    near = point_features(points, radius=0.5)
    far = point_features(points + np.array([2.4e6, 6.0e5, 1.4e3]), radius=0.5)
    # Every pairwise difference is exact at 10^6 m, so the features agree to round-off of the moments.
    np.testing.assert_allclose(far.values, near.values, rtol=1e-9, atol=1e-12)
    # and both are the direct eigen-decomposition of the neighbourhoods: the 1 cm noise's scatter is seen at
    # 10^6 m, not lost to round-off (a NaN or floored λ2 would pass the comparison above, not this one)
    tree = cKDTree(points)
    for i in rng.choice(len(points), 25, replace=False):
        members = tree.query_ball_point(points[i], 0.5)
        np.testing.assert_allclose(far.values[i], reference_features(points[members], points[i]),
                                   rtol=1e-9, atol=1e-12)


def test_isolated_points_get_nan_and_a_report_not_an_identity_covariance(rng):
    # two lone points, a clump of 4 (one short of the 5 a covariance needs) and a clump of exactly 5
    four = np.array([30.0, 30.0, 0.0]) + rng.uniform(-0.05, 0.05, (4, 3))
    five = np.array([40.0, 40.0, 0.0]) + rng.uniform(-0.05, 0.05, (5, 3))
    points = np.vstack([surface_cloud(rng, n=500, size=2.0), [[50.0, 50.0, 0.0], [60.0, 60.0, 1.0]], four, five])
    with pytest.warns(UserWarning, match="6 of 511 points have fewer than 5 neighbours"):
        table = point_features(points, radius=0.3)
    assert table.info["too_few_neighbors"] == 6
    # NaN exactly where a brute-force count finds fewer than 5 points within 0.3 m (the point itself included)
    tree = cKDTree(points)
    few = tree.query_ball_point(points, 0.3, return_length=True) < 5
    assert few[500:506].all() and not few[506:].any()
    np.testing.assert_array_equal(np.isnan(table.values).any(axis=1), few)
    np.testing.assert_array_equal(np.isnan(table.values).all(axis=1), few)
    # the clump of 5 and a sample of the surface have their neighbourhoods' eigen features
    for i in [*range(506, 511), *rng.choice(500, 10, replace=False)]:
        members = tree.query_ball_point(points[i], 0.3)
        np.testing.assert_allclose(table.values[i], reference_features(points[members], points[i]),
                                   rtol=1e-9, atol=1e-12)


def test_radii_and_nearest_neighbours_together_are_each_run_alone_side_by_side(rng):
    points = surface_cloud(rng, n=1500, size=3.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        both = point_features(points, scales=(0.4, 0.2), k=(20, 8))
        radii = point_features(points, scales=(0.2, 0.4))
        nearest = point_features(points, k=(8, 20))
    assert both.names == radii.names + nearest.names
    np.testing.assert_array_equal(both.values, np.hstack([radii.values, nearest.values]))
    np.testing.assert_array_equal(both.neighbors, np.hstack([radii.neighbors, nearest.neighbors]))


def test_the_defaults_are_the_measured_radii_and_neighbour_counts(rng):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table = point_features(surface_cloud(rng, n=800, size=2.0))
    assert table.info["scales"] == ["0.5", "1", "2", "k10", "k25", "k50"]


def test_nonfinite_rows_get_nan_features(rng):
    points = surface_cloud(rng, n=500, size=2.0)
    points[3] = np.nan
    table = point_features(points, radius=0.4)
    assert np.isnan(table.values[3]).all()
    assert table.info["nonfinite_points"] == 1


@pytest.mark.parametrize("kwargs, message", [
    ({"radius": -1.0}, "positive"),
    ({"radius": 0.3, "scales": (0.2, 0.4)}, "not both"),
    ({"radius": 0.3, "k": (10, True)}, "k must be"),
    ({"k": 1}, "k must be"),
    ({"radius": 0.3, "min_neighbors": 2}, "min_neighbors"),
])
def test_bad_parameters_are_named(rng, kwargs, message):
    with pytest.raises(InputError, match=message):
        point_features(surface_cloud(rng, n=100), **kwargs)


def test_empty_or_all_nan_clouds_are_refused():
    with pytest.raises(InputError, match="empty"):
        point_features(np.empty((0, 3)))
    with pytest.raises(InputError, match="NaN or infinite"):
        point_features(np.full((4, 3), np.nan))


def test_cell_features_of_points_share_the_cost_map_path(rng):
    points = surface_cloud(rng)
    grid = GridSpec.covering(points, resolution=0.5)
    table = point_features(points, radius=0.3, grid=grid)
    cells = cell_feature_table(grid_features(bin_points(points, grid), fill=False))
    stats = bin_points(points, grid)
    cols = [table.names.index(n) for n in CELL_FEATURES]
    np.testing.assert_array_equal(table.values[:, cols], cells.values[stats.cell_index])


def test_height_above_ground_is_height_over_the_lowest_nearby_point(rng):
    ground = surface_cloud(rng, n=3000, size=10.0, noise=0.0)
    ground[:, 2] = 0.0
    roof = np.column_stack([rng.uniform(4, 6, 300), rng.uniform(4, 6, 300), np.full(300, 5.0)])
    table = point_features(np.vstack([ground, roof]), radius=0.5, ground_window=6.0, ground_cell=1.0)
    hag = table.column("height_above_ground")
    np.testing.assert_allclose(hag[:3000], 0.0, atol=1e-12)
    np.testing.assert_allclose(hag[3000:], 5.0, atol=1e-12)
