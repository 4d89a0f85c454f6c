"""`terrain-rl classify INPUT -o labels.npz --model MODEL`: a cloud labelled by a point model."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from terrain_rl.classify import BoostedTerrainClassifier, LabelMapping
from terrain_rl.classify.datasets import saliency_features
from terrain_rl.cli import main
from terrain_rl.io import read_points

DATA = Path(__file__).parent / "data" / "oakland"
AI = DATA / "oakland_part2_ai_crop.xyz_label_conf"
AJ = DATA / "oakland_part2_aj_crop.xyz_label_conf"


def _model(tmp_path):
    cloud = read_points(AI)
    names, mapped = LabelMapping.named("oakland-3class").apply(cloud.fields["classification"])
    table = saliency_features(cloud.points, (0.5, 1.0, 2.0))
    model = BoostedTerrainClassifier(max_iter=20, class_weight="balanced", random_state=0)
    model.fit(table.select(mapped), names[mapped].astype(str))
    model.save(tmp_path / "model.npz")
    return model, tmp_path / "model.npz"


def test_classify_labels_every_point_with_the_models_own_features(tmp_path, capsys):
    model, path = _model(tmp_path)
    rc = main(["classify", str(AJ), "-o", str(tmp_path / "labels.npz"), "--model", str(path), "--no-progress"])
    assert rc == 0
    with np.load(tmp_path / "labels.npz", allow_pickle=False) as out:
        points, labels, proba, classes = out["points"], out["label"], out["probability"], out["classes"]
    cloud = read_points(AJ)
    np.testing.assert_array_equal(points, cloud.points)
    assert list(classes) == ["linear", "scatter", "surface"] and proba.shape == (len(cloud), 3)
    # the same model on the same features, asked directly
    expected = model.predict_proba(saliency_features(cloud.points, (0.5, 1.0, 2.0)))
    np.testing.assert_allclose(proba, expected, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(labels, classes[np.argmax(expected, axis=1)])
    assert f"{len(cloud)} points labelled" in capsys.readouterr().out


def test_classify_refuses_a_cell_model_and_a_bad_output_name(tmp_path):
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "classify", str(AJ), "-o",
                             str(tmp_path / "labels.npz"), "--model", "saliency_cells"], capture_output=True, text=True)
    assert result.returncode == 2 and "not a point model" in result.stderr
    _, path = _model(tmp_path)
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "classify", str(AJ), "-o",
                             str(tmp_path / "labels.txt"), "--model", str(path)], capture_output=True, text=True)
    assert result.returncode == 2 and ".npz" in result.stderr and not (tmp_path / "labels.txt").exists()
    result = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "classify", str(AJ), "-o",
                             str(tmp_path / "l.npz"), "--model", "no-such-model"], capture_output=True, text=True)
    assert result.returncode == 2 and "saliency_cells" in result.stderr


def test_the_shipped_oakland_models_load_by_name_and_label_a_cloud(tmp_path):
    from terrain_rl.classify import load_model

    scales = {"0.5", "1", "2", "k10", "k25", "k50"}  # the multiscale features' radii and neighbour counts
    for name, classes in (("oakland-3class", ["linear", "scatter", "surface"]),
                          ("oakland-5class", ["facade", "ground", "pole_trunk", "vegetation", "wire"])):
        model = load_model(name)
        assert isinstance(model, BoostedTerrainClassifier) and list(model.classes_) == classes
        assert {n.split("@")[1] for n in model.feature_set_ if "@" in n} == scales
    rc = main(["classify", str(AJ), "-o", str(tmp_path / "l.npz"), "--model", "oakland-3class", "--no-progress"])
    assert rc == 0
    with np.load(tmp_path / "l.npz", allow_pickle=False) as out:
        labels = out["label"]
    truth, mapped = LabelMapping.named("oakland-3class").apply(read_points(AJ).fields["classification"])
    # this crop is part of the training files, so this checks the model is the trained one, not how good it is
    assert np.mean(labels[mapped] == truth[mapped].astype(str)) > 0.9


def test_classify_labels_a_range_images_points_in_the_base_frame(tmp_path, capsys):
    from terrain_rl.rangeimage import ScanPlan, to_points
    from terrain_rl.sim.lidar import SimulatedLidar
    from terrain_rl.sim.presets import generate_terrain

    image = SimulatedLidar(generate_terrain(2, preset="field"), seed=2).scan(
        ScanPlan(lines=12, tilt_start_deg=-50, tilt_end_deg=-10))
    image.save(tmp_path / "scan.npz")
    model, path = _model(tmp_path)
    tiles = tmp_path / "tiles"
    for argv in (["classify", str(tmp_path / "scan.npz"), "-o", str(tmp_path / "labels.npz")],
                 ["classify", str(tmp_path / "scan.npz"), str(AJ), "-o", str(tiles)]):  # one labels file a tile
        assert main([*argv, "--model", str(path), "--no-progress"]) == 0
    expected = to_points(image)
    for labels_file in (tmp_path / "labels.npz", tiles / "scan.labels.npz"):
        with np.load(labels_file, allow_pickle=False) as out:
            np.testing.assert_array_equal(out["points"], expected)
            np.testing.assert_allclose(out["probability"],
                                       model.predict_proba(saliency_features(expected, (0.5, 1.0, 2.0))),
                                       rtol=0, atol=1e-6)
