"""`terrain-rl evaluate --train FILES --test FILES --labels MAPPING`: any labelled files, split by file."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from terrain_rl.cli import main
from terrain_rl.io import read_points, write_points

DATA = Path(__file__).parent / "data" / "oakland"
AI = str(DATA / "oakland_part2_ai_crop.xyz_label_conf")
AJ = str(DATA / "oakland_part2_aj_crop.xyz_label_conf")
LINEAR = [1002, 1100, 1101, 1102, 1105]
SCATTER = [1004, 1300, 1301, 1304, 1306]


def test_evaluate_on_labelled_files_reports_per_class_figures_and_the_confusion(tmp_path, capsys):
    rc = main(["evaluate", "--train", AI, "--test", AJ, "--labels", "oakland-3class", "--scales", "0.5,1,2",
               "--json", str(tmp_path / "e.json"), "--figure", str(tmp_path / "cm.png")])
    assert rc == 0
    result = json.loads((tmp_path / "e.json").read_text())
    metrics = result["classes"]
    # the truth counted by hand from the test file: the rows of the confusion matrix are its classes' points
    codes = read_points(AJ).fields["classification"]
    surface = (np.isin(codes, range(1200, 1208)) | np.isin(codes, range(1400, 1413))).sum()
    by_hand = {"linear": np.isin(codes, LINEAR).sum(), "scatter": np.isin(codes, SCATTER).sum(), "surface": surface}
    rows = dict(zip(metrics["labels"], (sum(r) for r in metrics["confusion"]), strict=True))
    assert {k: rows[k] for k in by_hand} == by_hand and rows["unknown"] == 0
    assert result["test_points"] == sum(by_hand.values()) and result["train"] == [Path(AI).name]
    confusion = np.array(metrics["confusion"])
    assert result["accuracy"] == pytest.approx(np.trace(confusion) / confusion.sum(), abs=1e-12)
    out = capsys.readouterr().out
    assert "| scatter |" in out and f"macro-F1 {result['macro_f1']:.3f}" in out
    assert Image.open(tmp_path / "cm.png").size[0] > 200


def test_the_multiscale_features_take_radii_and_nearest_neighbour_counts(tmp_path):
    rc = main(["evaluate", "--train", AI, "--test", AJ, "--labels", "oakland-3class", "--model", "boosted",
               "--features", "multiscale", "--scales", "0.5,1", "--k", "12", "--json", str(tmp_path / "e.json")])
    assert rc == 0
    result = json.loads((tmp_path / "e.json").read_text())
    assert result["features"] == "multiscale" and result["scales"] == [0.5, 1.0] and result["k"] == [12]
    assert result["classifier"] == "BoostedTerrainClassifier"


def test_the_same_file_to_train_and_test_on_is_refused(tmp_path):
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "evaluate", "--train", AI, "--test", AI,
                             "--labels", "oakland-3class"], capture_output=True, text=True)
    assert result.returncode == 2 and "both a training and a test file" in result.stderr
    assert "Traceback" not in result.stderr


def test_a_mapping_class_without_training_points_is_refused_before_any_fit(tmp_path):
    cloud = read_points(AI)
    keep = ~np.isin(cloud.fields["classification"], LINEAR)
    write_points(tmp_path / "no_wires.xyz_label_conf", cloud.points[keep],
                 {k: v[keep] for k, v in cloud.fields.items()})
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "evaluate", "--train",
                             str(tmp_path / "no_wires.xyz_label_conf"), "--test", AJ, "--labels", "oakland-3class",
                             "--json", str(tmp_path / "e.json")], capture_output=True, text=True)
    assert result.returncode == 2 and "linear have no points" in result.stderr
    assert not (tmp_path / "e.json").exists()


@pytest.mark.parametrize("extra, message", [
    (["--scales", "0.5,-1"], "positive radii"),
    (["--scales", "half"], "radii in metres"),
    (["--features", "multiscale", "--k", "10,x"], "whole neighbour counts"),
    (["--features", "multiscale", "--k", "1,10"], "at least 2"),
    (["--features", "las", "--k", "10"], "no nearest-neighbour scales"),
    (["--labels", "oakland-9class"], "oakland-3class"),
    (["--json", f"{AI}/e.json"], "is a file, not a folder"),
    (["--json", "e.txt"], "written as .json"),
    (["--figure", "cm.xyz"], "written as .png"),
])
def test_bad_evaluation_arguments_get_one_line(extra, message):
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "evaluate", "--train", AI, "--test", AJ,
                             "--labels", "oakland-3class", *extra], capture_output=True, text=True)
    assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr
