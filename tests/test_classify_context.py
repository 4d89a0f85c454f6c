"""Contextual point features: the local dimension between radii (1 on a wire, 2 on a surface, 3 in a volume),
and the point's x-y column (its vertical extent, the point's place in it)."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_rl.classify.datasets import CONTEXT_COLUMNS, context_features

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

    make, scales = feature_maker(Model())
    assert make is context_features and scales == (1.0, 2.0)
