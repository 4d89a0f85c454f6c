import subprocess
import sys

import numpy as np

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
    assert "passable" in out.out and "impassable" in out.out and "unknown" in out.out
    assert "dropped (NaN/inf) 5" in out.out
    assert "dropped 5" in out.err  # the warning
    cost_map = CostMap.load(tmp_path / "map.npz")
    assert cost_map.grid.shape == (40, 40)
    assert (tmp_path / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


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
        assert sub_parser.format_help().startswith("usage: terrain-rl " + name)


def test_sparse_clouds_get_a_grid_size_hint(tmp_path, capsys):
    rng = np.random.default_rng(0)
    write_points(tmp_path / "sparse.npy", rng.uniform([0, 0, 0], [5, 5, 0.01], (2000, 3)))
    assert main(["costmap", str(tmp_path / "sparse.npy"), "-o", str(tmp_path / "m.npz")]) == 0
    out = capsys.readouterr().out
    assert "0.2 points per cell" in out and "--cells 10" in out
    assert main(["costmap", str(tmp_path / "sparse.npy"), "-o", str(tmp_path / "m.npz"), "--cells", "10"]) == 0
    assert "hint" not in capsys.readouterr().out
