"""Deciding a window of the world map: the box a scan changed, and a box of the map decided on its own, give
what deciding the whole map gives, cell for cell; methods whose decision is global are decided whole."""

import numpy as np
import pytest

from terrain_rl.classify import default_model
from terrain_rl.decision import ThresholdBaseline
from terrain_rl.envs.sensing import NEAR_SCAN_PLAN, SensedMap
from terrain_rl.envs.world import get_world, sample_episode
from terrain_rl.errors import InputError
from terrain_rl.grid import GridSpec
from terrain_rl.mapping import TerrainMap, map_cost_method
from terrain_rl.mapping.terrain_map import BASIN_DEPTH_FACTOR
from terrain_rl.rover import K10
from terrain_rl.sim.lidar import SimulatedLidar

STATS = ("count", "mean", "m2", "z_min", "z_max", "upper", "overhead", "overhang")


def _poses(world, seed, n):
    """n poses along a drive from a free start towards a goal, turning a little at each."""
    rng = np.random.default_rng(seed)
    (x, y, yaw), (gx, gy) = sample_episode(world, rng, (6.0, 9.0))
    poses = []
    for k in range(n):
        t = k / max(n - 1, 1)
        poses.append((x + t * (gx - x), y + t * (gy - y), yaw + 0.4 * np.sin(k)))
    return poses


def _full(sensed):
    layers, _ = sensed.terrain_map.decision_layers(sensed.method)
    passable = layers["passable"].astype(np.float32)
    return passable, layers["visibility"]


@pytest.mark.parametrize("preset, size_m, plan", [("lunar", 16.0, None), ("field", 32.0, NEAR_SCAN_PLAN)])
def test_the_sensed_map_decided_around_each_scan_equals_the_whole_maps_decision(preset, size_m, plan):
    world = get_world(7, preset=preset, size_m=size_m)
    sensed = SensedMap(world, plan=plan, rng=np.random.default_rng(0))
    windows = []
    for pose in _poses(world, 3, 10):
        before = {name: getattr(sensed.terrain_map, name).copy() for name in STATS}
        sensed.terrain_map._changed = None
        image = SimulatedLidar(world.terrain, pose=pose, seed=sensed.rng).scan(sensed.plan)
        sensed.terrain_map.integrate_image(image)
        changed = sensed.terrain_map._changed
        windows.append((changed[1] - changed[0]) * (changed[3] - changed[2]) / world.map_grid.size)
        sensed._decide()
        passable, visibility = _full(sensed)
        np.testing.assert_array_equal(sensed.passable, passable)
        np.testing.assert_array_equal(sensed.visibility, visibility)
        cost, _ = sensed.terrain_map.decision_layers(sensed.method)
        known = np.isfinite(passable)
        expected_cost = np.where(known, np.where(passable == 0, 1.0, np.clip(
            np.nan_to_num(cost["cost"].astype(np.float32), nan=1.0), 0, 1)), np.nan)
        np.testing.assert_array_equal(sensed.cost, expected_cost.astype(np.float32))
        # every cell whose statistics the scan changed lies in the box it marked
        rows, cols = world.map_grid.shape
        inside = np.zeros((rows, cols), bool)
        inside[changed[0]:changed[1], changed[2]:changed[3]] = True
        for name in STATS:
            now = getattr(sensed.terrain_map, name).reshape((rows, cols, -1))
            moved = ~np.all((now == before[name].reshape((rows, cols, -1)))
                            | (np.isnan(now) & np.isnan(before[name].reshape((rows, cols, -1)))), axis=2)
            assert not (moved & ~inside).any(), name
    assert (passable == 0).sum() > 20 and np.isfinite(passable).sum() > 300  # the map decided real hazards
    if size_m == 32.0:  # on the larger map a scan's box is a part of it, which is the point
        assert max(windows) < 0.6


@pytest.mark.parametrize("decision", ["thresholds", "classifier"])
def test_a_box_decided_alone_equals_that_box_of_the_whole_maps_decision(decision):
    world = get_world(11, preset="lunar", size_m=16.0)
    tmap = TerrainMap(world.map_grid, world.profile)
    for pose in _poses(world, 5, 4):
        tmap.integrate_image(SimulatedLidar(world.terrain, pose=pose, seed=1).scan(NEAR_SCAN_PLAN))
    method = map_cost_method(world.profile)
    if decision == "classifier":  # its context windows (up to 11 × 11 cells) read features around each cell
        method = default_model(world.profile, geometry=method)
        assert tmap.decision_reach(method) > tmap.decision_reach(map_cost_method(world.profile))
    whole, _ = tmap.decision_layers(method)
    rng = np.random.default_rng(2)
    rows, cols = world.map_grid.shape
    for _ in range(12):
        r0, c0 = rng.integers(0, rows - 1), rng.integers(0, cols - 1)
        r1, c1 = rng.integers(r0 + 1, rows + 1), rng.integers(c0 + 1, cols + 1)
        box, _ = tmap.decision_layers(method, rows=slice(r0, r1), cols=slice(c0, c1))
        assert set(box) == set(whole)
        for name, layer in whole.items():
            where = f"{name} in {r0, r1, c0, c1}"
            if decision == "classifier" and (name.startswith("p_") or name in ("familiarity", "cost")):
                # the GMM's scores are matrix products over a block of rows, whose last bit depends on the block
                np.testing.assert_allclose(box[name], layer[r0:r1, c0:c1], rtol=1e-12, atol=1e-12, err_msg=where)
            else:
                np.testing.assert_array_equal(box[name], layer[r0:r1, c0:c1], err_msg=where)


def test_a_global_decision_is_decided_whole():
    world = get_world(2, preset="lunar", size_m=16.0)
    minmax = ThresholdBaseline(normalization="minmax")
    tmap = TerrainMap(world.map_grid, world.profile)
    assert tmap.decision_reach(minmax) is None
    assert tmap.decision_reach(map_cost_method(world.profile)) >= 6  # hidden (1) + feature (1) + shadow (4) cells
    with pytest.raises(InputError, match="whole map"):
        tmap.decision_layers(minmax, rows=slice(0, 5), cols=slice(0, 5))
    sensed = SensedMap(world, method=minmax, rng=np.random.default_rng(0))
    for pose in _poses(world, 1, 3):
        sensed.scan(*pose)
    layers, _ = sensed.terrain_map.decision_layers(minmax)
    np.testing.assert_array_equal(sensed.passable, layers["passable"].astype(np.float32))


@pytest.mark.parametrize("rows, message", [
    ((5, 2), r"rows must be a slice of the grid's rows \(e.g. rows=slice\(10, 40\)\), got \(5, 2\)"),
    (slice(0, 10, 2), "step 1"),
    (slice(8, 8), "holds none of the grid's"),
    (slice(500, 600), "holds none of the grid's"),
])
def test_a_box_that_is_not_a_slice_of_cells_is_named(rows, message):
    world = get_world(2, preset="lunar", size_m=16.0)
    tmap = TerrainMap(world.map_grid, world.profile)
    with pytest.raises(InputError, match=message):
        tmap.decision_layers(map_cost_method(world.profile), rows=rows)
    with pytest.raises(InputError, match=message.replace("rows", "cols")):
        tmap.decision_layers(map_cost_method(world.profile), cols=rows)


def test_changes_are_taken_once_and_a_merge_or_a_move_changes_everything():
    world = get_world(2, preset="lunar", size_m=16.0)
    tmap = TerrainMap(world.map_grid, world.profile)
    assert tmap.take_changes() is None
    pose = _poses(world, 1, 1)[0]
    tmap.integrate_image(SimulatedLidar(world.terrain, pose=pose, seed=1).scan())
    rows, cols = tmap.take_changes()
    assert 0 < (rows.stop - rows.start) * (cols.stop - cols.start) <= world.map_grid.size
    assert tmap.take_changes() is None
    tmap.merge(tmap.copy())
    assert tmap.take_changes() == (slice(0, world.map_grid.rows), slice(0, world.map_grid.cols))
    tmap.recentre(2.0, 1.0)
    assert tmap.take_changes() == (slice(0, world.map_grid.rows), slice(0, world.map_grid.cols))


def test_the_sensed_map_decided_again_after_each_small_change_equals_the_whole_maps_decision():
    # a change of one cell moves decisions up to the decision's reach away: the method's (its neighbours' steps)
    # and the map's own (shadows, depressions, hidden sides, pockets), each stage kept and decided on its margin
    world = get_world(3, preset="lunar", size_m=16.0)
    sensed = SensedMap(world, plan=NEAR_SCAN_PLAN, rng=np.random.default_rng(0))
    for pose in _poses(world, 2, 3):
        sensed.scan(*pose)
    g = world.map_grid
    rng = np.random.default_rng(5)
    seen = np.argwhere(sensed.visibility == 2)
    changes = 0
    for _ in range(120):
        r, c = seen[rng.integers(len(seen))] + rng.integers(-3, 4, 2)
        r, c = int(np.clip(r, 0, g.rows - 1)), int(np.clip(c, 0, g.cols - 1))
        x0, y0 = g.origin[0] + c * g.resolution, g.origin[1] + r * g.resolution
        ground = float(world.terrain.height_at(x0 + g.resolution / 2, y0 + g.resolution / 2))
        # a few points of a small rock (or a hole's floor) inside that one cell, seen from straight above it
        rise = rng.choice([0.25, 0.12, -0.3])
        xy = rng.uniform(0.05, 0.2, (6, 2)) * g.resolution / 0.25
        points = np.column_stack([x0 + xy[:, 0], y0 + xy[:, 1], ground + rise + rng.normal(0, 0.005, 6)])
        before = sensed.passable.copy()
        sensed.fuse_points(points, (x0 + g.resolution / 2, y0 + g.resolution / 2, ground + 1.5))
        passable, visibility = _full(sensed)
        np.testing.assert_array_equal(sensed.passable, passable)
        np.testing.assert_array_equal(sensed.visibility, visibility)
        changes += int(np.count_nonzero(np.nan_to_num(before, nan=-1) != np.nan_to_num(passable, nan=-1)) > 1)
    assert changes > 40  # most changes moved more than their own cell's decision


CHAIN_RES = 0.25


def _cell_points(r, c, z, n=3):
    """n × n survey points on a lattice inside cell (r, c) of a 0.25 m grid at the origin, at heights z."""
    u = (np.arange(n) + 0.5) / n * CHAIN_RES
    xx, yy = np.meshgrid(u, u)
    x, y = c * CHAIN_RES + xx.ravel(), r * CHAIN_RES + yy.ravel()
    return np.column_stack([x, y, np.broadcast_to(np.asarray(z, float), x.shape)])


def _chain_scene(post: float) -> TerrainMap:
    """Flat ground with the second stage's longest chain, 9 cells end to end along row 15: a post at column 10
    (``post`` m high) is the high side that makes the slightly low cell (15, 14) a depression (the cells either
    side of it are read 4 cells out); that cell lethal, the unseen cell behind it (15, 15) is its hidden side;
    that closes the last gap in a ring of rough cells around a 4 × 4 plateau 7 cm high (columns 16–19), which
    is then a pocket. Its far column lies 9 cells from the post."""
    unseen = {(14, 15), (15, 15), (16, 15)}  # the ring's cells by the gap: lethal as the rough ring's hidden sides
    ring = {(r, c) for r in range(13, 19) for c in range(15, 21) if r in (13, 18) or c in (15, 20)} - unseen
    plateau = {(r, c) for r in range(14, 18) for c in range(16, 20)}
    rough = np.tile([0.08, -0.08], 8)  # level on average, lethal by its roughness, below any step
    cells = []
    for r in range(30):
        for c in range(60):
            if (r, c) in unseen:
                continue
            z = (rough if (r, c) in ring else 0.07 if (r, c) in plateau else -0.05 if (r, c) == (15, 14)
                 else post if (r, c) == (15, 10) else 0.0)
            cells.append(_cell_points(r, c, z, 4 if (r, c) in ring else 3))
    tmap = TerrainMap(GridSpec(origin=(0.0, 0.0), resolution=CHAIN_RES, shape=(30, 60)), K10)
    tmap.integrate_survey(np.concatenate(cells))
    return tmap


def test_the_second_stages_longest_chain_is_decided_in_full_wherever_the_change_lies():
    # a cell's second-stage decision can hang on a cell 9 away (depression 4 + hidden side 1 + pocket 4): the
    # window decided after a change must reach that far past the box it returns, wherever the change lies
    method = map_cost_method(K10)
    plateau = (slice(14, 18), slice(16, 20))
    for post, pocket in ((0.3, 1.0), (0.0, 0.0)):  # without the post there is no depression, so no pocket
        layers, _ = _chain_scene(post).decision_layers(method)
        assert (layers["pocket"][plateau] == pocket).all()
        assert layers["passable"][15, 14] == (0.0 if post else 1.0)
    tmap = _chain_scene(0.3)
    _, _, first = tmap._surface_decision(method)
    reached = 0
    for col in range(20, 56):  # a few ground points added in one cell of row 15, 1 to 36 cells past the plateau
        changed = tmap.copy()
        surface = (first["passable"].copy(), first["cost"].copy(),
                   tmap.basin(first["passable"]) > BASIN_DEPTH_FACTOR * K10.max_step)
        changed.take_changes()
        changed.integrate_survey(_cell_points(15, col, 0.0, 2))
        box, update = changed.update_decision(method, changed.take_changes(), surface)
        whole, _ = changed.decision_layers(method)
        np.testing.assert_array_equal(update["passable"], whole["passable"][box], err_msg=f"change at column {col}")
        reached += box[1].start <= 19
    assert 0 < reached < 36  # the plateau both inside and outside the returned box
