"""Contextual point features: the local dimension between radii (1 on a wire, 2 on a surface, 3 in a volume),
and the point's x-y column (its vertical extent, the point's place in it)."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_rl.classify.datasets import CONTEXT_COLUMNS, context_features, multiscale_features, saliency_features

RNG = np.random.default_rng(3)
SCALES = (0.5, 1.0, 2.0)


def _dimension(points):
    table = context_features(points, SCALES)
    return table.column("dimension@2")[:10], table  # ten points at the middle, away from every edge


def _centred(points, middle):
    return np.vstack([middle, points])


def test_the_local_dimension_is_that_of_the_shape():
    middle = np.zeros((10, 3)) + RNG.normal(0, 0.01, (10, 3))
    line = np.column_stack([RNG.uniform(-6, 6, 6000), np.zeros(6000), np.zeros(6000)])
    plane = np.column_stack([RNG.uniform(-6, 6, 30000), RNG.uniform(-6, 6, 30000), np.zeros(30000)])
    volume = RNG.uniform(-3, 3, (30000, 3))
    for cloud, expected in ((line, 1.0), (plane, 2.0), (volume, 3.0)):
        dimension, _ = _dimension(_centred(cloud, middle))
        assert np.median(dimension) == pytest.approx(expected, abs=0.15), expected


def test_a_poles_column_is_tall_and_its_top_sits_high_in_it():
    ground = np.column_stack([RNG.uniform(0, 10, 20000), RNG.uniform(0, 10, 20000), RNG.normal(0, 0.02, 20000)])
    pole = np.column_stack([np.full(400, 5.3), np.full(400, 5.4), np.linspace(0.05, 6.0, 400)])
    table = context_features(np.vstack([ground, pole]), SCALES)
    extent, position = (table.column(name) for name in CONTEXT_COLUMNS)
    in_pole_column = (np.floor(ground[:, 0]) == 5) & (np.floor(ground[:, 1]) == 5)
    assert np.expm1(extent[len(ground):]) == pytest.approx(6.0 - ground[in_pole_column, 2].min(), abs=1e-9)
    assert position[-1] == pytest.approx(1.0) and position[len(ground):].min() > 0
    assert np.all(position[:len(ground)][in_pole_column] < 0.02)
    assert np.median(np.expm1(extent[:len(ground)][~in_pole_column])) < 0.15  # flat columns elsewhere


def test_non_finite_points_get_nan_context_and_the_rest_is_unaffected():
    cloud = np.column_stack([RNG.uniform(0, 4, 3000), RNG.uniform(0, 4, 3000), RNG.normal(0, 0.02, 3000)])
    with_nan = np.vstack([cloud, [[np.nan, 1.0, 0.0]]])
    a, b = context_features(cloud, SCALES), context_features(with_nan, SCALES)
    for name in CONTEXT_COLUMNS:
        np.testing.assert_array_equal(a.column(name), b.column(name)[:-1])
        assert np.isnan(b.column(name)[-1])


def test_classify_builds_context_features_for_a_model_that_needs_them():
    from terrain_rl.commands.classify import feature_maker

    class Model:
        feature_set_ = ("linear@1", "dimension@2", "log1p_height_above_ground", *CONTEXT_COLUMNS)

    make, scales, k = feature_maker(Model())
    assert scales == (1.0, 2.0) and k == ()
    points = np.column_stack([RNG.uniform(0, 4, 500), RNG.uniform(0, 4, 500), RNG.normal(0, 0.02, 500)])
    assert make(points, scales, k).names == context_features(points, scales).names


def test_multiscale_features_add_density_and_dimension_to_the_radii_and_neighbour_saliencies():
    middle = np.zeros((10, 3)) + RNG.normal(0, 0.01, (10, 3))
    line = np.column_stack([RNG.uniform(-6, 6, 6000), np.zeros(6000), np.zeros(6000)])
    plane = np.column_stack([RNG.uniform(-6, 6, 30000), RNG.uniform(-6, 6, 30000), np.zeros(30000)])
    tables = {}
    for name, cloud in (("line", line), ("plane", plane)):
        points = _centred(cloud, middle)
        table = multiscale_features(points, SCALES, (10, 30))
        base = saliency_features(points, SCALES, (10, 30))
        np.testing.assert_array_equal(table.values[:, :len(base.names)], base.values)
        assert table.names[len(base.names):] == ("log1p_neighbors@0.5", "log1p_neighbors@1", "log1p_neighbors@2",
                                                 "dimension@1", "dimension@2")
        np.testing.assert_allclose(np.expm1(table.column("log1p_neighbors@1")), table.neighbors[:, 1], rtol=1e-12)
        tables[name] = table
    # ~500 points per metre of line: 2 r · 500 within r; the plane's ~208 per m²: π r² · 208
    assert np.median(np.expm1(tables["line"].column("log1p_neighbors@1")[:10])) == pytest.approx(1000, rel=0.1)
    assert np.median(np.expm1(tables["plane"].column("log1p_neighbors@1")[:10])) == pytest.approx(655, rel=0.15)
    assert np.median(tables["line"].column("dimension@2")[:10]) == pytest.approx(1.0, abs=0.15)
    assert np.median(tables["line"].column("linear@k30")[10:]) > 0.99  # the line's own points
    assert np.median(tables["plane"].column("surface@k30")[10:]) > 0.6


def test_classify_rebuilds_multiscale_features_with_their_radii_and_neighbour_counts():
    from terrain_rl.commands.classify import feature_maker

    class Model:
        feature_set_ = ("linear@0.5", "linear@2", "linear@k10", "linear@k25", "log1p_height_above_ground",
                        "log1p_neighbors@0.5", "dimension@2")

    make, scales, k = feature_maker(Model())
    assert make is multiscale_features and scales == (0.5, 2.0) and k == (10, 25)
    Model.feature_set_ = ("linear@1", "linear@k10", "log1p_height_above_ground")
    make, scales, k = feature_maker(Model())
    assert make is saliency_features and scales == (1.0,) and k == (10,)


def test_classify_refuses_nearest_neighbour_scales_in_a_feature_set_that_has_none():
    from terrain_rl.commands.classify import feature_maker
    from terrain_rl.errors import InputError

    class Model:
        feature_set_ = ("linear@1", "dimension@2", "linear@k10", "log1p_height_above_ground", *CONTEXT_COLUMNS)

    with pytest.raises(InputError, match="mix nearest-neighbour scales"):
        feature_maker(Model())
