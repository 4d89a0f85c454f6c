import json

import numpy as np
import pytest
import yaml
from PIL import Image

from terrain_rl import CostMap, RangeImage
from terrain_rl.classes import TerrainClass
from terrain_rl.cli import main
from terrain_rl.rover import K10

#: class_map_figure's colours of smooth, rough and rock (the classes the office floor, cloth and obstacles get)
CLASS_RGB = {TerrainClass.SMOOTH: (200, 230, 160), TerrainClass.ROUGH: (224, 192, 104),
             TerrainClass.ROCK: (139, 90, 43)}


def test_demo_runs_the_whole_pipeline(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--lines", "40"]) == 0
    printed = capsys.readouterr().out
    assert "emulated scan through the drivers (80 × 361)" in printed
    image = RangeImage.load(out / "scan.npz")
    assert image.shape == (80, 361) and image.labels is not None
    assert np.all(np.diff(image.tilt_angles) >= 0)  # two interlaced passes merged in tilt order
    cost_map = CostMap.load(out / "costmap.npz")
    grid, passable = cost_map.grid, cost_map.passable

    def at(layer, x, y, g=grid):
        r, c, inside = g.world_to_cell(x, y)
        assert inside
        return layer[int(r), int(c)]

    # The office scene (sim.presets._office): floor ahead of the rover, the person's legs at (2.6, −1.2 ± 0.1) m,
    # the front wall at x = 4 m right of the doorway.
    for (x, y), expected in (((1.5, 0.0), 1), ((1.0, -1.0), 1), ((2.6, -1.1), 0), ((2.6, -1.3), 0),
                             ((4.0, -1.0), 0)):
        assert at(passable, x, y) == expected, (x, y)
    classes = CostMap.load(out / "classes.npz")
    assert {"p_smooth", "p_rock", "class"} <= set(classes.layers)
    assert np.isin(np.unique(classes["class"][np.isfinite(classes["class"])]), np.arange(8)).all()
    assert (classes["class"] == 0).sum() > (classes["class"] == 2).sum() > 0  # mostly floor, some obstacles
    assert at(classes["class"], 1.5, 0.0, classes.grid) == TerrainClass.SMOOTH
    assert at(classes["class"], 2.6, -1.1, classes.grid) == TerrainClass.ROCK

    # The plan: from the start (0.6, 0) to the door (3.5, 0.4), within a cell of each; a polyline of the length
    # it reports, no shorter than the straight line, cost ≥ length (1 + w · cost per metre); every point clear
    # of every lethal cell by more than the K10's inscribed radius (the planner's inflation).
    plan = json.loads((out / "plan.json").read_text())
    assert plan["success"], plan["message"]
    path = np.asarray(plan["path"])
    assert np.hypot(*(path[0] - (0.6, 0.0))) <= 0.1 / 2**0.5 + 1e-9
    assert np.hypot(*(path[-1] - (3.5, 0.4))) <= 0.1 / 2**0.5 + 1e-9
    assert plan["length"] == pytest.approx(np.hypot(*np.diff(path, axis=0).T).sum(), rel=1e-12)
    assert np.hypot(2.9, 0.4) <= plan["length"] <= plan["cost"]
    lx, ly = grid.cell_to_world(*np.nonzero(passable == 0))
    clearance = np.hypot(path[:, :1] - lx, path[:, 1:] - ly).min(axis=1)
    assert clearance.min() > K10.inscribed_radius

    # The Nav2 export, read back by map_server's rules: the YAML's fields, and the trinary image with its top row
    # the map's last: lethal 0, unknown 205, free 254 (every passable cell here costs < 0.1, under free_thresh).
    doc = yaml.safe_load((out / "nav2" / "map.yaml").read_text())
    assert doc["image"] == "map.pgm" and doc["mode"] == "trinary" and doc["negate"] == 0
    assert doc["resolution"] == 0.1 and doc["origin"] == [grid.origin[0], grid.origin[1], 0.0]
    assert (doc["occupied_thresh"], doc["free_thresh"]) == (0.65, 0.196)  # map_server's defaults
    pgm = np.asarray(Image.open(out / "nav2" / doc["image"]))
    assert np.nanmax(cost_map.cost[passable == 1]) < 0.1
    np.testing.assert_array_equal(pgm[::-1], np.where(passable == 0, 0, np.where(np.isnan(passable), 205, 254)))

    # The figures: the four panels at 12 × 10 in, 110 dpi; the class map's colours in the share of the cells of
    # each class (equal cells; legend patches and antialiased edges move a share by a percent or two)
    assert Image.open(out / "costmap_panels.png").size == (1320, 1100)
    rgb = np.asarray(Image.open(out / "classes.png").convert("RGB"))
    pixels = {k: np.all(rgb == v, axis=-1).sum() for k, v in CLASS_RGB.items()}
    cells = {k: (classes["class"] == k).sum() for k in CLASS_RGB}
    for k in CLASS_RGB:
        assert abs(pixels[k] / sum(pixels.values()) - cells[k] / sum(cells.values())) < 0.03, k
    for name in ("classes.png", "plan.png"):
        width, height = Image.open(out / name).size  # bbox "tight" crops the 7 × 6 or 6 × 6 in figure
        assert 300 < width <= 840 and 300 < height <= 720, name

    # A second run into the same folder replaces the demo's own scratch record rather than refusing it.
    assert main(["demo", "--out", str(out), "--lines", "40"]) == 0
    assert RangeImage.load(out / "scan.npz").shape == (80, 361)


def test_demo_names_an_output_folder_it_cannot_create(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert main(["demo", "--out", str(blocker / "demo"), "--lines", "40"]) == 2
    err = capsys.readouterr().err
    assert "cannot create the output folder" in err and str(blocker / "demo") in err and "Traceback" not in err


@pytest.mark.parametrize("preset", ["lunar", "field"])
def test_on_open_ground_the_demo_plans_to_the_nearest_cell_it_reaches_ahead(tmp_path, capsys, preset):
    """The office's door is no goal on open ground: the default there is 3.5 m ahead, reached as near as it can."""
    from terrain_rl.commands.demo import OPEN_GROUND_GOAL, OPEN_GROUND_TOLERANCE_M

    out = tmp_path / preset
    assert main(["demo", "--out", str(out), "--lines", "60", "--preset", preset]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["success"], plan["message"]
    end = np.asarray(plan["path"][-1])
    assert np.hypot(*(end - OPEN_GROUND_GOAL)) <= OPEN_GROUND_TOLERANCE_M
    assert "ended" in capsys.readouterr().out
    # a goal given is the goal: the plan ends at its cell or fails, as before
    assert main(["demo", "--out", str(out), "--lines", "60", "--preset", preset, "--goal", "0,0"]) == 0
    assert "plan        failed" in capsys.readouterr().out


def test_the_demos_sparse_scan_hint_names_the_flag_the_demo_has(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "d"), "--lines", "2"]) == 0
    hint = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("hint"))
    assert "--resolution" in hint and "--cells" not in hint
    resolution = float(hint.rsplit("--resolution", 1)[1])
    assert 0.1 < resolution < 5.0  # coarser than the demo's 0.1 m cells, the map's side still in several cells
