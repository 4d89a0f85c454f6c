"""The paper's threshold decision at its boundaries, its normalisations on hand-worked inputs, and build_costmap's
bookkeeping (metadata, warnings, bad input)."""

import time

import numpy as np
import pytest

from terrain_rl import InputError, ThresholdBaseline, build_costmap

nan = np.nan


def decide(continuity, roughness, **kwargs):
    layers = {"continuity": np.atleast_2d(np.asarray(continuity, float)),
              "roughness": np.atleast_2d(np.asarray(roughness, float))}
    return ThresholdBaseline(**kwargs).decide(layers)


def test_a_step_of_exactly_ten_centimetres_passes_and_anything_over_is_lethal():
    # "over 10 cm" is impassable: 0.10 itself passes (0.1 is the same double in the layer and the threshold)
    d = decide([0.10, np.nextafter(0.10, 1.0), 0.0], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(d["passable"], [[1.0, 0.0, 1.0]])
    np.testing.assert_array_equal(d["hazard_continuity"], [[0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(d["cost"], [[0.0, 1.0, 0.0]])


def test_normalised_roughness_of_exactly_one_half_passes():
    # min-max over [0, 1, 2] is [0, 0.5, 1]: 0.5 is not over the threshold, 1 is
    d = decide([0.0, 0.0, 0.0], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(d["roughness_normalized"], [[0.0, 0.5, 1.0]])
    np.testing.assert_array_equal(d["passable"], [[1.0, 1.0, 0.0]])
    np.testing.assert_array_equal(d["hazard_roughness"], [[0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(d["cost"], [[0.0, 0.5, 1.0]])


def test_a_steep_cell_is_lethal_even_with_unknown_roughness_and_unknown_stays_unknown():
    d = decide([0.3, nan, 0.0, 0.0], [nan, 0.0, nan, 1.0])
    np.testing.assert_array_equal(np.isnan(d["passable"]), [[False, True, True, False]])
    assert d["passable"][0, 0] == 0.0 and d["cost"][0, 0] == 1.0
    assert np.isnan(d["hazard_continuity"][0, 1]) and d["hazard_continuity"][0, 2] == 0.0
    assert np.isnan(d["hazard_roughness"][0, 2])


def test_steep_cells_do_not_enter_the_roughness_normalisation():
    # The cliff's 9.0 roughness must not stretch the scale: among the flat cells 1 is still the roughest.
    d = decide([0.5, 0.0, 0.0, 0.0], [9.0, 0.0, 0.5, 1.0])
    np.testing.assert_array_equal(d["roughness_normalized"], [[nan, 0.0, 0.5, 1.0]])


def test_minmax_of_equal_or_single_cells_is_zero_not_nan():
    np.testing.assert_array_equal(decide([0.0, 0.0], [0.3, 0.3])["roughness_normalized"], [[0.0, 0.0]])
    np.testing.assert_array_equal(decide([0.0, nan], [0.3, 0.3])["roughness_normalized"], [[0.0, nan]])
    empty = decide([nan, 0.5], [0.1, 0.2])
    assert np.isnan(empty["roughness_normalized"]).all() and np.isnan(empty["cost"][0, 0])


def test_rank_normalisation_is_the_fraction_of_smoother_cells():
    d = decide([0.0] * 5, [0.4, 0.1, 0.3, 0.2, 0.5], normalization="rank")
    np.testing.assert_array_equal(d["roughness_normalized"], [[0.75, 0.0, 0.5, 0.25, 1.0]])
    # the easiest half passes: 0.75 and 1.0 fail
    np.testing.assert_array_equal(d["passable"], [[0.0, 1.0, 1.0, 1.0, 0.0]])
    np.testing.assert_array_equal(decide([0.0], [0.7], normalization="rank")["roughness_normalized"], [[0.0]])
    np.testing.assert_array_equal(decide([0.0, 0.0], [0.7, 0.2], normalization="rank")["roughness_normalized"],
                                  [[1.0, 0.0]])


def test_fixed_normalisation_divides_by_the_documented_scale_and_clips_at_one():
    # documented default: roughness_scale = 1e-3 m²
    d = decide([0.0] * 3, [5e-4, 1e-3, 4e-3], normalization="fixed")
    np.testing.assert_allclose(d["roughness_normalized"], [[0.5, 1.0, 1.0]], rtol=1e-15)
    d = decide([0.0] * 2, [1e-5, 3e-5], normalization="fixed", roughness_scale=2e-5)
    np.testing.assert_allclose(d["roughness_normalized"], [[0.5, 1.0]], rtol=1e-15)


@pytest.mark.parametrize("threshold", [0.0, 1.0])
def test_roughness_thresholds_at_the_ends_of_the_scale_are_valid(threshold):
    d = decide([0.0, 0.0], [0.0, 1.0], roughness_threshold=threshold)
    expected = [[1.0, 0.0]] if threshold == 0.0 else [[1.0, 1.0]]
    np.testing.assert_array_equal(d["passable"], expected)


@pytest.mark.parametrize("kwargs, word", [
    (dict(continuity_threshold=0.0), "continuity_threshold"), (dict(continuity_threshold=nan), "continuity"),
    (dict(roughness_threshold=-0.01), "roughness_threshold"), (dict(roughness_threshold=1.01), "roughness"),
    (dict(roughness_scale=0.0), "roughness_scale"), (dict(roughness_scale=-1e-3), "roughness_scale"),
    (dict(roughness_scale=np.inf), "roughness_scale"), (dict(normalization="max"), "normalization"),
])
def test_bad_thresholds_are_refused_by_name(kwargs, word):
    with pytest.raises(InputError, match=word):
        ThresholdBaseline(**kwargs)


def _floor(rng, n=4000):
    return np.column_stack([rng.uniform(0, 4, n), rng.uniform(0, 4, n), rng.normal(0, 0.002, n)])


def test_build_costmap_records_what_it_did(rng):
    points = _floor(rng)
    before = time.perf_counter()
    cost_map = build_costmap(points, cells=8)
    elapsed = time.perf_counter() - before
    meta = cost_map.metadata
    assert meta["points_total"] == 4000 and meta["points_used"] == 4000 and meta["source"] == "points"
    assert 0.0 <= meta["seconds"] <= elapsed  # the map's own timing lies inside the caller's
    assert meta["method"]["continuity_threshold"] == 0.10 and meta["fill_holes"] is True
    assert build_costmap(points, cells=8, source="scan.npz").metadata["source"] == "scan.npz"


def test_build_costmap_fills_holes_by_default_and_not_when_asked(rng):
    points = _floor(rng)
    points = points[~((points[:, 0] > 1) & (points[:, 0] < 2) & (points[:, 1] > 1) & (points[:, 1] < 2))]
    filled = build_costmap(points, cells=8)
    assert filled["filled"].sum() == 4 and np.isfinite(filled["elevation"]).all()
    unfilled = build_costmap(points, cells=8, fill_holes=False)
    assert unfilled["filled"].sum() == 0 and np.isnan(unfilled["elevation"]).sum() == 4


def test_nan_points_are_dropped_with_a_warning_that_points_at_the_caller(rng):
    points = _floor(rng, 10)
    points[[2, 5], 1] = nan
    with pytest.warns(UserWarning, match="dropped 2 of 10 points") as record:
        cost_map = build_costmap(points, cells=2)
    assert record[0].filename == __file__
    assert cost_map.metadata["points_dropped_nonfinite"] == 2 and cost_map.metadata["points_used"] == 8


def test_an_empty_cloud_is_refused_and_a_single_point_is_not():
    with pytest.raises(InputError, match="empty"):
        build_costmap(np.zeros((0, 3)))
    single = build_costmap(np.array([[1.0, 2.0, 0.5]]), resolution=1.0)
    assert single["certainty"][0, 0] == 1 and np.isnan(single["passable"][0, 0])


@pytest.mark.parametrize("kwargs, message", [
    ({"step": "flat"}, "step must be one of"),
    ({"slope_threshold": 2.0}, "slope_threshold must be an angle"),
    ({"slope_threshold": -0.1}, "slope_threshold must be an angle"),
])
def test_the_step_and_slope_options_are_checked(kwargs, message):
    with pytest.raises(InputError, match=message):
        ThresholdBaseline(**kwargs)


def test_the_plane_step_names_the_layers_it_lacks():
    features = {"continuity": np.zeros((2, 2)), "roughness": np.zeros((2, 2))}
    with pytest.raises(InputError, match="step_plane, max_rise"):
        ThresholdBaseline(step="plane").decide(features)
    with pytest.raises(InputError, match="surface_slope"):
        ThresholdBaseline(slope_threshold=0.3).decide(features)
