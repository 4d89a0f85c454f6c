"""The evaluation: label mappings, the LAS benchmark on real files, the synthetic benchmark, the command."""

import json

import numpy as np
import pytest

from terrain_rl.classify import LabelMapping
from terrain_rl.classify import evaluate as E
from terrain_rl.cli import main
from terrain_rl.errors import FileFormatError, InputError


def test_label_mapping_files(tmp_path):
    (tmp_path / "m.json").write_text(json.dumps({"2": "ground", "5": "vegetation"}))
    (tmp_path / "m.yaml").write_text("2: ground\n5: vegetation\n")
    for name in ("m.json", "m.yaml"):
        mapping = LabelMapping.load(tmp_path / name)
        names, mapped = mapping.apply(np.array([2, 5, 7, 2]))
        assert names.tolist() == ["ground", "vegetation", "", "ground"]
        assert mapped.tolist() == [True, True, False, True]
    (tmp_path / "bad.json").write_text(json.dumps({"two": "ground"}))
    with pytest.raises(FileFormatError, match="integer class codes"):
        LabelMapping.load(tmp_path / "bad.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(FileFormatError, match="not a valid label mapping"):
        LabelMapping.load(tmp_path / "broken.json")


def test_a_mapping_that_names_no_class_present_is_an_error(data_dir):
    mapping = LabelMapping({6: "building"})
    with pytest.raises(InputError, match=r"names the classes \[6\].*has only the classes \[1, 2\]"):
        E.read_labelled(data_dir / "laspy-simple.las", mapping)


def test_las_evaluation_on_real_files(data_dir):
    # The two shared files with ground: train on the Warsaw sample, test on laspy's simple file.
    result = E.evaluate_las(data_dir / "pdal-warsaw-small.las", data_dir / "laspy-simple.las")
    classes = result["classes"]
    confusion = np.array(classes["confusion"])
    assert confusion.sum() == result["test_points"] == 276  # laspy-simple's ground points
    assert result["accuracy"] == pytest.approx(np.trace(confusion) / confusion.sum())
    assert result["train_points"] == 1381 + 257 + 27 + 902
    # laspy-simple is too sparse for 1 m neighbourhoods: its points have no features and are predicted unknown.
    assert result["test_points_without_features"] == int(confusion[:, -1].sum())


def test_las_features_are_finite_and_offset_free(data_dir):
    from terrain_rl.io import read_points

    cloud = read_points(data_dir / "pdal-warsaw-small.las")
    assert np.abs(cloud.points).max() > 1e5  # projected coordinates
    table = E.las_features(cloud.points)
    shifted = E.las_features(cloud.points - cloud.points.min(axis=0))
    assert np.isfinite(table.values).mean() > 0.95
    np.testing.assert_allclose(table.values, shifted.values, rtol=1e-7, atol=1e-9)


def test_training_and_test_seeds_are_disjoint():
    assert not set(E.TRAIN_SEEDS) & set(E.TEST_SEEDS)
    with pytest.raises(InputError, match="disjoint"):
        E.evaluate_synthetic(train_seeds=(1, 2), test_seeds=(2,), presets=("lunar",))


def test_synthetic_benchmark_compares_both_methods_on_the_same_cells(tmp_path):
    classifier = E.default_classifier().set_params(max_components=2, max_fit_samples=800)
    result = E.evaluate_synthetic(train_seeds=(11, 12), test_seeds=(21,), presets=("lunar",),
                                  classifier=classifier)
    gmm = result["methods"]["SaliencyGMMClassifier"]
    base = result["methods"]["ThresholdBaseline"]
    assert gmm["hazard"]["cells"] == base["hazard"]["cells"] == result["test_cells"] > 1000
    assert gmm["hazard"]["hazards"] == base["hazard"]["hazards"] > 0
    assert sum(gmm["classes"]["support"]) == sum(base["classes"]["support"]) == result["test_cells"]
    # The learned classifier separates terrain types the threshold rule cannot name at all.
    assert gmm["macro_f1"] > base["macro_f1"]
    written = E.write_report(result, [], tmp_path / "r.md", tmp_path / "fig")
    assert (tmp_path / "fig" / "confusion_synthetic_gmm.png").stat().st_size > 1000
    text = (tmp_path / "r.md").read_text()
    assert "| smooth |" in text and "ThresholdBaseline (paper)" in text
    assert json.loads((tmp_path / "r.json").read_text())["synthetic"]["test_cells"] == result["test_cells"]
    assert len(written) == 4


def test_evaluate_command_errors_are_one_line(capsys):
    assert main(["evaluate", "--no-synthetic"]) == 2
    assert "nothing to evaluate" in capsys.readouterr().err
    assert main(["evaluate", "--no-synthetic", "--las", "missing.las", "other.las"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_evaluate_command_on_las_files(tmp_path, data_dir, capsys):
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps({"2": "ground", "3": "vegetation", "4": "vegetation", "5": "vegetation"}))
    code = main(["evaluate", "--no-synthetic", "--las", str(data_dir / "pdal-warsaw-small.las"),
                 str(data_dir / "laspy-simple.las"), "--mapping", str(mapping), "-o", str(tmp_path / "t.md")])
    assert code == 0
    assert "overall accuracy" in capsys.readouterr().out
    report = json.loads((tmp_path / "t.json").read_text())
    assert report["las"][0]["class_names"] == ["ground", "vegetation"]
