"""The costmap command's grid: outliers do not set the extent, filters by class and range, --bounds, grids too
large to build refused before allocation, and honest hints and timings."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_rl.cli import main
from terrain_rl.costmap import CostMap
from terrain_rl.decision import build_costmap
from terrain_rl.errors import InputError
from terrain_rl.grid import GridSpec
from terrain_rl.io import write_points
from terrain_rl.mapping import TerrainMap

RNG = np.random.default_rng(7)
GROUND = np.column_stack([RNG.uniform(0, 10, 5000), RNG.uniform(0, 10, 5000), RNG.normal(0, 0.01, 5000)])


def _summary(out: str) -> dict:
    return {line[:12].strip(): line[12:] for line in out.splitlines() if line[:12].strip()}


def test_a_few_outliers_do_not_stretch_the_grid(tmp_path, capsys):
    cloud = np.vstack([GROUND, [[700.0, 5.0, 0.0], [5.0, -300.0, 0.0]]])  # 2 of 5002 points far away
    write_points(tmp_path / "c.npy", cloud)
    assert main(["costmap", str(tmp_path / "c.npy"), "-o", str(tmp_path / "m.npz"), "--cells", "50"]) == 0
    lines = _summary(capsys.readouterr().out)
    grid = CostMap.load(tmp_path / "m.npz").grid
    assert grid.resolution * 50 < 12  # the 10 m of ground (+ 10 % slack), not the 1000 m the outliers span
    assert "2 outlying points (0.04%) lie outside the grid" in lines["extent"]
    assert main(["costmap", str(tmp_path / "c.npy"), "-o", str(tmp_path / "full.npz"), "--cells", "50",
                 "--full-extent"]) == 0
    assert CostMap.load(tmp_path / "full.npz").grid.resolution * 50 > 690  # x spans 0 … 700 m
    assert "extent" not in _summary(capsys.readouterr().out)


def test_trim_takes_the_quantiles_and_counts_the_rest_outside():
    cloud = np.vstack([GROUND, [[700.0, 5.0, 0.0]]])
    grid = GridSpec.covering(cloud, resolution=0.5, trim=0.001)
    x0, x1, y0, y1 = grid.extent
    assert x1 < 11.6 and x0 > -1 and y0 > -1 and y1 < 11.6  # 10 m, + 10 % slack toward the outlier, + a cell
    assert build_costmap(cloud, grid=grid).metadata["points_outside"] >= 1
    with pytest.raises(InputError, match="trim"):
        GridSpec.covering(cloud, resolution=0.5, trim=0.6)


def test_classes_and_max_range_filter_the_points(tmp_path, capsys):
    classes = np.where(np.arange(len(GROUND)) % 4 == 0, 5, 2).astype(np.uint8)  # a quarter "high vegetation"
    write_points(tmp_path / "c.las", GROUND, {"classification": classes})
    assert main(["costmap", str(tmp_path / "c.las"), "-o", str(tmp_path / "m.npz"), "--classes", "2"]) == 0
    lines = _summary(capsys.readouterr().out)
    assert lines["filtered"] == f"{int((classes == 5).sum())} not of classes 2"
    assert CostMap.load(tmp_path / "m.npz").metadata["points_used"] <= int((classes == 2).sum())
    assert main(["costmap", str(tmp_path / "c.las"), "-o", str(tmp_path / "r.npz"), "--max-range", "5"]) == 0
    far = int((np.linalg.norm(GROUND, axis=1) > 5).sum())
    assert _summary(capsys.readouterr().out)["filtered"] == f"{far} beyond 5 m"
    write_points(tmp_path / "plain.npy", GROUND)
    assert main(["costmap", str(tmp_path / "plain.npy"), "-o", str(tmp_path / "x.npz"), "--classes", "2"]) == 2
    assert "no per-point classes" in capsys.readouterr().err
    assert main(["costmap", str(tmp_path / "c.las"), "-o", str(tmp_path / "x.npz"), "--classes", "two"]) == 2
    # classes the file does not hold: the error lists those it does
    assert main(["costmap", str(tmp_path / "c.las"), "-o", str(tmp_path / "x.npz"), "--classes", "6,9"]) == 2
    assert capsys.readouterr().err.strip().endswith("not of classes 6,9; the file's classes are 2,5)")
    assert main(["costmap", str(tmp_path / "c.las"), "-o", str(tmp_path / "x.npz"), "--max-range", "0.001"]) == 2
    assert "no point" in capsys.readouterr().err.splitlines()[-1]
    assert not (tmp_path / "x.npz").exists()


def test_bounds_set_the_window(tmp_path):
    write_points(tmp_path / "c.npy", GROUND)
    assert main(["costmap", str(tmp_path / "c.npy"), "-o", str(tmp_path / "m.npz"), "--bounds", "2,3,6,5",
                 "--resolution", "0.5"]) == 0
    grid = CostMap.load(tmp_path / "m.npz").grid
    assert grid.origin == (2.0, 3.0) and grid.shape == (4, 8)


@pytest.mark.parametrize("argv", [
    ["costmap", "{cloud}", "-o", "{out}", "--cells", "100000"],
    ["costmap", "{cloud}", "-o", "{out}", "--resolution", "0.0005"],
    ["costmap", "{cloud}", "-o", "{out}", "--bounds", "0,0,1000,1000", "--resolution", "0.01"],
    ["map", "{cloud}", "--pose", "0,0,0,0", "-o", "{out}", "--resolution", "0.001"],
])
def test_a_grid_too_large_to_build_is_refused_before_allocating(tmp_path, capsys, argv):
    write_points(tmp_path / "c.npy", GROUND)
    argv = [a.format(cloud=tmp_path / "c.npy", out=tmp_path / "m.npz") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "above the limit of 10 M" in err[0] and "--max-cells" in err[0] and "GiB" in err[0]
    assert not (tmp_path / "m.npz").exists()


def test_the_cell_limit_guards_the_library_too():
    with pytest.raises(InputError, match="100 × 100 cost map is 0.01 M cells"):
        build_costmap(GROUND, cells=100, max_cells=5000)
    with pytest.raises(InputError, match="world map"):
        TerrainMap(GridSpec((0, 0), 0.01, (5000, 5000)))
    assert build_costmap(GROUND, cells=100, max_cells=None).grid.shape == (100, 100)


def test_no_hint_to_use_the_cell_count_already_in_use(tmp_path, capsys):
    write_points(tmp_path / "few.npy", GROUND[:30])
    assert main(["costmap", str(tmp_path / "few.npy"), "-o", str(tmp_path / "m.npz"), "--cells", "1"]) == 0
    hint = _summary(capsys.readouterr().out).get("hint", "")
    assert "--cells 1" not in hint
    assert main(["costmap", str(tmp_path / "few.npy"), "-o", str(tmp_path / "m.npz"), "--cells", "40"]) == 0
    lines = _summary(capsys.readouterr().out)
    assert "try --cells 1" in lines["hint"]
    assert "(warm)" in lines["time"] and "compiling and loading the kernels first" in lines["time"]


def test_format_reads_a_file_under_another_name(tmp_path, capsys):
    (tmp_path / "scan.dat").write_text("\n".join(f"{x:.3f} {y:.3f} 0.0" for x, y in GROUND[:500, :2]))
    assert main(["costmap", str(tmp_path / "scan.dat"), "-o", str(tmp_path / "m.npz")]) == 2
    assert "--format xyz" in capsys.readouterr().err
    assert main(["costmap", str(tmp_path / "scan.dat"), "-o", str(tmp_path / "m.npz"), "--format", "xyz",
                 "--cells", "10"]) == 0
    assert CostMap.load(tmp_path / "m.npz").metadata["points_used"] == 500


def test_an_unknown_option_shows_the_subcommands_usage(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["costmap", "x.npz", "--bogus"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2
    assert err.startswith("usage: terrain-rl costmap") and "unrecognized arguments: --bogus" in err
