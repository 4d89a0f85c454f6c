import json

import numpy as np

from terrain_rl import CostMap, RangeImage
from terrain_rl.cli import main


def test_demo_runs_the_whole_pipeline(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--lines", "40"]) == 0
    printed = capsys.readouterr().out
    assert "emulated scan through the drivers (80 × 361)" in printed
    image = RangeImage.load(out / "scan.npz")
    assert image.shape == (80, 361) and image.labels is not None
    assert np.all(np.diff(image.tilt_angles) >= 0)  # two interlaced passes merged in tilt order
    cost_map = CostMap.load(out / "costmap.npz")
    assert cost_map.summary()["impassable"] > 0 and cost_map.summary()["passable"] > 0
    classes = CostMap.load(out / "classes.npz")
    assert {"p_smooth", "p_rock", "class"} <= set(classes.layers)
    assert np.isin(np.unique(classes["class"][np.isfinite(classes["class"])]), np.arange(8)).all()
    assert (classes["class"] == 0).sum() > (classes["class"] == 2).sum() > 0  # mostly floor, some obstacles
    plan = json.loads((out / "plan.json").read_text())
    assert plan["success"], plan["message"]
    assert plan["path"][0][0] < 1.0 and plan["path"][-1][0] > 3.0
    for name in ("costmap_panels.png", "classes.png", "plan.png", "nav2/map.yaml"):
        assert (out / name).stat().st_size > 0
