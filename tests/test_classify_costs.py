"""The classifier as a cost-map method: probability layers, class → cost table, the continuity fuse."""

import math

import numpy as np
import pytest

from terrain_rl import build_costmap
from terrain_rl.classes import TerrainClass
from terrain_rl.classify import ClassifierCostMethod, CostTable, SaliencyGMMClassifier, ThresholdClassifier
from terrain_rl.decision import ThresholdBaseline
from terrain_rl.errors import InputError
from terrain_rl.features import bin_points, grid_features
from terrain_rl.features.cells import cell_feature_table
from terrain_rl.grid import GridSpec
from terrain_rl.rover import RoverProfile


def ground_cloud(rng, size=6.0, n=40000, rough_from=None, step=None):
    xy = rng.uniform(0, size, (n, 2))
    z = rng.normal(0, 0.003, n)
    if rough_from is not None:
        rough = xy[:, 0] > rough_from
        z[rough] += rng.normal(0, 0.03, rough.sum())
    if step is not None:
        z[(xy[:, 0] > step[0]) & (xy[:, 0] < step[0] + 0.6) & (xy[:, 1] > 2) & (xy[:, 1] < 4)] += step[1]
    return np.column_stack([xy, z])


def fitted_on_smooth_and_rough(rng):
    """A classifier that knows only smooth and rough ground (so it never calls anything lethal)."""
    points = ground_cloud(rng, rough_from=3.0)
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.2, shape=(30, 30))
    layers = grid_features(bin_points(points, grid))
    table = cell_feature_table(layers)
    x_centres = np.tile(grid.cell_centers()[0], grid.rows)
    labels = np.where(x_centres > 3.0, int(TerrainClass.ROUGH), int(TerrainClass.SMOOTH))
    keep = table.valid & (np.abs(x_centres - 3.0) > 0.3)
    return SaliencyGMMClassifier(n_components=1, random_state=0).fit(table.select(keep), labels[keep]), grid


def test_build_costmap_takes_the_fitted_classifier(rng):
    model, grid = fitted_on_smooth_and_rough(rng)
    cost_map = build_costmap(ground_cloud(rng, rough_from=3.0), grid=grid, method=model)
    for name in ("p_smooth", "p_rough", "class", "cost", "passable", "familiarity"):
        assert name in cost_map
    known = np.isfinite(cost_map["p_smooth"])
    np.testing.assert_allclose((cost_map["p_smooth"] + cost_map["p_rough"])[known], 1.0, atol=1e-5)
    cols = np.arange(grid.cols)
    smooth_side = cost_map["class"][:, (cols > 2) & (cols < 12)]
    rough_side = cost_map["class"][:, (cols > 18) & (cols < 28)]
    assert np.mean(smooth_side == TerrainClass.SMOOTH) > 0.9
    assert np.mean(rough_side == TerrainClass.ROUGH) > 0.9
    # Expected cost under the posterior, smooth 0 and rough 0.35 in the K10 table: 0.35 · p_rough in every
    # passable cell (float32 layers)
    passable = cost_map.passable == 1
    assert passable.sum() > 0.9 * grid.size
    np.testing.assert_allclose(cost_map.cost[passable], 0.35 * cost_map["p_rough"][passable], rtol=1e-6, atol=1e-7)
    assert np.nanmax(cost_map.cost[:, (cols > 2) & (cols < 12)]) < 0.1
    assert cost_map.metadata["method"]["method"] == "SaliencyGMMClassifier"


def test_a_step_over_max_step_is_lethal_whatever_the_classifier_says(rng):
    model, grid = fitted_on_smooth_and_rough(rng)
    points = ground_cloud(rng, step=(1.0, 0.2))
    method = ClassifierCostMethod(model)
    cost_map = build_costmap(points, grid=grid, method=method)
    steps = cost_map["drop"] > 0.10  # the upper cell of every step over 10 cm
    assert steps.sum() > 10
    assert (cost_map.passable[steps] == 0).all()
    assert (cost_map.cost[steps] == 1).all()
    # The classifier alone calls those cells drivable ground: the fuse, not the classifier, made them lethal.
    assert np.isin(cost_map["class"][steps], [TerrainClass.SMOOTH, TerrainClass.ROUGH]).mean() > 0.9
    # Every step is blocked: from each cell at the foot of a step, the neighbour above it is lethal.
    height = cost_map["measured_elevation"].astype(float)
    rows, cols = height.shape
    feet = np.argwhere(cost_map["step_up"] > 0.10)
    assert len(feet) > 10
    for r, c in feet:
        window = (slice(max(r - 1, 0), min(r + 2, rows)), slice(max(c - 1, 0), min(c + 2, cols)))
        above = height[window] - height[r, c] > 0.10
        assert (cost_map.passable[window][above] == 0).all()
    # A rover that can climb 0.3 m drives over the same step.
    tall = ClassifierCostMethod(model, rover=RoverProfile(max_step=0.3))
    assert (build_costmap(points, grid=grid, method=tall).passable[steps] == 1).mean() > 0.9


def test_rejected_cells_are_never_called_safe(rng):
    model, grid = fitted_on_smooth_and_rough(rng)
    model.set_params(reject_quantile=0.01).fit(*_training_rows(rng, grid))
    points = ground_cloud(rng)
    wild = points[:, 0] < 1.0
    points[wild, 2] += rng.normal(0, 0.3, wild.sum())  # unlike anything in training
    cost_map = build_costmap(points, grid=grid, method=ClassifierCostMethod(model))
    assert (cost_map["class"][:, :4] == TerrainClass.UNKNOWN).mean() > 0.8
    assert (cost_map.passable[:, :4][cost_map["class"][:, :4] == TerrainClass.UNKNOWN] == 0).all()


def _training_rows(rng, grid):
    points = ground_cloud(rng, rough_from=3.0)
    table = cell_feature_table(grid_features(bin_points(points, grid)))
    x_centres = np.tile(grid.cell_centers()[0], grid.rows)
    labels = np.where(x_centres > 3.0, int(TerrainClass.ROUGH), int(TerrainClass.SMOOTH))
    keep = table.valid & (np.abs(x_centres - 3.0) > 0.3)
    return table.select(keep), labels[keep]


def test_cost_table_follows_the_rover():
    k10 = CostTable.for_rover()
    assert k10.cost(TerrainClass.SMOOTH) == 0.0 and k10.lethal(TerrainClass.ROCK)
    assert not k10.lethal(TerrainClass.VEGETATION)
    low = CostTable.for_rover(RoverProfile(clearance=0.05))
    assert low.lethal(TerrainClass.VEGETATION)
    with pytest.raises(InputError, match="no cost for class 'ground'"):
        k10.cost("ground")
    with pytest.raises(InputError, match=r"must be in \[0, 1\]"):
        CostTable({"smooth": 2.0})


def test_a_classifier_trained_on_point_features_cannot_make_a_cost_map(rng):
    from terrain_rl.features.table import FeatureTable

    X = np.vstack([rng.normal(0, 1, (50, 2)), rng.normal(4, 1, (50, 2))])
    model = SaliencyGMMClassifier(n_components=1).fit(FeatureTable(X, ("a", "b")), np.repeat([0, 1], 50))
    with pytest.raises(InputError, match="cell feature set"):
        ClassifierCostMethod(model)


def test_threshold_classifier_makes_the_baselines_decision(rng):
    points = ground_cloud(rng, rough_from=3.0, step=(1.0, 0.2))
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.2, shape=(30, 30))
    layers = grid_features(bin_points(points, grid))
    table = cell_feature_table(layers)
    clf = ThresholdClassifier().fit(table)
    rows = clf.decide_rows(table)
    baseline = ThresholdBaseline().decide(layers)
    valid = table.valid
    np.testing.assert_array_equal(rows["passable"][valid], baseline["passable"].ravel()[valid])
    labels = clf.predict(table)
    lethal = baseline["passable"].ravel() == 0
    assert np.isin(labels[lethal & valid], [TerrainClass.ROCK, TerrainClass.DITCH]).all()
    assert (labels[(baseline["passable"].ravel() == 1) & valid] == TerrainClass.SMOOTH).all()
    with pytest.raises(InputError, match="needs the cell features"):
        clf.predict(type(table)(table.values[:, :3], table.names[:3]))


def test_a_geometry_keeps_the_rovers_slope_and_plane_step_lethal_whatever_the_classifier_says(rng):
    # a smooth 25° ramp: steeper than the K10's 20°, yet no 0.2 m cell steps 10 cm to its neighbour, so the
    # paper's continuity lets it through; a classifier that knows only smooth and rough ground calls most of it
    # drivable (the rest it rejects as unfamiliar)
    model, grid = fitted_on_smooth_and_rough(rng)
    points = ground_cloud(rng)
    ramp = (points[:, 0] > 2.0) & (points[:, 0] < 4.0)
    points[ramp, 2] += (points[ramp, 0] - 2.0) * math.tan(math.radians(25.0))
    points[points[:, 0] >= 4.0, 2] += 2.0 * math.tan(math.radians(25.0))
    on_ramp = np.zeros(grid.shape, bool)
    cols = grid.cell_centers()[0]
    on_ramp[:, (cols > 2.3) & (cols < 3.7)] = True
    bare = build_costmap(points, grid=grid, method=ClassifierCostMethod(model))
    assert (bare.passable[on_ramp] == 1).mean() > 0.5
    geometry = ThresholdBaseline(continuity_threshold=0.10, normalization="fixed", roughness_scale=2e-3,
                                 step="plane", slope_threshold=math.radians(20.0))
    held = build_costmap(points, grid=grid, method=ClassifierCostMethod(model, geometry=geometry))
    assert (held.passable[on_ramp] == 0).all()
    assert (held["hazard_slope"][on_ramp] == 1).all()
    # off the ramp the classifier still decides, and its costs are its own
    flat = np.zeros(grid.shape, bool)
    flat[:, cols < 1.5] = True
    np.testing.assert_array_equal(held.passable[flat], bare.passable[flat])
    np.testing.assert_array_equal(held.cost[flat], bare.cost[flat])
    assert held.metadata["method"]["geometry"]["slope_threshold"] == pytest.approx(math.radians(20.0))
    with pytest.raises(InputError, match="geometry must be a ThresholdBaseline"):
        ClassifierCostMethod(model, geometry="plane")
