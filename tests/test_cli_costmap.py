import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from terrain_rl import CostMap
from terrain_rl.cli import main
from terrain_rl.io import write_points
from terrain_rl.scenes import office_points


def test_costmap_command_writes_map_figure_and_summary(tmp_path, capsys):
    points = office_points(seed=2, n_floor=20000)
    points[:5, 0] = np.nan
    write_points(tmp_path / "scene.npy", points)
    rc = main(["costmap", str(tmp_path / "scene.npy"), "-o", str(tmp_path / "map.npz"), "--cells", "40",
               "--figure", str(tmp_path / "map.png")])
    out = capsys.readouterr()
    assert rc == 0
    assert "dropped 5" in out.err  # the warning
    cost_map = CostMap.load(tmp_path / "map.npz")
    assert cost_map.grid.shape == (40, 40)
    # the printed summary is the saved map's: its cells counted from the passable layer (1600 in all), and
    # every point but the 5 NaN binned (the grid covers the cloud)
    passable = cost_map.passable
    counts = (int((passable == 1).sum()), int((passable == 0).sum()), int(np.isnan(passable).sum()))
    assert sum(counts) == 1600 and min(counts[:2]) > 0
    assert "cells       passable {}, impassable {}, unknown {}".format(*counts) in out.out
    assert f"points      used {len(points) - 5}, dropped (NaN/inf) 5, outside grid 0" in out.out
    assert cost_map.metadata["points_used"] == len(points) - 5
    assert Image.open(tmp_path / "map.png").size == (1320, 1100)  # the paper's four panels, 12 × 10 in at 110 dpi


def test_errors_are_one_line_without_traceback(tmp_path):
    (tmp_path / "bad.las").write_bytes(b"garbage")
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "costmap", str(tmp_path / "bad.las")],
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and "bad.las" in result.stderr
    assert result.stdout == ""


def test_every_command_has_help():
    from terrain_rl.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"costmap", "demo"} <= set(sub.choices)
    for name, sub_parser in sub.choices.items():
        text = sub_parser.format_help()
        assert text.startswith("usage: terrain-rl " + name)
        # argparse %-formats an argument's help but prints a description as written: "%%" there shows doubled
        assert "%%" not in text, f"{name}'s help shows a doubled %"


def test_sparse_clouds_get_a_grid_size_hint(tmp_path, capsys):
    rng = np.random.default_rng(0)
    write_points(tmp_path / "sparse.npy", rng.uniform([0, 0, 0], [5, 5, 0.01], (2000, 3)))
    assert main(["costmap", str(tmp_path / "sparse.npy"), "-o", str(tmp_path / "m.npz")]) == 0
    out = capsys.readouterr().out
    assert "0.2 points per cell" in out and "--cells 10" in out
    assert main(["costmap", str(tmp_path / "sparse.npy"), "-o", str(tmp_path / "m.npz"), "--cells", "10"]) == 0
    assert "hint" not in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["simulate", "-o", "s.npz"], ["demo"], ["scan", "--emulate", "-o", "s.npz"],
                                  ["serve"]])
def test_a_negative_seed_is_refused_by_the_command_line_not_by_numpy(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        main([*argv, "--seed", "-1"])
    assert stop.value.code == 2
    assert "argument --seed: a seed is a whole number ≥ 0, got -1" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
