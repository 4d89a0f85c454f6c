"""The compiled binning, eigen and continuity layers against the per-cell loop of ``oracles`` and hand-worked cells."""

import numpy as np
import pytest
from oracles import SALIENCY_DEFINITIONS, paper_reference, reference_features, reference_steps
from oracles import cell_of as oracles_cell_of

from terrain_rl import GridSpec, InputError, ThresholdBaseline, bin_points, build_costmap
from terrain_rl.features import fill_holes, gradient_magnitude, grid_features, height_steps, saliencies

nan = np.nan


def test_a_cell_with_a_rise_and_a_drop_has_the_larger_as_continuity():
    # Centre 0.10 m: the cell above rises 0.15 m, the cell below drops 0.12 m; the sides are level.
    h = np.array([[0.10, 0.25, 0.10],
                  [0.10, 0.10, 0.10],
                  [0.10, -0.02, 0.10]])
    steps = height_steps(h)
    assert steps["step_up"][1, 1] == pytest.approx(0.15, abs=1e-15)
    assert steps["drop"][1, 1] == pytest.approx(0.12, abs=1e-15)
    assert steps["continuity"][1, 1] == pytest.approx(0.15, abs=1e-15)  # max, not the 0.27 of rise + drop
    # the corners beside the peak and the dip see only one of the two
    assert steps["continuity"][0, 0] == pytest.approx(0.15, abs=1e-15)
    assert steps["continuity"][2, 0] == pytest.approx(0.12, abs=1e-15)


def test_a_step_seen_only_across_a_diagonal_counts():
    h = np.array([[0.0, 0.0, nan],
                  [0.0, 0.0, nan],
                  [nan, nan, 0.4]])
    steps = height_steps(h)
    assert steps["continuity"][1, 1] == pytest.approx(0.4, abs=1e-15)
    assert steps["drop"][2, 2] == pytest.approx(0.4, abs=1e-15) and steps["step_up"][2, 2] == 0.0


def test_two_small_steps_either_side_do_not_add_up_to_an_obstacle():
    # A 6 cm rise on one side and a 6 cm drop on the other: each under the paper's 10 cm, so the ramp passes,
    # though rise + drop (12 cm) would exceed it.
    ramp = np.tile([0.0, 0.06, 0.12], (3, 1))
    decision = ThresholdBaseline().decide({"continuity": height_steps(ramp)["continuity"],
                                           "roughness": np.zeros((3, 3))})
    assert decision["passable"][1, 1] == 1.0
    assert height_steps(ramp)["continuity"][1, 1] == pytest.approx(0.06, abs=1e-15)


def test_steps_of_random_grids_with_holes_match_the_neighbour_loop(rng):
    for _ in range(20):
        h = rng.normal(0.0, 0.1, size=(9, 11))
        h[rng.random(h.shape) < 0.3] = nan
        ours = height_steps(h)
        ref = reference_steps(h)
        for name in ("continuity", "step_up", "drop"):
            np.testing.assert_array_equal(np.isnan(ours[name]), np.isnan(ref[name]), err_msg=name)
            np.testing.assert_allclose(ours[name], ref[name], rtol=0, atol=1e-15, err_msg=name)


def _mixed_terrain(rng):
    """Cells of every eigen shape: a floor, a tilted plane, a wire (line), a bush (scatter) and a step."""
    floor = np.column_stack([rng.uniform(0, 4, 6000), rng.uniform(0, 4, 6000), rng.normal(0, 0.004, 6000)])
    tilted = np.column_stack([rng.uniform(4, 6, 1500), rng.uniform(0, 2, 1500), np.zeros(1500)])
    tilted[:, 2] = 0.3 * (tilted[:, 0] - 4) + 0.1 * tilted[:, 1] + rng.normal(0, 0.002, 1500)
    t = rng.uniform(0, 1, 400)
    wire = np.column_stack([4.1 + 1.8 * t, 2.6 + 0.3 * t, 0.5 + 0.05 * t]) + rng.normal(0, 1e-4, (400, 3))
    bush = rng.normal([5.25, 3.25, 0.3], 0.05, (600, 3))
    step = np.column_stack([rng.uniform(0, 4, 2000), rng.uniform(4, 6, 2000), np.zeros(2000)])
    step[:, 2] = np.where(step[:, 0] > 2.0, 0.25, 0.0) + rng.normal(0, 0.003, 2000)
    return np.vstack([floor, tilted, wire, bush, step])


def test_binned_eigen_layers_match_numpy_eigh_per_cell(rng):
    points = _mixed_terrain(rng)
    grid = GridSpec((0.0, 0.0), 0.5, (12, 12))
    ours = grid_features(bin_points(points, grid), fill=False)
    ref = reference_features(points, grid)
    for name in ("certainty", "measured_elevation", "z_min", "z_max", "continuity", "step_up", "drop"):
        np.testing.assert_array_equal(np.isnan(ours[name]), np.isnan(ref[name]), err_msg=name)
        np.testing.assert_allclose(ours[name], ref[name], rtol=0, atol=1e-12, err_msg=name)
    known = np.isfinite(ref["lambda0"])
    assert known.sum() > 60
    np.testing.assert_array_equal(np.isfinite(ours["lambda0"]), known)
    lam_max = ref["lambda0"][known]
    # Every eigen layer, the saliencies included, to round-off of the largest eigenvalue of its own cell.
    for name in ("lambda0", "lambda1", "lambda2", "roughness", *SALIENCY_DEFINITIONS):
        error = np.abs(ours[name][known] - ref[name][known])
        assert np.all(error <= 1e-12 * lam_max), f"{name}: worst {np.max(error / lam_max):.1e} × λ0"
    # Normals (and slope) are defined where λ2 is well separated from λ1.
    planar = known & (ref["lambda1"] - ref["lambda2"] > 1e-2 * ref["lambda0"])
    assert planar.sum() > 40
    for name in ("normal_x", "normal_y", "normal_z", "slope"):
        np.testing.assert_allclose(ours[name][planar], ref[name][planar], rtol=0, atol=1e-8, err_msg=name)


def test_the_saliencies_tell_a_wire_a_bush_and_a_floor_apart(rng):
    points = _mixed_terrain(rng)
    grid = GridSpec((0.0, 0.0), 0.5, (12, 12))
    f = grid_features(bin_points(points, grid), fill=False)
    floor, wire, bush = (1, 1), (5, 9), (6, 10)
    for cell, dominant in ((floor, "surface"), (wire, "linear"), (bush, "scatter")):
        values = {name: f[name][cell] / f["lambda0"][cell] for name in SALIENCY_DEFINITIONS}
        assert max(values, key=values.get) == dominant, (cell, values)


def test_saliencies_definition():
    s = saliencies(np.array([[3.0, 2.0, 0.5]]))
    assert s["scatter"][0] == 0.5 and s["linear"][0] == 1.0 and s["surface"][0] == 1.5
    n = saliencies(np.array([[4.0, 2.0, 1.0], [0.0, 0.0, 0.0]]), normalize=True)
    assert n["linear"][0] == 0.5 and n["surface"][0] == 0.25 and n["scatter"][0] == 0.25
    assert np.isnan(n["linear"][1])  # no spread at all: no shape to speak of


def test_costmap_layers_match_the_per_cell_loop_and_the_paper_thresholds(rng):
    points = _mixed_terrain(rng)
    grid = GridSpec((0.0, 0.0), 0.5, (12, 12))
    cost_map = build_costmap(points, grid)
    ref = reference_features(points, grid)
    # The paper's decision from its definition: a step over 10 cm is lethal; among the rest (with roughness),
    # min-max normalised roughness over 0.5 is a hazard.
    steep = ref["continuity"] > 0.10
    candidates = ~steep & np.isfinite(ref["continuity"]) & np.isfinite(ref["roughness"])
    lo, hi = ref["roughness"][candidates].min(), ref["roughness"][candidates].max()
    normalized = (ref["roughness"] - lo) / (hi - lo)
    passable = np.full(grid.shape, nan)
    passable[candidates] = np.where(normalized[candidates] > 0.5, 0.0, 1.0)
    passable[steep] = 0.0
    np.testing.assert_array_equal(cost_map["passable"], passable.astype(np.float32))
    assert np.count_nonzero(steep) >= 4  # the 25 cm step is there to be found


def _with_edge_cases(rng, grid):
    """Random points plus points on every cell edge, just outside each side, and NaN in each coordinate."""
    x0, y0 = grid.origin
    res = grid.resolution
    rows, cols = grid.shape
    inside = np.column_stack([rng.uniform(x0, x0 + cols * res, 500), rng.uniform(y0, y0 + rows * res, 500),
                              rng.normal(0, 0.05, 500)])
    edges = np.array([[x0 + c * res, y0 + r * res, 0.01 * (r + c)] for r in range(rows) for c in range(cols)])
    outside = np.array([[x0 - 1e-9, y0 + 0.5 * res, 0.0], [x0 + 0.5 * res, y0 - 1e-9, 0.0],
                        [x0 + cols * res, y0 + 0.5 * res, 0.0], [x0 + 0.5 * res, y0 + rows * res, 0.0],
                        [x0 - 0.6 * res, y0 - 0.6 * res, 0.0]])
    broken = np.array([[nan, y0, 0.0], [x0, nan, 0.0], [x0, y0, nan], [np.inf, y0, 0.0], [x0, -np.inf, 0.0]])
    return np.vstack([broken[:2], inside, edges, outside, broken[2:]]), len(outside), len(broken)


def test_cell_index_and_counts_follow_the_half_open_cells(rng):
    grid = GridSpec((-1.0, 2.0), 0.25, (4, 6))
    points, n_outside, n_broken = _with_edge_cases(rng, grid)
    stats = bin_points(points, grid)
    row, col = oracles_cell_of(points, grid)
    finite = np.isfinite(points).all(axis=1)
    inside = finite & (row >= 0) & (row < 4) & (col >= 0) & (col < 6)
    expected = np.where(inside, row * 6 + col, np.where(finite, -1, -2))
    np.testing.assert_array_equal(stats.cell_index, expected.astype(np.int64))
    assert stats.points_outside == n_outside and stats.points_dropped_nonfinite == n_broken
    assert stats.points_used == len(points) - n_outside - n_broken
    np.testing.assert_array_equal(stats.count.ravel(), np.bincount(expected[inside].astype(int), minlength=24))
    ref = reference_features(points[inside], grid, eigen=False)
    for name in ("measured_elevation", "z_min", "z_max"):
        np.testing.assert_allclose(grid_features(stats, fill=False)[name], ref[name], rtol=0, atol=1e-12)


def test_a_junk_first_row_does_not_become_the_height_reference(rng):
    # Millimetre roughness on ground 850 m up; the first row has a finite z of 10^9 but no y. Sums shifted by a
    # reference far from the data would cancel catastrophically and lose the roughness.
    n = 4000
    ground = np.column_stack([rng.uniform(0, 2, n), rng.uniform(0, 2, n), 850.0 + rng.normal(0, 1e-3, n)])
    points = np.vstack([[[0.5, nan, 1e9]], ground])
    grid = GridSpec((0.0, 0.0), 0.5, (4, 4))
    ours = grid_features(bin_points(points, grid), fill=False)
    ref = reference_features(ground, grid)
    np.testing.assert_allclose(ours["lambda2"], ref["lambda2"], rtol=1e-6)
    np.testing.assert_allclose(ours["measured_elevation"], ref["measured_elevation"], rtol=0, atol=1e-9)


def test_roughness_far_from_the_origin_height_keeps_its_digits(rng):
    # A cloud 3 km up with 1 mm noise: z variance 1e-6 m² next to z² = 9e6 m².
    n = 3000
    points = np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 1, n), 3000.0 + rng.normal(0, 1e-3, n)])
    grid = GridSpec((0.0, 0.0), 0.5, (2, 2))
    ours = grid_features(bin_points(points, grid), fill=False)
    ref = reference_features(points, grid)
    np.testing.assert_allclose(ours["lambda2"], ref["lambda2"], rtol=1e-6)


def _reference_gradient(h, res):
    """|∇h| by central differences where both neighbours are known, else one-sided, else that axis is unknown."""
    rows, cols = h.shape
    out = np.full(h.shape, nan)
    for r in range(rows):
        for c in range(cols):
            if np.isnan(h[r, c]):
                continue
            parts = []
            for (r1, c1), (r0, c0) in (((r, c + 1), (r, c - 1)), ((r + 1, c), (r - 1, c))):
                ahead = h[r1, c1] if r1 < rows and c1 < cols else nan
                behind = h[r0, c0] if r0 >= 0 and c0 >= 0 else nan
                if not np.isnan(ahead) and not np.isnan(behind):
                    parts.append((ahead - behind) / (2 * res))
                elif not np.isnan(ahead):
                    parts.append((ahead - h[r, c]) / res)
                elif not np.isnan(behind):
                    parts.append((h[r, c] - behind) / res)
                else:
                    parts.append(nan)
            out[r, c] = np.hypot(*parts)
    return out


def test_gradient_matches_the_finite_difference_definition(rng):
    for _ in range(10):
        h = rng.normal(0, 0.2, (7, 8))
        h[rng.random(h.shape) < 0.25] = nan
        np.testing.assert_allclose(gradient_magnitude(h, 0.2), _reference_gradient(h, 0.2), rtol=1e-14, atol=0)
    # a plane z = 0.3 x − 0.4 y has |∇h| = 0.5 everywhere, edges included
    x, y = np.meshgrid(np.arange(5) * 0.1, np.arange(4) * 0.1)
    np.testing.assert_allclose(gradient_magnitude(0.3 * x - 0.4 * y, 0.1), 0.5, rtol=1e-12)


def test_the_paper_layers_agree_with_the_benchmarks_per_cell_loop(rng):
    points = _mixed_terrain(rng)
    grid = GridSpec((0.0, 0.0), 0.5, (12, 12))
    ours = grid_features(bin_points(points, grid), fill=False)
    for name, ref in paper_reference(points, grid).items():
        np.testing.assert_array_equal(np.isnan(ours[name]), np.isnan(ref), err_msg=name)
        np.testing.assert_allclose(ours[name], ref, rtol=0, atol=1e-12 * np.nanmax(np.abs(ref)), err_msg=name)


def test_fill_holes_never_extrapolates_past_the_first_or_last_known_cell():
    x, y = np.meshgrid(np.arange(6.0), np.arange(5.0))
    plane = 0.1 * x + 0.2 * y
    edge = plane.copy()
    edge[:, 0] = nan  # a whole column open to the left: nothing to interpolate between
    edge[:, 5] = nan
    filled, mask = fill_holes(edge)
    assert np.isnan(filled[:, [0, 5]]).all() and not mask[:, [0, 5]].any()
    np.testing.assert_array_equal(filled[:, 1:5], plane[:, 1:5])
    one_known = np.full((3, 4), nan)
    one_known[1, 2] = 0.7  # a single known cell has no gap closed on both sides
    filled, mask = fill_holes(one_known)
    assert np.isnan(filled).sum() == 11 and not mask.any()


def test_a_gap_closed_on_both_sides_fills_only_its_own_cells_whatever_lies_at_the_lines_other_end():
    # a row (and, transposed, a column) with an open gap first, then a closed one, and a known cell at its far end:
    # the closed gap is interpolated, the open one stays unknown however the line ends
    line = np.array([[nan, nan, 1.0, nan, 3.0, 9.0]])
    for values in (line, line.T):
        filled, mask = fill_holes(values)
        np.testing.assert_array_equal(filled.ravel(), [nan, nan, 1.0, 2.0, 3.0, 9.0])
        np.testing.assert_array_equal(mask.ravel(), [False, False, False, True, False, False])


def test_grid_covering_ignores_points_with_any_non_finite_coordinate():
    cloud = np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 0.0], [50.0, 60.0, nan], [nan, 70.0, 0.0], [80.0, nan, 0.0]])
    grid = GridSpec.covering(cloud, resolution=0.5)
    x0, x1, y0, y1 = grid.extent
    assert x0 <= 0.0 and x1 >= 2.0 and x1 < 5.0 and y1 < 5.0
    with pytest.raises(InputError, match="empty"):
        GridSpec.covering(np.array([[1.0, 2.0, nan], [nan, 1.0, 0.0]]))


def test_fill_holes_weights_each_direction_by_its_inverse_span():
    # Column 1 is known only at its ends (0), so its three holes are 4 cells apart vertically but only 2 cells
    # apart horizontally, between the 1s of columns 0 and 2. Blend: (1/2 · 1 + 1/4 · 0) / (1/2 + 1/4) = 2/3.
    values = np.ones((5, 3))
    values[1:4, 1] = nan
    values[[0, 4], 1] = 0.0
    filled, mask = fill_holes(values)
    np.testing.assert_allclose(filled[1:4, 1], 2.0 / 3.0, rtol=1e-15)
    assert mask[1:4, 1].all() and mask.sum() == 3
    # a gap of one cell, closable only along its row
    filled, mask = fill_holes(np.array([[1.0, nan, 3.0]]))
    assert filled[0, 1] == 2.0 and mask[0, 1]


@pytest.mark.parametrize("junk", [[nan, 0.5, 1e9], [0.5, nan, 1e9], [0.5, 0.5, nan], [np.inf, 0.5, -1e9]])
def test_no_junk_first_row_becomes_the_height_reference(rng, junk):
    n = 2000
    ground = np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 1, n), 20.0 + rng.normal(0, 1e-3, n)])
    grid = GridSpec((0.0, 0.0), 0.5, (2, 2))
    ours = grid_features(bin_points(np.vstack([[junk], ground]), grid), fill=False)
    ref = reference_features(ground, grid)
    np.testing.assert_allclose(ours["lambda2"], ref["lambda2"], rtol=1e-6)
    np.testing.assert_allclose(ours["measured_elevation"], ref["measured_elevation"], rtol=0, atol=1e-9)


def test_grid_covering_of_a_cloud_far_below_and_left_of_the_origin():
    cloud = np.array([[-30.0, -20.0, 0.0], [-28.0, -19.0, 0.0]])
    x0, x1, y0, y1 = GridSpec.covering(cloud, resolution=0.5).extent
    assert x0 <= -30.0 and -28.0 <= x1 < -25.0 and y0 <= -20.0 and -19.0 <= y1 < -16.0


@pytest.mark.parametrize("points", [3, 6])  # 3: as many points as coordinates; 6: not
def test_a_grid_that_misses_the_cloud_is_refused_with_the_counts_and_the_extent(points):
    cloud = np.array([[10.0 + k, 20.0 + k, 0.0] for k in range(points - 1)] + [[nan, 1.0, 0.0]])
    grid = GridSpec((-1.0, -2.0), 0.5, (4, 6))  # x −1 … 2, y −2 … 0
    with pytest.raises(InputError) as error:
        bin_points(cloud, grid)
    assert f"none of the {points - 1} finite points lies inside the grid x -1 … 2, y -2 … 0" in str(error.value)


def test_grid_stats_unpack_the_covariance_and_keep_the_points_out_of_their_repr(rng):
    points = rng.uniform(0.0, 1.0, (500, 3)) * [1.0, 0.5, 0.1]
    stats = bin_points(points, GridSpec((0.0, 0.0), 1.0, (1, 1)))
    np.testing.assert_allclose(stats.covariance_matrix()[0, 0], np.cov(points.T, bias=True), rtol=0, atol=1e-15)
    assert "points=" not in repr(stats) and "count=" in repr(stats)


def test_pca_needs_five_points_by_default_and_at_least_three_when_asked(rng):
    # design notes: PCA needs 5 points per cell by default; a plane needs 3, so fewer is refused
    four = rng.uniform(0.0, 0.5, (4, 3))
    five = rng.uniform(0.0, 0.5, (5, 3)) + [0.5, 0.0, 0.0]
    stats = bin_points(np.vstack([four, five]), GridSpec((0.0, 0.0), 0.5, (1, 2)))
    default = grid_features(stats)
    assert np.isnan(default["roughness"][0, 0]) and np.isfinite(default["roughness"][0, 1])
    assert np.isfinite(grid_features(stats, min_points=3)["roughness"]).all()
    for bad in (2, 2.5, 0):
        with pytest.raises(InputError, match="min_points"):
            grid_features(stats, min_points=bad)


@pytest.mark.parametrize("row, expected", [
    ([nan, 1.0, 2.0, 3.0], [nan, 1.0, 2.0, 3.0]),  # open to the left, even with a known last column
    ([nan, 1.0, nan, 3.0], [nan, 1.0, 2.0, 3.0]),
    ([1.0, nan, 3.0, nan], [1.0, 2.0, 3.0, nan]),  # open to the right
    ([nan, 4.0, nan, nan, 1.0, nan], [nan, 4.0, 3.0, 2.0, 1.0, nan]),
])
def test_fill_holes_interpolates_only_between_known_cells_of_a_row(row, expected):
    filled, mask = fill_holes(np.array([row]))
    np.testing.assert_array_equal(filled[0], expected)
    np.testing.assert_array_equal(mask[0], np.isnan(row) & ~np.isnan(expected))
