"""The world map (terrain_rl.mapping.TerrainMap) on scenes whose true answer is known.

The scenes are height functions cast by a ray marcher written here (an oracle independent of the map's
walk): flat ground, a ditch, a box, a ramp; and point sets for a ceiling, a bar and a small rock.
"""

import itertools
import math

import numpy as np
import pytest

from terrain_rl.decision import ThresholdBaseline, build_costmap
from terrain_rl.errors import InputError
from terrain_rl.features.grid import bin_points
from terrain_rl.grid import GridSpec
from terrain_rl.mapping import TerrainMap

ORIGIN = np.array([0.0, 0.0, 1.0])


def fan():
    elevations_deg, azimuths_deg = np.arange(-60.0, -2.0, 1.0), np.arange(-30.0, 30.5, 1.0)
    el, az = np.meshgrid(np.radians(elevations_deg), np.radians(azimuths_deg), indexing="ij")
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1).reshape(-1, 3)


def cast(height, origin, directions, max_range=8.0, step=0.002):
    """Points where rays from ``origin`` first go below ``height(x, y)``; NaN rows for no hit in range."""
    t = np.arange(0.0, max_range, step)
    out = np.full((len(directions), 3), np.nan)
    for i, d in enumerate(directions):
        p = origin + t[:, None] * d
        below = np.nonzero(p[:, 2] <= height(p[:, 0], p[:, 1]))[0]
        if below.size:
            out[i] = p[below[0]]
    return out


def swept_by_hand(grid, origin, end, samples):
    """The lowest height of a ray origin → end over each cell it crosses, by dense sampling (inf elsewhere and in
    the cell it ended in, which is seen, not passed over), and that end cell's flat index."""
    t = np.linspace(0, 1, samples)
    ray = origin + t[:, None] * (end - origin)
    row, col, inside = grid.world_to_cell(ray[:, 0], ray[:, 1])
    expected = np.full(grid.size, np.inf)
    flat = row * grid.cols + col
    np.minimum.at(expected, flat[inside], ray[inside, 2])
    expected[flat[-1]] = np.inf
    return expected, flat[-1]


def scan_map(height, origin=ORIGIN, grid=None, directions=None):
    grid = GridSpec(origin=(-1.0, -4.0), resolution=0.25, shape=(32, 40)) if grid is None else grid
    directions = fan() if directions is None else directions
    hits = cast(height, origin, directions)
    hit = np.isfinite(hits).all(axis=1)
    tm = TerrainMap(grid)
    tm.integrate(hits[hit], origin, misses=origin + 8.0 * directions[~hit])
    return tm, tm.cost_map()


def cells_where(cm, predicate):
    x, y = cm.grid.cell_centers()
    xx, yy = np.meshgrid(x, y)
    return predicate(xx, yy)


def test_fused_scans_equal_binning_all_their_points_at_large_offsets():
    rng = np.random.default_rng(3)
    offset = np.array([5e5, 4.2e6, 312.0])
    grid = GridSpec(origin=(offset[0] - 8, offset[1] - 8), resolution=0.4, shape=(40, 40))
    tm = TerrainMap(grid)
    scans = []
    for k in range(6):
        p = rng.uniform(-7.5, 7.5, (3000, 3))
        p[:, 2] = 0.05 * p[:, 0] + rng.normal(0, 0.03, len(p)) + 0.01 * k
        p += offset
        scans.append(p)
        tm.integrate(p, offset + [k - 3.0, 0.0, 1.0])
    reference = bin_points(np.concatenate(scans), grid)
    fused = tm.stats()
    np.testing.assert_array_equal(fused.count, reference.count)
    known = reference.count > 0
    np.testing.assert_allclose(fused.mean[known], reference.mean[known], rtol=0, atol=1e-9)
    np.testing.assert_allclose(fused.covariance[known], reference.covariance[known], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fused.z_min[known], reference.z_min[known])
    np.testing.assert_array_equal(fused.z_max[known], reference.z_max[known])


def test_merge_is_associative_and_commutative():
    rng = np.random.default_rng(4)
    grid = GridSpec(origin=(-5.0, -5.0), resolution=0.5, shape=(20, 20))
    maps, scans = [], []
    for k in range(3):
        tm = TerrainMap(grid)
        p = rng.uniform(-4, 4, (800 + 300 * k, 3))
        p[:, 2] = rng.normal(0.1 * k, 0.05, len(p))
        tm.integrate(p, [k - 1.0, 0.0, 1.0])
        maps.append(tm)
        scans.append(p)
    results = []
    for order in itertools.permutations(range(3)):
        first, second, third = (maps[i].copy() for i in order)
        left = first.copy().merge(second).merge(third)  # (a + b) + c
        right = first.merge(second.merge(third))  # a + (b + c)
        results += [left, right]
    base = results[0]
    for other in results[1:]:
        for name in ("count", "z_min", "z_max", "upper", "overhead", "overhang"):
            np.testing.assert_array_equal(getattr(other, name), getattr(base, name))
        np.testing.assert_allclose(other.mean, base.mean, rtol=0, atol=1e-12)
        np.testing.assert_allclose(other.m2, base.m2, rtol=1e-12, atol=1e-12)
        b, o = base.cost_map(), other.cost_map()
        np.testing.assert_array_equal(o.passable, b.passable)
    # and the merge is the map of all three scans' points at once: the statistics of binning them together
    together = bin_points(np.concatenate(scans), grid)
    merged = base.stats()
    known = together.count > 0
    np.testing.assert_array_equal(merged.count, together.count)
    np.testing.assert_allclose(merged.mean[known], together.mean[known], rtol=0, atol=1e-9)
    np.testing.assert_allclose(merged.covariance[known], together.covariance[known], rtol=0, atol=1e-9)


def test_walk_lowers_each_crossed_cell_to_the_rays_lowest_height_over_it():
    grid = GridSpec(origin=(0.0, -1.0), resolution=0.25, shape=(8, 24))
    tm = TerrainMap(grid)
    origin = np.array([0.1, 0.05, 1.0])
    end = np.array([5.3, 0.9, 0.0])
    tm.integrate(end[None], origin)
    expected, end_cell = swept_by_hand(grid, origin, end, 200_001)
    crossed = np.isfinite(expected)
    np.testing.assert_array_equal(np.isfinite(tm.upper), crossed)
    np.testing.assert_allclose(tm.upper[crossed], expected[crossed], atol=2e-5)
    assert tm.visibility().reshape(-1)[end_cell] == 2


def test_flat_ground_is_passable_where_seen_with_no_shadow_hazard():
    tm, cm = scan_map(lambda x, y: np.zeros_like(x))
    visibility = cm["visibility"]
    assert (visibility == 2).sum() > 200 and (visibility == 1).sum() > 10 and (visibility == 0).sum() > 10
    assert np.all(cm["negative_obstacle"] == 0)
    decided = cm["certainty"] >= 3  # fewer points than PCA needs: seen, but unknown
    assert decided.sum() > 150 and np.all(visibility[decided] == 2)
    assert np.all(cm.passable[decided] == 1)
    assert np.all(np.isnan(cm.passable[~decided]))


def test_a_ditch_shadow_is_a_negative_obstacle_and_the_ground_before_it_is_not():
    # 1 m ahead of a 1 m high sensor the rays fall at 45°, more steeply than the 20° slope the rover climbs,
    # so a shadow they dip into is deeper than any slope it could drive down (from 2 m they fall at 27°, and
    # a 1 m ditch is then indistinguishable from a slope: its cells stay swept, unknown, not free)
    def ditch(x, y):
        return np.where((x >= 1.0) & (x <= 2.0), -0.6, 0.0)

    tm, cm = scan_map(ditch)
    negative = cm["negative_obstacle"] == 1
    in_ditch = cells_where(cm, lambda x, y: (x > 1.0) & (x < 2.0))
    before = cells_where(cm, lambda x, y: x < 0.9)
    assert negative[in_ditch].sum() >= 5
    assert not negative[~in_ditch].any()
    assert np.all(cm.passable[negative] == 0)
    assert np.all(cm.passable[before & (cm["certainty"] >= 3)] == 1)


def test_a_box_shadow_is_not_a_negative_obstacle_but_the_box_is_lethal():
    def box(x, y):
        return np.where((x >= 2.0) & (x <= 2.6) & (np.abs(y) <= 0.3), 0.5, 0.0)

    tm, cm = scan_map(box)
    assert np.all(cm["negative_obstacle"] == 0)
    on_box = cells_where(cm, lambda x, y: (x > 2.0) & (x < 2.6) & (np.abs(y) < 0.3))
    assert np.any(cm.passable[on_box] == 0)
    shadow = cells_where(cm, lambda x, y: (x > 2.75) & (x < 3.5) & (np.abs(y) < 0.2))
    assert np.all(cm["visibility"][shadow] < 2)  # behind the box: passed over, never seen
    # the shadow's first cells, right behind the lethal face, count as the hidden rest of the box; beyond them
    # it is unknown, not free and not a hole
    hidden = cm["hidden_obstacle"] == 1
    behind = cells_where(cm, lambda x, y: (x > 2.75) & (x < 3.0) & (np.abs(y) < 0.2))
    assert np.all(hidden[behind] & (cm.passable[behind] == 0))
    far = shadow & ~hidden
    assert far.sum() >= 3 and np.all(np.isnan(cm.passable[far]))
    assert not np.any(hidden & (cm["visibility"] == 2))


def test_a_floor_under_a_ceiling_is_passable_and_the_ceiling_counts_as_overhang():
    rng = np.random.default_rng(5)
    grid = GridSpec(origin=(-3.0, -3.0), resolution=0.1, shape=(60, 60))
    floor = np.column_stack([rng.uniform(-2.9, 2.9, (40000, 2)), rng.normal(0.0, 0.005, 40000)])
    ceiling = np.column_stack([rng.uniform(-2.9, 2.9, (20000, 2)), rng.normal(2.1, 0.005, 20000)])
    tm = TerrainMap(grid)
    result = tm.integrate(np.concatenate([floor, ceiling]), [0.0, 0.0, 1.0])
    assert result.overhang == len(ceiling)
    cm = tm.cost_map()
    seen = cm["certainty"] >= 3
    assert seen.sum() > 3000 and np.all(cm["visibility"][seen] == 2)
    assert np.all(cm.passable[seen] == 1)
    # the same points through the single-scan pipeline: the ceiling mixes into the floor's mean height
    paper = build_costmap(np.concatenate([floor, ceiling]), grid=grid,
                          method=ThresholdBaseline(normalization="fixed", roughness_scale=2e-3))
    assert np.mean(paper.passable[np.isfinite(paper.passable)] == 0) > 0.5


def test_a_bar_half_a_metre_over_the_floor_is_lethal():
    rng = np.random.default_rng(6)
    grid = GridSpec(origin=(-3.0, -3.0), resolution=0.1, shape=(60, 60))
    floor = np.column_stack([rng.uniform(-2.9, 2.9, (40000, 2)), rng.normal(0.0, 0.005, 40000)])
    bar = np.column_stack([rng.normal(1.5, 0.01, 2000), rng.uniform(-2.0, 2.0, 2000),
                           rng.normal(0.5, 0.01, 2000)])
    tm = TerrainMap(grid)
    tm.integrate(np.concatenate([floor, bar]), [0.0, 0.0, 1.0])
    cm = tm.cost_map()
    under_bar = cells_where(cm, lambda x, y: (np.abs(x - 1.5) < 0.04) & (np.abs(y) < 1.9))
    assert np.all(cm.passable[under_bar] == 0)
    assert np.all(cm["overhead"][under_bar] > 0)
    away = cells_where(cm, lambda x, y: np.abs(x - 1.5) > 0.35) & (cm["certainty"] >= 3)
    assert np.all(cm.passable[away] == 1)


@pytest.mark.parametrize("resolution", [0.05, 0.25, 1.0, 3.6, 5.0])
def test_a_smooth_ramp_has_no_step_at_any_cell_size_and_a_step_on_it_is_found(resolution):
    rng = np.random.default_rng(7)
    cells = 12
    side = cells * resolution
    grid = GridSpec(origin=(0.0, 0.0), resolution=resolution, shape=(cells, cells))
    xy = rng.uniform(0.0, side, (40 * cells * cells, 2))
    slope = math.tan(math.radians(20.0))
    ramp = np.column_stack([xy, slope * xy[:, 0] + 0.3 * slope * xy[:, 1]])
    plane = ThresholdBaseline(normalization="fixed", roughness_scale=1.0, step="plane")
    paper = ThresholdBaseline(normalization="fixed", roughness_scale=1.0, step="paper")
    smooth = build_costmap(ramp, grid=grid, method=plane, fill_holes=False)
    assert np.all(smooth.passable == 1), smooth["step_plane"]
    if resolution >= 0.5:  # the paper's continuity reads the ramp's rise per cell as a step
        assert np.all(build_costmap(ramp, grid=grid, method=paper, fill_holes=False).passable == 0)
    step_x = 6 * resolution  # on a cell boundary
    stepped = ramp.copy()
    stepped[:, 2] += np.where(stepped[:, 0] >= step_x, 0.15, 0.0)
    found = build_costmap(stepped, grid=grid, method=plane, fill_holes=False)
    lethal_cols = np.nonzero((found.passable == 0).all(axis=0))[0]
    assert set(lethal_cols) & {5, 6}, found["step_plane"]
    assert np.all(found.passable[:, :4] == 1) and np.all(found.passable[:, 8:] == 1)


def test_a_small_rock_sharing_a_cell_with_ground_is_lethal():
    rng = np.random.default_rng(8)
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.25, shape=(12, 12))
    ground = np.column_stack([rng.uniform(0, 3, (20000, 2)), rng.normal(0.0, 0.005, 20000)])
    rock = np.column_stack([rng.uniform(1.55, 1.6, (8, 2)), rng.uniform(0.15, 0.2, 8)])
    points = np.concatenate([ground, rock])
    rock_cell = (6, 6)
    plane = build_costmap(points, grid=grid, method=ThresholdBaseline(normalization="fixed", step="plane",
                                                                      roughness_scale=1.0), fill_holes=False)
    paper = build_costmap(points, grid=grid, method=ThresholdBaseline(normalization="fixed", step="paper",
                                                                      roughness_scale=1.0), fill_holes=False)
    assert paper.passable[rock_cell] == 1  # the mean hides it
    assert plane.passable[rock_cell] == 0
    assert plane["max_rise"][rock_cell] > 0.1
    others = np.ones(grid.shape, bool)
    others[rock_cell] = False
    assert np.all(plane.passable[others] == 1)


def test_recentre_keeps_the_cells_still_inside_the_window():
    rng = np.random.default_rng(9)
    grid = GridSpec(origin=(-5.0, -5.0), resolution=0.5, shape=(20, 20))
    points = rng.uniform(-4.9, 9.9, (20000, 3))
    points[:, 2] = rng.normal(0, 0.05, len(points))
    moved = TerrainMap(grid)
    moved.integrate(points, [0.0, 0.0, 1.0])
    moved.recentre(3.2, 1.1)
    assert moved.grid.origin == (-2.0, -4.0)  # shifted by whole cells: 6 columns, 2 rows
    direct = TerrainMap(moved.grid)
    direct.integrate(points, [0.0, 0.0, 1.0])
    overlap = np.zeros(grid.shape, bool)
    overlap[:18, :14] = True  # cells that were inside the old window too
    overlap = overlap.reshape(-1)
    np.testing.assert_array_equal(moved.count[overlap], direct.count[overlap])
    np.testing.assert_allclose(moved.mean[overlap], direct.mean[overlap], atol=1e-12)
    np.testing.assert_array_equal(moved.count[~overlap], 0)
    np.testing.assert_allclose(moved.upper[overlap], direct.upper[overlap], rtol=0, atol=1e-12)


def _snapshot(tm):
    return {name: getattr(tm, name).copy() for name in ("count", "mean", "m2", "z_min", "z_max", "upper")}


@pytest.mark.parametrize("call, message", [
    (lambda tm, p: tm.integrate(p, None), "origin"),
    (lambda tm, p: tm.integrate(p, [np.nan, 0.0, 1.0]), "NaN"),
    (lambda tm, p: tm.integrate(p + [100.0, 0.0, 0.0], [100.0, 0.0, 1.0]), "outside the map's window"),
    (lambda tm, p: tm.merge(TerrainMap(GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(20, 20)))),
     "different grids"),
    (lambda tm, p: tm.merge(tm), "itself"),
    (lambda tm, p: tm.integrate(np.full((5, 3), np.nan), [0.0, 0.0, 1.0]), "NaN or infinite"),
    (lambda tm, p: tm.integrate(np.empty((0, 3)), [0.0, 0.0, 1.0]), "empty"),
])
def test_bad_input_names_the_problem_and_loses_nothing(call, message):
    rng = np.random.default_rng(10)
    grid = GridSpec(origin=(-5.0, -5.0), resolution=0.5, shape=(20, 20))
    tm = TerrainMap(grid)
    points = rng.uniform(-4, 4, (500, 3))
    tm.integrate(points, [0.0, 0.0, 1.0])
    before = _snapshot(tm)
    with pytest.raises(InputError, match=message):
        call(tm, points)
    for name, value in _snapshot(tm).items():
        np.testing.assert_array_equal(value, before[name])
    assert tm.scans == 1


def _surface_map(height, resolution=0.25, side=6.0, n=60000, seed=11):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, side, (n, 2))
    points = np.column_stack([xy, height(xy[:, 0], xy[:, 1]) + rng.normal(0, 0.003, n)])
    cells = int(round(side / resolution))
    tm = TerrainMap(GridSpec(origin=(0.0, 0.0), resolution=resolution, shape=(cells, cells)))
    tm.integrate(points, [side / 2, side / 2, 5.0])
    return tm.cost_map()


def test_a_gentle_bowl_deeper_than_a_step_is_lethal_though_no_step_or_slope_shows():
    def bowl(x, y):  # 0.3 m deep, 1 m radius: its sides climb at most atan(0.6) = 31° at the rim, 0 at the floor
        r2 = ((x - 3.0) ** 2 + (y - 3.0) ** 2) / 1.0
        return np.where(r2 < 1.0, -0.3 + 0.3 * r2, 0.0)

    cm = _surface_map(bowl)
    floor = cells_where(cm, lambda x, y: np.hypot(x - 3.0, y - 3.0) < 0.35)
    assert np.all(cm["depression"][floor] > 0.2) and np.all(cm.passable[floor] == 0)
    assert np.all(cm["step_plane"][floor] < 0.1) and np.all(cm["surface_slope"][floor] < math.radians(20))
    away = cells_where(cm, lambda x, y: np.hypot(x - 3.0, y - 3.0) > 1.6)
    assert np.all(cm.passable[away] == 1)


@pytest.mark.parametrize("degrees, lethal", [(12.0, False), (30.0, True)])
def test_the_world_map_holds_a_smooth_slope_against_the_rovers_steepest_climb(degrees, lethal):
    slope = math.tan(math.radians(degrees))
    cm = _surface_map(lambda x, y: slope * x)
    interior = cells_where(cm, lambda x, y: (x > 0.5) & (x < 5.5) & (y > 0.5) & (y < 5.5))
    assert np.all(cm["depression"][interior] < 0.02) and np.all(cm["step_plane"][interior] < 0.05)
    assert np.all(cm.passable[interior] == (0 if lethal else 1))
    assert np.all(cm["hazard_slope"][interior] == (1 if lethal else 0))


def test_cells_crossed_by_one_scan_line_do_not_invent_steps_from_their_degenerate_planes():
    # a 12° slope sampled by lines 0.3 m apart across 0.25 m cells: many cells hold a single line, whose points
    # fix no plane (the normal about the line is noise); their steps must come from the neighbours' planes
    rng = np.random.default_rng(12)
    lines = []
    for y in np.arange(0.1, 6.0, 0.3):
        x = rng.uniform(0.0, 6.0, 400)
        lines.append(np.column_stack([x, np.full_like(x, y) + rng.normal(0, 0.002, x.size),
                                      math.tan(math.radians(12.0)) * x + 0.05 * y + rng.normal(0, 0.003, x.size)]))
    tm = TerrainMap(GridSpec(origin=(0.0, 0.0), resolution=0.25, shape=(24, 24)))
    tm.integrate(np.concatenate(lines), [3.0, 3.0, 5.0])
    cm = tm.cost_map()
    decided = np.isfinite(cm.passable)
    assert decided.sum() > 200 and np.all(cm.passable[decided] == 1)


def test_the_classifiers_cost_method_decides_a_world_map_too():
    from terrain_rl.classify import default_model

    def box(x, y):
        return np.where((x >= 2.0) & (x <= 2.6) & (np.abs(y) <= 0.3), 0.5, 0.0)

    tm, _ = scan_map(box)
    method = default_model()
    cm = tm.cost_map(method)
    assert cm.metadata["method"]["method"] == method.describe()["method"]
    assert any(name.startswith("p_") for name in cm.layers)  # the classifier's posteriors are layers of the map
    seen = cm["visibility"] == 2
    decided = np.isfinite(cm.passable)
    assert decided.sum() > 50
    assert np.all(seen[decided] | (cm["negative_obstacle"][decided] == 1) | (cm["hidden_obstacle"][decided] == 1))


def test_integration_counts_what_it_fused_dropped_left_outside_and_kept_out():
    grid = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 4))
    points = np.array([
        [0.5, 0.5, 0.0], [0.2, 0.3, 0.01],  # cell (0, 0), the grid's first
        [3.5, 3.5, 0.0],  # the last cell
        [np.nan, 1.0, 0.0], [1.0, np.inf, 0.0],  # dropped
        [-0.5, 1.0, 0.0], [4.5, 1.0, 0.0], [1.0, 9.0, 0.0],  # outside
        [0.6, 0.4, 3.0],  # far above cell (0, 0)'s ground: an overhang
        [3.4, 3.6, 0.9],  # in the last cell's entangle band (the clearance … the rover's height over its ground
        # bound, which a 1 m cell raises by 1.41 m × tan 20° = 0.51 m)
    ])
    tm = TerrainMap(grid)
    result = tm.integrate(points, [2.0, 2.0, 1.0])
    assert (result.points, result.fused, result.dropped_nonfinite, result.outside, result.overhang) == (10, 4, 2, 3, 1)
    assert tm.count[0] == 2 and tm.count[15] == 2 and tm.count.sum() == 4
    assert tm.overhang[0] == 1 and tm.overhead[15] == 1 and tm.overhead.sum() == 1
    assert tm.z_max[0] == 0.01 and tm.z_max[15] == 0.9
    cm = tm.cost_map()
    np.testing.assert_allclose(cm["elevation_std"][0, 0], np.std([0.0, 0.01]), rtol=1e-6)
    assert cm.passable[3, 3] == 0  # entangled


def test_the_ground_under_a_sensor_of_known_height_keeps_a_ceiling_seen_alone_out_of_the_surface():
    # a cell with only ceiling points beside the rover: its own lowest point is the ceiling, so only the
    # sensor's known height above the ground tells the map the ground is 2.1 m lower
    grid = GridSpec(origin=(-2.0, -2.0), resolution=0.5, shape=(8, 8))
    ceiling = np.array([[0.6, 0.1, 2.1], [0.7, 0.2, 2.1], [0.65, 0.3, 2.1]])
    unknown = TerrainMap(grid)
    unknown.integrate(ceiling, [0.0, 0.0, 1.0])
    known = TerrainMap(grid, sensor_height=1.0)
    result = known.integrate(ceiling, [0.0, 0.0, 1.0])
    assert unknown.count.sum() == 3 and unknown.overhang.sum() == 0
    assert known.count.sum() == 0 and result.overhang == 3


def test_rays_from_outside_the_window_are_clipped_to_it_and_rays_that_miss_it_change_nothing():
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.25, shape=(8, 8))
    tm = TerrainMap(grid)
    origin = np.array([-3.0, 0.9, 2.0])
    end = np.array([1.3, 1.1, 0.0])  # enters the window from its left side
    tm.integrate(end[None], origin, misses=np.array([[-3.0, 5.0, 0.0], [-3.0, 0.9, -5.0]]))  # two that never enter
    expected, _ = swept_by_hand(grid, origin, end, 400_001)
    crossed = np.isfinite(expected)
    np.testing.assert_array_equal(np.isfinite(tm.upper), crossed)
    np.testing.assert_allclose(tm.upper[crossed], expected[crossed], atol=2e-5)
    # a ray straight down from above a cell sweeps nothing but ends there
    down = TerrainMap(grid)
    down.integrate(np.array([[1.1, 1.1, 0.0]]), [1.1, 1.1, 1.0])
    assert np.isinf(down.upper).all() and down.count.sum() == 1


@pytest.mark.parametrize("to", [(-3.3, 2.4), (6.2, -4.9), (0.2, 9.6)])
def test_recentre_in_any_direction_matches_a_map_built_on_the_new_window(to):
    rng = np.random.default_rng(13)
    grid = GridSpec(origin=(-5.0, -5.0), resolution=0.5, shape=(20, 20))
    points = rng.uniform(-14.9, 14.9, (40000, 3))
    points[:, 2] = rng.normal(0, 0.05, len(points))
    moved = TerrainMap(grid)
    moved.integrate(points, [0.0, 0.0, 1.0])
    moved.recentre(*to)
    x0, x1, y0, y1 = moved.grid.extent
    assert abs((x0 + x1) / 2 - to[0]) <= 0.25 and abs((y0 + y1) / 2 - to[1]) <= 0.25  # centred to the cell
    direct = TerrainMap(moved.grid)
    direct.integrate(points[(np.abs(points[:, 0]) < 5) & (np.abs(points[:, 1]) < 5)], [0.0, 0.0, 1.0])
    kept = direct.count > 0  # the cells that were inside both windows
    np.testing.assert_array_equal(moved.count[kept], direct.count[kept])
    np.testing.assert_allclose(moved.mean[kept], direct.mean[kept], atol=1e-12)
    assert moved.count[~kept].sum() == 0


def test_a_ground_cell_without_a_plane_is_no_step_above_a_steep_flank_it_lies_below():
    # ground at z = 0; one cell (A) holds a single scan line, so no plane of its own; its neighbour (B) is a
    # rock's flank rising at 50° away from it. Judged by B's plane alone, A lies 0.2 m above B's surface
    # extended back to it (a "step"); but A is lower than B: there is no step to climb down from A
    res = 0.25
    rng = np.random.default_rng(3)
    grid = GridSpec(origin=(0.0, 0.0), resolution=res, shape=(6, 6))
    a, b = (2, 2), (2, 3)
    points = []
    for r in range(6):
        for c in range(6):
            x0, y0 = c * res, r * res
            if (r, c) == a:
                y = rng.uniform(y0, y0 + res, 40)
                points.append(np.column_stack([np.full(40, x0 + res / 2), y, np.zeros(40)]))
                continue
            x, y = rng.uniform(x0, x0 + res, 60), rng.uniform(y0, y0 + res, 60)
            z = 1.2 * (x - x0) if (r, c) == b else np.zeros(60)
            points.append(np.column_stack([x, y, z + rng.normal(0, 0.002, 60)]))
    tm = TerrainMap(grid)
    tm.integrate_survey(np.concatenate(points))
    cm = tm.cost_map()
    assert np.isnan(cm["normal_z"][a]) or cm["lambda1"][a] < (res / 8) ** 2  # A has no plane of its own
    assert cm["step_plane"][a] < 0.05
    assert cm.passable[a] == 1
    assert cm.passable[b] == 0  # the flank itself is too steep


def test_crossing_blocks_whole_gives_the_cell_by_cell_walks_bounds_after_scans_a_recentre_and_a_merge():
    # rays over a hill higher than the sensor (rays rising up its side lower cells there), a ditch and a box,
    # from six poses; the map that crosses blocks a ray cannot lower must end where the walk of every cell of
    # every ray ends
    def height(x, y):
        hill = 2.5 * np.exp(-((x - 5.5) ** 2 + (y + 1.0) ** 2) / 3.0)
        ditch = np.where((x > 2.6) & (x < 3.1) & (y > 0.5), -0.4, 0.0)
        box = np.where((np.abs(x - 3.5) < 0.2) & (np.abs(y + 2.0) < 0.3), 0.35, 0.0)
        return hill + ditch + box

    el, az = np.meshgrid(np.radians(np.arange(-60.0, 15.0, 1.5)), np.radians(np.arange(-50.0, 50.5, 1.5)),
                         indexing="ij")
    directions = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1).reshape(-1, 3)
    scans = []
    for x, y, yaw in [(0.0, 0.0, 0.0), (0.6, 0.3, 0.2), (1.3, -0.4, -0.3), (2.0, 0.1, 0.1), (2.2, -1.5, 0.6),
                      (1.0, 1.2, -0.8)]:
        rotation = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0],
                             [0.0, 0.0, 1.0]])
        rotated = directions @ rotation.T
        origin = np.array([x, y, 0.8 + height(np.array([x]), np.array([y]))[0]])
        hits = cast(height, origin, rotated, step=0.004)
        hit = np.isfinite(hits).all(axis=1)
        scans.append((hits[hit], origin, origin + 8.0 * rotated[~hit]))
    grid = GridSpec(origin=(-2.0, -4.5), resolution=0.125, shape=(70, 90))

    def build(cross):
        tm = TerrainMap(grid)
        if not cross:  # every block's bound infinite: no ray can cross a block whole
            tm._upper_blocks = lambda: np.full_like(TerrainMap._upper_blocks(tm), np.inf)
        for points, origin, misses in scans[:3]:
            tm.integrate(points, origin, misses=misses)
        tm.recentre(2.3, -0.2)  # cells move and unseen ones enter: blocks of the old window no longer apply
        points, origin, misses = scans[3]
        tm.integrate(points, origin, misses=misses)
        other = TerrainMap(tm.grid)
        if not cross:
            other._upper_blocks = tm._upper_blocks
        points, origin, misses = scans[4]
        other.integrate(points, origin, misses=misses)
        tm.merge(other)
        points, origin, misses = scans[5]
        tm.integrate(points, origin, misses=misses)
        return tm

    crossing, cell_by_cell = build(True), build(False)
    swept = np.isfinite(cell_by_cell.upper)
    assert swept.sum() > 2000
    np.testing.assert_array_equal(np.isfinite(crossing.upper), swept)
    np.testing.assert_allclose(crossing.upper[swept], cell_by_cell.upper[swept], rtol=0, atol=1e-12)


def test_a_rising_ray_lowers_the_cells_of_a_block_whose_bound_lies_between_its_heights_in_and_out():
    # every cell swept at 2 m first; then a ray rising from 1 m to 3 m crosses 2 m inside a block, so that
    # block's bound (2 m) lies between the ray's height where it enters the block and where it leaves it
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.125, shape=(16, 48))
    tm = TerrainMap(grid)
    for y in (np.arange(16) + 0.5) * 0.125:
        tm.integrate(np.empty((0, 3)), [0.0, y, 2.0], misses=np.array([[6.5, y, 2.0]]))
    assert np.all(tm.upper == 2.0)
    origin, end = np.array([0.05, 1.0, 1.0]), np.array([6.5, 1.06, 3.2])
    tm.integrate(np.empty((0, 3)), origin, misses=end[None])
    t = np.linspace(0.0, 1.0, 400_001)
    ray = origin + t[:, None] * (end - origin)
    row, col, inside = grid.world_to_cell(ray[:, 0], ray[:, 1])
    expected = np.full(grid.size, 2.0)
    np.minimum.at(expected, (row * grid.cols + col)[inside], ray[inside, 2])
    assert (expected < 2.0 - 0.1).sum() >= 10
    np.testing.assert_allclose(tm.upper, expected, rtol=0, atol=2e-5)


def test_cells_a_recentre_brings_in_are_swept_by_the_next_ray_over_them():
    # every cell swept low (0.5 m), then the window moves 2 m along x: its last 16 columns are new and unseen, and
    # a ray at 1 m over the whole row must sweep them, though it lowers none of the cells that stayed
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.125, shape=(16, 48))
    tm = TerrainMap(grid)
    for y in (np.arange(16) + 0.5) * 0.125:
        tm.integrate(np.empty((0, 3)), [-0.1, y, 0.5], misses=np.array([[6.5, y, 0.5]]))
    assert np.all(tm.upper == 0.5)
    tm.recentre(3.0 + 2.0, 1.0)
    assert tm.grid.origin == (2.0, 0.0)
    tm.integrate(np.empty((0, 3)), [2.01, 1.01, 1.0], misses=np.array([[8.5, 1.01, 1.0]]))
    upper = tm.upper.reshape(grid.shape)
    np.testing.assert_array_equal(upper[8, :32], 0.5)  # kept: the ray is higher
    np.testing.assert_array_equal(upper[8, 32:], 1.0)  # brought in by the move, swept by the ray
    assert np.isinf(upper[:8, 32:]).all() and np.isinf(upper[9:, 32:]).all()


@pytest.mark.parametrize("cells", [0, 1, 2])
def test_the_hidden_rest_of_an_obstacle_is_the_unseen_part_of_its_dilation_by_the_square(cells):
    from scipy import ndimage

    from terrain_rl.mapping._kernels import hidden_kernel

    rng = np.random.default_rng(cells)
    for _ in range(20):
        seen = rng.random((23, 31)) < 0.6
        lethal = rng.random((23, 31)) < 0.15
        out = np.empty(seen.shape, bool)
        hidden_kernel(seen, lethal, cells, out)
        dilated = ndimage.binary_dilation(seen & lethal, structure=np.ones((3, 3), bool), iterations=cells) \
            if cells else seen & lethal
        np.testing.assert_array_equal(out, ~seen & dilated)
        assert cells == 0 or out.any()
