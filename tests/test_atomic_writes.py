"""Every file terrain_rl saves is written atomically (a temporary file in the same folder, fsync'd, renamed):
a failure at any step leaves the previous file byte for byte and no temporary; the file written is exactly the
one named; a folder is refused."""

from __future__ import annotations

import os

import numpy as np
import pytest

from terrain_rl import _atomic as atomic
from terrain_rl.classify.gmm import SaliencyGMMClassifier
from terrain_rl.classify.persistence import save_model
from terrain_rl.costmap import CostMap
from terrain_rl.decision import build_costmap
from terrain_rl.errors import InputError
from terrain_rl.features.table import FeatureTable
from terrain_rl.io import read_points, write_points
from terrain_rl.planning.export import save_costmap_2d, save_nav2_map, to_occupancy_grid
from terrain_rl.rangeimage import ScanPlan
from terrain_rl.sim.lidar import SimulatedLidar
from terrain_rl.sim.presets import flat_terrain

RNG = np.random.default_rng(0)
POINTS = np.column_stack([RNG.uniform(0, 2, 300), RNG.uniform(0, 2, 300), RNG.normal(0, 0.01, 300)])


@pytest.fixture(scope="module")
def cost_map():
    return build_costmap(POINTS, cells=4)


def _gmm():
    x = np.vstack([RNG.normal(0, 1, (60, 2)), RNG.normal(4, 1, (60, 2))])
    return SaliencyGMMClassifier(n_components=1, random_state=0).fit(FeatureTable(x, ("a", "b")),
                                                                      np.repeat([0, 1], 60))


# name → (file name, writer(path)); each writes a different content on each call (so a kept old file shows).
def _savers(cost_map):
    image = SimulatedLidar(flat_terrain(), seed=0).scan(ScanPlan(lines=4, tilt_start_deg=-40, tilt_end_deg=-20))
    return {
        "cost map": ("map.npz", lambda p, k: build_costmap(POINTS + k, cells=4).save(p)),
        "range image": ("scan.npz", lambda p, k: (image.meta.update(k=k), image.save(p))),
        "occupancy": ("occ.npz", lambda p, k: to_occupancy_grid(cost_map, frame_id=f"f{k}").save(p)),
        "costmap_2d": ("c2d.npz", lambda p, k: save_costmap_2d(build_costmap(POINTS + k, cells=4), p)),
        "nav2 yaml": ("nav.yaml", lambda p, k: save_nav2_map(cost_map, p, occupied_thresh=0.6 + 0.01 * k)),
        "model npz": ("model.npz", lambda p, k: (m := _gmm(), setattr(m, "reject_threshold", 0.1 * k),
                                                 save_model(m, p))),
        "model json": ("model.json", lambda p, k: (m := _gmm(), setattr(m, "reject_threshold", 0.1 * k),
                                                   save_model(m, p))),
        "points las": ("cloud.las", lambda p, k: write_points(p, POINTS + k)),
        "points ply": ("cloud.ply", lambda p, k: write_points(p, POINTS + k)),
        "points xyz": ("cloud.xyz", lambda p, k: write_points(p, POINTS + k)),
        "points npy": ("cloud.npy", lambda p, k: write_points(p, POINTS + k)),
        "points npz": ("cloud.npz", lambda p, k: write_points(p, POINTS + k)),
    }


SAVERS = ["cost map", "range image", "occupancy", "costmap_2d", "nav2 yaml", "model npz", "model json",
          "points las", "points ply", "points xyz", "points npy", "points npz"]


def _fail(*args, **kwargs):
    raise OSError(5, "Input/output error")


@pytest.mark.parametrize("fault", ["fsync fails", "rename fails"])
@pytest.mark.parametrize("saver", SAVERS)
def test_a_failed_save_leaves_the_previous_file_and_no_temporary(tmp_path, cost_map, monkeypatch, saver, fault):
    name, write = _savers(cost_map)[saver]
    path = tmp_path / name
    write(path, 0)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    monkeypatch.setattr(atomic.os, "fsync" if fault == "fsync fails" else "replace", _fail)
    with pytest.raises(OSError, match="Input/output error"):
        write(path, 1)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


@pytest.mark.parametrize("saver", SAVERS)
def test_a_save_goes_through_a_rename_in_the_same_folder(tmp_path, cost_map, monkeypatch, saver):
    name, write = _savers(cost_map)[saver]
    renames = []
    real = os.replace

    def recording(src, dst):
        renames.append((os.path.dirname(os.fspath(src)), os.fspath(dst)))
        real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", recording)
    write(tmp_path / name, 0)
    assert renames and all(folder == str(tmp_path) for folder, _ in renames)
    assert str(tmp_path / name) in [dst for _, dst in renames]


@pytest.mark.parametrize("name", ["map", "map.bin", "map.npz.tmp"])
def test_the_named_file_is_written_exactly(tmp_path, cost_map, name):
    cost_map.save(tmp_path / name)
    assert [p.name for p in tmp_path.iterdir()] == [name]  # numpy would have added ".npz"
    np.testing.assert_array_equal(CostMap.load(tmp_path / name).cost, cost_map.cost)
    occupancy = to_occupancy_grid(cost_map).save(tmp_path / f"occ-{name}")
    assert occupancy == tmp_path / f"occ-{name}" and occupancy.is_file()


def test_a_folder_is_refused_as_a_file_name(tmp_path, cost_map):
    with pytest.raises(InputError, match="is a folder"):
        cost_map.save(tmp_path)
    with pytest.raises(InputError, match="is a folder"):
        atomic.check_writable(tmp_path)
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="is a file, not a folder"):
        atomic.check_writable(tmp_path / "file" / "out.npz")


def test_points_round_trip_through_the_atomic_writer(tmp_path):
    for suffix in (".las", ".ply", ".xyz", ".npy", ".npz"):
        write_points(tmp_path / f"c{suffix}", POINTS)
        np.testing.assert_allclose(read_points(tmp_path / f"c{suffix}").points, POINTS, atol=1e-4)
