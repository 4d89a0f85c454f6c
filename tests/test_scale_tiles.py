"""Survey tiles mapped on Dask (terrain_rl.scale): the merged map is the one-process map of all points, a tile
that cannot be read is named, and a worker killed mid-run costs no result.

The reference is independent of the tiling: ``bin_points`` over every tile's points read back from the files,
in one call, on the survey's grid. The clusters are real ``dask.distributed`` LocalClusters of worker processes.
"""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from terrain_rl.errors import InputError
from terrain_rl.features.grid import bin_points
from terrain_rl.grid import GridSpec
from terrain_rl.io import read_points, write_points
from terrain_rl.mapping import TerrainMap, lattice_offset, merge_windows
from terrain_rl.scale import MissingTilesError, map_tiles, survey_grid, tile_bounds
from terrain_rl.scale.tiles import local_cluster, map_tile

OFFSET = np.array([6.1e5, 4.3e6, 250.0])  # UTM-like: the 1e-9 must hold at 10^6 m


def surface(rng, x0, y0, side, n):
    xy = rng.uniform([x0, y0], [x0 + side, y0 + side], (n, 2))
    z = 0.3 * np.sin(xy[:, 0] / 3.0) + 0.2 * np.cos(xy[:, 1] / 2.0) + rng.normal(0, 0.02, n)
    return np.column_stack([xy, z]) + OFFSET


def write_tiles(folder, rng, layout=(3, 2), side=6.0, n=4000, overlap=1.0, suffix=".las"):
    """Tiles in a grid layout that overlap their neighbours by ``overlap`` m (as survey strips do)."""
    paths = []
    for k in range(layout[0] * layout[1]):
        x0, y0 = (k % layout[0]) * side, (k // layout[0]) * side
        path = folder / f"tile_{k}{suffix}"
        write_points(path, surface(rng, x0 - overlap, y0 - overlap, side + overlap, n))
        paths.append(path)
    return paths


def all_points(paths):
    return np.concatenate([read_points(p).points for p in paths])


def assert_same_statistics(got: TerrainMap, points, tol=1e-9):
    ref = bin_points(points, got.grid)
    stats = got.stats()
    np.testing.assert_array_equal(stats.count, ref.count)
    seen = ref.count > 0
    np.testing.assert_allclose(stats.mean[seen], ref.mean[seen], rtol=0, atol=tol)
    np.testing.assert_allclose(stats.covariance[seen], ref.covariance[seen], rtol=0, atol=tol)
    np.testing.assert_array_equal(stats.z_min[seen], ref.z_min[seen])
    np.testing.assert_array_equal(stats.z_max[seen], ref.z_max[seen])


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import Client

    with local_cluster(2) as made, Client(made) as client:
        yield made, client


# ------------------------------------------------------------------------------ windows and the survey fusion
def test_integrate_survey_in_any_tiling_is_bin_points_of_all_points(rng):
    points = surface(rng, 0, 0, 10, 20000)
    grid = GridSpec.covering(points, cells=None, resolution=0.5)
    whole = TerrainMap(grid)
    whole.integrate_survey(points)
    assert_same_statistics(whole, points)
    # four interleaved parts, each on its own window, joined in two different trees
    parts = []
    for k in range(4):
        part = points[k::4]
        m = TerrainMap(grid)
        m.integrate_survey(part)
        lo = np.floor((part[:, :2].min(axis=0) - grid.origin) / 0.5).astype(int)
        hi = np.floor((part[:, :2].max(axis=0) - grid.origin) / 0.5).astype(int)
        window = GridSpec(origin=(grid.origin[0] + lo[0] * 0.5, grid.origin[1] + lo[1] * 0.5), resolution=0.5,
                          shape=(hi[1] - lo[1] + 1, hi[0] - lo[0] + 1))
        parts.append(m.window(window))
    left = merge_windows(merge_windows(merge_windows(parts[0], parts[1]), parts[2]), parts[3]).window(grid)
    right = merge_windows(parts[3], merge_windows(parts[2], merge_windows(parts[1], parts[0]))).window(grid)
    assert_same_statistics(left, points)
    assert_same_statistics(right, points)


def test_a_survey_has_no_overhangs_and_no_rays(rng):
    """A canopy 3 m over the ground is surface in a survey (what the points say), an overhang for a rover."""
    ground = np.column_stack([rng.uniform(0, 2, (400, 2)), np.zeros(400)])
    canopy = np.column_stack([rng.uniform(0, 2, (100, 2)), np.full(100, 3.0)])
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(4, 4))
    survey = TerrainMap(grid)
    done = survey.integrate_survey(np.concatenate([ground, canopy]))
    assert (done.fused, done.overhang, done.rays) == (500, 0, 0)
    assert survey.overhead.sum() == 0 and np.isinf(survey.upper).all()
    rover = TerrainMap(grid)
    rover.integrate(np.concatenate([ground, canopy]), (1.0, -3.0, 1.0))
    assert rover.overhang.sum() > 0


def test_window_keeps_the_shared_cells_exactly(rng):
    points = surface(rng, 0, 0, 4, 3000)
    grid = GridSpec.covering(points, cells=None, resolution=0.25)
    m = TerrainMap(grid)
    m.integrate_survey(points)
    shifted = GridSpec(origin=(grid.origin[0] + 3 * 0.25, grid.origin[1] - 2 * 0.25), resolution=0.25,
                       shape=(grid.rows + 5, grid.cols - 4))
    moved = m.window(shifted)
    assert lattice_offset(grid, shifted) == (-2, 3)
    back = moved.window(grid)
    # the cells both windows hold are unchanged; the columns the shifted window left out are empty now
    np.testing.assert_array_equal(back.count.reshape(grid.shape)[:, 3:grid.cols - 1],
                                  m.count.reshape(grid.shape)[:, 3:grid.cols - 1])
    assert back.count.reshape(grid.shape)[:, :3].sum() == 0
    assert moved.count.sum() == m.count.reshape(grid.shape)[:, 3:grid.cols - 1].sum()


@pytest.mark.parametrize("origin, resolution, what", [((0.1, 0.0), 0.25, "whole number"),
                                                      ((0.0, 0.0), 0.5, "different resolutions")])
def test_windows_off_the_lattice_are_refused(origin, resolution, what):
    a = TerrainMap(GridSpec(origin=(0.0, 0.0), resolution=0.25, shape=(4, 4)))
    b = TerrainMap(GridSpec(origin=origin, resolution=resolution, shape=(4, 4)))
    with pytest.raises(InputError, match=what):
        merge_windows(a, b)


def test_a_map_sent_to_a_worker_keeps_its_statistics_and_can_fuse_again(rng):
    import pickle

    points = surface(rng, 0, 0, 3, 2000)
    grid = GridSpec.covering(points, cells=None, resolution=0.5)
    m = TerrainMap(grid)
    m.integrate_survey(points[:1000])
    copy = pickle.loads(pickle.dumps(m))
    assert "_stamp" not in m.__getstate__()
    copy.integrate_survey(points[1000:])
    assert_same_statistics(copy, points)


def test_a_tile_result_crosses_dask_as_frames_and_arrives_whole_and_fusable(tmp_path, rng):
    from distributed.protocol import deserialize, serialize

    from terrain_rl.mapping.terrain_map import STATISTICS
    from terrain_rl.scale import _dask_wire  # noqa: F401  (registers the layout)

    path = write_tiles(tmp_path, rng, layout=(1, 1), n=3000)[0]
    points = read_points(path).points
    grid = GridSpec.covering(points, cells=None, resolution=0.5)
    sent = map_tile(path, grid)
    sent.failed = (("elsewhere.las", "unreadable"),)
    header, frames = serialize(sent, serializers=("dask",), on_error="raise")
    assert len(frames) == len(STATISTICS)  # a frame per statistic, not one pickle of the map
    got = deserialize(header, [bytes(f) for f in frames])  # as a socket delivers them: read-only
    for field in ("tiles", "points", "fused", "outside", "dropped_nonfinite", "filtered", "failed", "crs"):
        assert getattr(got, field) == getattr(sent, field), field
    assert got.map.grid == sent.map.grid and got.map.scans == sent.map.scans
    for name in STATISTICS:
        np.testing.assert_array_equal(getattr(got.map, name), getattr(sent.map, name), err_msg=name)
    more = surface(rng, 0, 0, 6, 500)
    got.map.integrate_survey(more)  # read-only frames would refuse this
    assert_same_statistics(got.map, np.concatenate([points, more]))
    empty = deserialize(*serialize(type(sent)(None, tiles=0, failed=sent.failed), serializers=("dask",),
                                   on_error="raise"))
    assert empty.map is None and empty.failed == sent.failed


def _frames_registered() -> bool:
    from distributed.protocol.serialize import dask_serialize

    from terrain_rl.scale.tiles import TileResult

    try:
        dask_serialize.dispatch(TileResult)
    except TypeError:
        return False
    return True


def test_a_run_on_dask_lays_tile_results_out_as_frames_on_every_worker(tmp_path, rng):
    from dask.distributed import Client

    paths = write_tiles(tmp_path, rng, layout=(2, 1), n=2000)
    with local_cluster(2) as made, Client(made) as client:  # fresh workers: nothing registered yet
        map_tiles(paths, resolution=0.5, client=client)
        assert all(client.run(_frames_registered).values())


# ------------------------------------------------------------------------------ map_tiles
def test_tile_bounds_come_from_the_las_header(tmp_path, rng):
    path = write_tiles(tmp_path, rng, layout=(1, 1))[0]
    points = read_points(path).points
    b = tile_bounds(path)
    assert b.error == ""
    assert b.x_min == pytest.approx(points[:, 0].min(), abs=1e-3)
    assert b.y_max == pytest.approx(points[:, 1].max(), abs=1e-3)


def test_one_process_map_of_tiles_is_the_map_of_all_points(tmp_path, rng):
    paths = write_tiles(tmp_path, rng)
    result = map_tiles(paths, resolution=0.5)
    assert result.engine == "one process" and result.tiles == 6 and result.failed == ()
    points = all_points(paths)
    assert result.points == len(points) and result.fused == len(points) and result.outside == 0
    assert_same_statistics(result.map, points)


def test_each_tile_is_mapped_on_its_own_window_not_the_survey_grid(tmp_path, rng):
    paths = write_tiles(tmp_path, rng, layout=(4, 1), side=10.0)
    grid = survey_grid([tile_bounds(p) for p in paths], 0.5)
    tile = map_tile(paths[0], grid)
    assert tile.map.grid.size < grid.size / 3  # one tile of four: its window, so a worker holds one tile
    assert tile.map.grid.cols <= (11.0 / 0.5) + 1


def test_dask_two_workers_give_the_one_process_map_to_1e9(cluster, tmp_path, rng):
    _, client = cluster
    paths = write_tiles(tmp_path, rng)
    result = map_tiles(list(reversed(paths)), resolution=0.5, client=client)
    assert result.tiles == 6 and result.engine.startswith("dask")
    one = map_tiles(paths, resolution=0.5)
    assert result.map.grid == one.map.grid
    assert_same_statistics(result.map, all_points(paths))


def test_a_tile_that_cannot_be_read_is_named_and_fails_the_run(cluster, tmp_path, rng):
    _, client = cluster
    paths = write_tiles(tmp_path, rng, layout=(2, 1))
    torn = tmp_path / "torn.las"
    torn.write_bytes(paths[0].read_bytes()[:700])
    missing = tmp_path / "missing.las"
    with pytest.raises(MissingTilesError, match="2 tile") as caught:
        map_tiles(paths + [torn, missing], resolution=0.5, client=client)
    named = dict(caught.value.failed)
    assert set(named) == {str(torn), str(missing)}
    assert "--allow-missing" in str(caught.value)
    kept = map_tiles(paths + [torn, missing], resolution=0.5, client=client, allow_missing=True)
    assert {p for p, _ in kept.failed} == {str(torn), str(missing)} and kept.tiles == 2
    assert_same_statistics(kept.map, all_points(paths))


def test_bad_arguments_are_refused_before_any_cluster_starts(tmp_path):
    with pytest.raises(InputError, match="--workers"):
        map_tiles([tmp_path / "a.las"], resolution=0.5, workers=0)
    with pytest.raises(InputError, match="not both"):
        map_tiles([tmp_path / "a.las"], resolution=0.5, workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(InputError, match="scheduler address"):
        map_tiles([tmp_path / "a.las"], resolution=0.5, scheduler="localhost")
    with pytest.raises(InputError, match="none of the tiles") as caught:
        map_tiles([tmp_path / "a.las"], resolution=0.5)
    assert f"{tmp_path / 'a.las'}: no such file" in str(caught.value)  # which tile, and why


def test_a_worker_killed_mid_run_costs_no_result(tmp_path, rng):
    """The worker holding a finished tile's map is killed (SIGKILL) while the run is still going: the scheduler
    recomputes what it held, and the map is still that of all points."""
    from dask.distributed import Client

    paths = write_tiles(tmp_path, rng, layout=(4, 4), side=5.0, n=60000, overlap=0.5)
    grid = survey_grid([tile_bounds(p) for p in paths], 0.25)
    with local_cluster(2) as made, Client(made) as client:
        client.submit(map_tile, paths[0], grid).result()  # the workers' imports and kernels warm
        outcome = {}
        run = threading.Thread(target=lambda: outcome.update(result=map_tiles(paths, grid, client=client)))
        run.start()
        victim = None
        deadline = time.monotonic() + 120
        while victim is None and run.is_alive() and time.monotonic() < deadline:
            held = client.run_on_scheduler(lambda dask_scheduler: [
                next(iter(ts.who_has)).address for ts in dask_scheduler.tasks.values()
                if str(ts.key).startswith(("map_tile", "combine")) and ts.state == "memory" and ts.who_has])
            if held:
                victim = held[0]
            else:
                time.sleep(0.005)
        assert victim is not None and run.is_alive(), "the run ended before a worker holding a result was killed"
        pid = client.run(os.getpid, workers=[victim])[victim]
        os.kill(pid, signal.SIGKILL)
        run.join(timeout=300)
        assert not run.is_alive()
        assert victim not in client.scheduler_info()["workers"]
    assert_same_statistics(outcome["result"].map, all_points(paths))


# ------------------------------------------------------------------------------ the command
def test_cli_map_of_tiles_on_workers_matches_one_process(tmp_path, rng):
    paths = write_tiles(tmp_path, rng, layout=(2, 2))
    tiles = [str(p) for p in paths]
    base = [sys.executable, "-m", "terrain_rl.cli", "map", *tiles, "--resolution", "0.5"]
    one = subprocess.run(base + ["-o", str(tmp_path / "one.npz")], capture_output=True, text=True, timeout=300)
    assert one.returncode == 0, one.stderr
    assert "4 tiles mapped" in one.stdout and "one process" in one.stdout
    two = subprocess.run(base + ["-o", str(tmp_path / "two.npz"), "--workers", "2"], capture_output=True,
                         text=True, timeout=300)
    assert two.returncode == 0, two.stderr
    assert "dashboard http" in two.stdout and "2 worker" in two.stdout
    from terrain_rl.costmap import CostMap

    a, b = CostMap.load(tmp_path / "one.npz"), CostMap.load(tmp_path / "two.npz")
    assert a.grid == b.grid
    for name in ("elevation", "certainty", "cost", "passable"):
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-9, equal_nan=True)


def test_cli_names_a_missing_tile_and_lists_it_with_allow_missing(tmp_path, rng):
    paths = [str(p) for p in write_tiles(tmp_path, rng, layout=(2, 1))]
    missing = str(tmp_path / "gone.laz")
    base = [sys.executable, "-m", "terrain_rl.cli", "map", *paths, missing, "--resolution", "0.5", "-o",
            str(tmp_path / "m.npz")]
    failed = subprocess.run(base, capture_output=True, text=True, timeout=300)
    assert failed.returncode != 0 and "gone.laz" in failed.stderr and "--allow-missing" in failed.stderr
    assert not (tmp_path / "m.npz").exists()
    kept = subprocess.run(base + ["--allow-missing"], capture_output=True, text=True, timeout=300)
    assert kept.returncode == 0, kept.stderr
    assert "1 tile(s) left out" in kept.stdout and "gone.laz" in kept.stdout


def test_a_tile_window_is_the_box_of_the_cells_its_finite_points_fill_inside_the_grid(tmp_path):
    grid = GridSpec(origin=(OFFSET[0], OFFSET[1]), resolution=0.5, shape=(10, 20))
    inside = np.array([[1.2, 2.6, 0.0], [3.0, 1.0, 0.1], [2.49, 4.999, 0.2]]) + OFFSET  # cols 2 … 6, rows 2 … 9
    outside = np.array([[-0.01, 2.0, 0.0], [10.0, 2.0, 0.0], [3.0, 5.0, 0.0]]) + OFFSET  # left, right, above
    broken = np.array([[np.nan, 2.0, 0.0], [2.0, np.inf, 0.0], [2.0, 2.0, np.nan]])  # would widen the box
    points = np.concatenate([inside, outside, broken])
    path = tmp_path / "tile.npy"
    np.save(path, points)
    result = map_tile(path, grid)
    window = result.map.grid
    assert window.shape == (8, 5)  # rows 2 … 9, cols 2 … 6
    assert window.origin == pytest.approx((OFFSET[0] + 1.0, OFFSET[1] + 1.0))
    assert (result.points, result.fused, result.outside, result.dropped_nonfinite) == (9, 3, 3, 3)
    np.save(path, outside)
    assert map_tile(path, grid).map is None
