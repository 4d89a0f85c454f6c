"""Every terrain_rl .npz format is described for the errors that name a file handed over in place of another."""

import ast
import pickle
from pathlib import Path

import numpy as np
import pytest

from terrain_rl._npz import TERRAIN_RL_FILES, describe_npz

PACKAGE = Path(__file__).resolve().parents[1] / "terrain_rl"


def format_constants():
    """Every ``*_FORMAT = "terrain_rl.…"`` constant in the package's source, by module."""
    found = {}
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant) \
                    and isinstance(node.value.value, str) and node.value.value.startswith("terrain_rl."):
                for target in node.targets:
                    if isinstance(target, ast.Name) and target.id.endswith("_FORMAT"):
                        found[node.value.value] = f"{path.relative_to(PACKAGE)}:{target.id}"
    return found


def test_every_format_a_writer_tags_its_files_with_is_described_and_nothing_else():
    constants = format_constants()
    assert len(constants) >= 8  # cost map, range image, policy, two exports, three classifiers
    assert set(constants) == set(TERRAIN_RL_FILES), constants


def test_a_real_file_of_each_kind_is_described_as_what_it_is(tmp_path):
    from terrain_rl.decision import build_costmap
    from terrain_rl.rangeimage import ScanPlan
    from terrain_rl.sim.lidar import SimulatedLidar
    from terrain_rl.sim.presets import generate_terrain

    SimulatedLidar(generate_terrain(3, preset="lunar"), seed=3).scan(
        ScanPlan(lines=4, tilt_start_deg=-40, tilt_end_deg=-10)).save(tmp_path / "scan.npz")
    rng = np.random.default_rng(3)
    points = np.column_stack([rng.uniform(0, 4, 400), rng.uniform(0, 4, 400), rng.normal(0, 0.02, 400)])
    build_costmap(points, cells=8).save(tmp_path / "map.npz")
    np.savez(tmp_path / "cloud.npz", points=points)
    for name, says in (("map.npz", "a terrain_rl cost map"), ("scan.npz", "a terrain_rl range image"),
                       ("cloud.npz", "a point cloud")):
        with np.load(tmp_path / name) as data:
            assert describe_npz(data).startswith(says), name


def _readers():
    from terrain_rl.classify import load_model
    from terrain_rl.classify.boosted import BoostedTerrainClassifier
    from terrain_rl.classify.contextual import ContextualPointClassifier
    from terrain_rl.costmap import CostMap
    from terrain_rl.io import is_range_image, load_points
    from terrain_rl.planning.export import OccupancyGrid, load_costmap_2d
    from terrain_rl.rangeimage import RangeImage
    from terrain_rl.rl.policy import load_policy

    return {"cost map": CostMap.load, "range image": RangeImage.load, "point cloud": load_points,
            "classifier": load_model, "boosted classifier": BoostedTerrainClassifier.load,
            "contextual classifier": ContextualPointClassifier.load, "policy": load_policy,
            "OccupancyGrid": OccupancyGrid.load, "costmap_2d": load_costmap_2d, "range image test": is_range_image}


@pytest.mark.parametrize("content", ["python source", "pickle", "text"])
@pytest.mark.parametrize("reader", sorted(_readers()))
def test_a_file_that_is_no_numpy_archive_is_named_so_and_no_reader_advises_unpickling_it(tmp_path, reader, content):
    """numpy takes a file that begins as no archive for a pickle and suggests loading it unsafely."""
    from terrain_rl.errors import FileFormatError

    path = tmp_path / "model.npz"
    data = {"python source": b"import os\nos.system('echo hi')\n", "pickle": pickle.dumps({"weights": [1, 2]}),
            "text": b"0 0 0\n1 1 1\n"}[content]
    path.write_bytes(data)
    with pytest.raises(FileFormatError) as error:
        _readers()[reader](path)
    message = str(error.value)
    assert "not a NumPy .npz or .npy file" in message and str(path) in message, message
    assert "allow_pickle" not in message and "unsafe" not in message and "pickle.load" not in message, message


def test_a_learning_curve_of_no_numpy_archive_is_named_so(tmp_path):
    from terrain_rl.rl.report import learning_curve_figure

    (tmp_path / "evaluations.npz").write_bytes(b"#!/bin/sh\n")
    with pytest.raises(ValueError, match="not a NumPy .npz or .npy file"):
        learning_curve_figure(tmp_path, tmp_path / "curve.png")
