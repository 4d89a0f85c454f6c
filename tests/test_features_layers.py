import numpy as np
import pytest

from terrain_rl import GridSpec, InputError, bin_points
from terrain_rl.features import fill_holes, grid_features, height_steps

nan = np.nan


def test_continuity_is_largest_step_to_the_eight_neighbours():
    h = np.zeros((5, 5))
    h[2, 2] = 0.3  # a rock
    h[0, 4] = -0.05
    steps = height_steps(h)
    assert steps["continuity"][2, 2] == pytest.approx(0.3)
    assert steps["drop"][2, 2] == pytest.approx(0.3) and steps["step_up"][2, 2] == 0
    # every one of the 8 neighbours sees the rock as a step up, diagonals included
    for r, c in [(1, 1), (1, 2), (1, 3), (2, 1), (2, 3), (3, 1), (3, 2), (3, 3)]:
        assert steps["step_up"][r, c] == pytest.approx(0.3)
    assert steps["continuity"][0, 0] == 0.0
    assert steps["continuity"][0, 3] == pytest.approx(0.05)


def test_unknown_neighbours_are_excluded_not_zero():
    # A cliff seen across an unknown shadow: the unknown cell must not read as "no gradient".
    h = np.array([[0.0, nan, 0.5]])
    steps = height_steps(h)
    assert steps["continuity"][0, 0] == 0 or np.isnan(steps["continuity"][0, 0])
    # only unknown neighbours: continuity unknown, not 0
    assert np.isnan(steps["continuity"][0, 0]) and np.isnan(steps["continuity"][0, 2])
    # one known neighbour is enough; the unknown one is ignored, not treated as a step
    h2 = np.array([[0.0, 0.02, nan, 1.0]])
    s2 = height_steps(h2)
    assert s2["continuity"][0, 1] == pytest.approx(0.02)
    assert np.isnan(s2["continuity"][0, 2])
    # the border is unknown too: a single known cell has unknown continuity
    assert np.isnan(height_steps(np.array([[1.0]]))["continuity"][0, 0])


def test_fill_holes_is_bilinear_inside_and_does_not_extrapolate():
    x, y = np.meshgrid(np.arange(6.0), np.arange(5.0))
    plane = 0.1 * x + 0.2 * y
    holes = plane.copy()
    holes[1:4, 2:4] = nan
    filled, mask = fill_holes(holes)
    np.testing.assert_allclose(filled, plane, atol=1e-12)  # exact on a plane
    assert mask.sum() == 6 and mask[1:4, 2:4].all()
    edge = plane.copy()
    edge[:, 0] = nan
    edge[0, :] = nan
    filled, mask = fill_holes(edge)
    assert np.isnan(filled[0, 0]) and not mask[0, 0]  # open on two sides: left unknown


def test_grid_features_min_points_and_filled_certainty(rng):
    pts = rng.uniform([0, 0, 0], [4, 4, 0.01], size=(4000, 3))
    keep = ~((pts[:, 0] > 1) & (pts[:, 0] < 2) & (pts[:, 1] > 1) & (pts[:, 1] < 2))
    pts = pts[keep]
    sparse = np.array([[3.1, 0.1, 0.0], [3.2, 0.2, 0.0], [3.15, 0.15, 0.01]])
    grid = GridSpec((0, 0), 0.5, (8, 8))
    stats = bin_points(np.vstack([pts[~((pts[:, 0] > 3) & (pts[:, 1] < 0.5))], sparse]), grid)
    f = grid_features(stats, min_points=5)
    assert np.isnan(f["roughness"][0, 6])  # 3 points: below min_points, no PCA spike
    assert f["certainty"][0, 6] == 3
    hole = (slice(2, 4), slice(2, 4))
    assert (f["filled"][hole] == 1).all() and (f["certainty"][hole] == 0).all()
    assert np.isfinite(f["elevation"][hole]).all() and np.isnan(f["measured_elevation"][hole]).all()
    assert np.nanmax(f["slope"]) < np.radians(5)
    with pytest.raises(InputError, match="min_points"):
        grid_features(stats, min_points=1)
