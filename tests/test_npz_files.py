"""Every terrain_rl .npz format is described for the errors that name a file handed over in place of another."""

import ast
from pathlib import Path

import numpy as np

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
