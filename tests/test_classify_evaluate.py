"""The evaluation: label mappings, the LAS benchmark on real files, the synthetic benchmark, the command."""

import json

import numpy as np
import pytest
from PIL import Image
from scipy.spatial import cKDTree
from sklearn.metrics import f1_score
from sklearn.naive_bayes import GaussianNB

from terrain_rl.classes import TerrainClass
from terrain_rl.classify import LabelMapping
from terrain_rl.classify import datasets as D
from terrain_rl.classify import evaluate as E
from terrain_rl.classify import metrics as M
from terrain_rl.classify import report as R
from terrain_rl.cli import main
from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.io import read_points


def test_metrics_by_hand():
    m = M.class_metrics([0, 0, 0, 1, 1, 2], [0, 0, 1, 1, 7, 2], [0, 1, 2, 7])
    # class 0: 2 of 3 found, none false; class 1: 1 of 2, one false; class 2: perfect; 7: predicted, never true
    assert m["precision"] == [1.0, 0.5, 1.0, 0.0] and m["recall"] == pytest.approx([2 / 3, 0.5, 1.0, 0.0])
    assert m["f1"] == pytest.approx([0.8, 0.5, 1.0, 0.0]) and m["support"] == [3, 2, 1, 0]
    assert m["macro_f1"] == pytest.approx((0.8 + 0.5 + 1.0) / 3)  # over the classes present
    assert m["accuracy"] == 4 / 6
    assert m["confusion"] == [[2, 1, 0, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 0]]
    # hazard against passable; an unknown (NaN) prediction counts as a hazard
    h = M.hazard_metrics([1, 1, 0, 0, 1, 0], [1, np.nan, 1, 0, 0, 0])
    assert (h["tp"], h["fp"], h["fn"], h["cells"], h["hazards"]) == (2, 1, 1, 6, 3)
    assert h["precision"] == h["recall"] == pytest.approx(2 / 3) and h["f1"] == pytest.approx(2 / 3)


class FixedPredictions:
    """A stand-in classifier: ``fit`` records what it was given, ``predict`` returns the labels it was made with."""

    def __init__(self, labels):
        self.labels = np.asarray(labels)

    def fit(self, X, y):
        self.fit_rows, self.fit_labels = len(X), np.asarray(y)
        self.fit_columns = list(getattr(X, "names", ()))
        return self

    def predict(self, X):
        assert len(X) == len(self.labels)
        return self.labels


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
        D.read_labelled(data_dir / "laspy-simple.las", mapping)


def test_las_evaluation_on_real_files(data_dir):
    # The two shared files with ground: train on the Warsaw sample, test on laspy's simple file.
    result = E.evaluate_las(data_dir / "pdal-warsaw-small.las", data_dir / "laspy-simple.las")
    assert result["test_points"] == 276  # laspy-simple's ground points
    assert result["train_points"] == 1381 + 257 + 27 + 902
    # laspy-simple is too sparse for the features: a brute-force count finds no point with the 5 neighbours a
    # covariance needs within even the largest radius, 4 m.
    cloud = read_points(data_dir / "laspy-simple.las")
    counts = cKDTree(cloud.points).query_ball_point(cloud.points, 4.0, return_length=True)
    ground = cloud.fields["classification"] == 2
    assert result["test_points_without_features"] == int(np.count_nonzero(counts[ground] < 5)) == 276
    # so every test point is predicted unknown: accuracy 0, the whole ground row in the unknown column
    labels = result["classes"]["labels"]
    confusion = np.array(result["classes"]["confusion"])
    assert result["accuracy"] == 0.0 and result["classes"]["recall"][labels.index("ground")] == 0.0
    assert confusion[labels.index("ground"), labels.index("unknown")] == confusion.sum() == 276


def test_las_metrics_of_known_predictions(data_dir):
    # 100 of the 276 ground points called ground, 76 vegetation, 100 unknown
    stub = FixedPredictions(["ground"] * 100 + ["vegetation"] * 76 + ["unknown"] * 100)
    result = E.evaluate_las(data_dir / "pdal-warsaw-small.las", data_dir / "laspy-simple.las", classifier=stub)
    # trained on the Warsaw points the ASPRS mapping names (laspy counts 1381 ground (2), 257 + 27 + 902 low,
    # medium and high vegetation (3, 4, 5), no building; the 433 of class 0 are left out)
    assert stub.fit_rows == 1381 + 257 + 27 + 902
    names, counts = np.unique(stub.fit_labels, return_counts=True)
    assert dict(zip(names.tolist(), counts.tolist(), strict=True)) == {"ground": 1381, "vegetation": 1186}
    c = result["classes"]
    labels = c["labels"]
    g, v, u = labels.index("ground"), labels.index("vegetation"), labels.index("unknown")
    assert result["accuracy"] == 100 / 276
    assert c["confusion"][g][g] == 100 and c["confusion"][g][v] == 76 and c["confusion"][g][u] == 100
    assert c["precision"][g] == 1.0 and c["recall"][g] == 100 / 276 and c["precision"][v] == 0.0
    assert c["f1"][g] == pytest.approx(2 * (100 / 276) / (1 + 100 / 276), rel=1e-12)
    assert c["macro_f1"] == c["f1"][g]  # ground is the only class present


def test_las_features_are_undefined_exactly_where_neighbours_are_few_and_offset_free(data_dir):
    cloud = read_points(data_dir / "pdal-warsaw-small.las")
    assert np.abs(cloud.points).max() > 1e5  # projected coordinates
    table = D.las_features(cloud.points)
    shifted = D.las_features(cloud.points - cloud.points.min(axis=0))
    # log scatter at 1, 2 and 4 m is NaN exactly for the points with fewer than 5 neighbours (themselves
    # included) within that radius, by a brute-force count; height above ground is always defined
    assert table.names == ("log_scatter@1", "log_scatter@2", "log_scatter@4", "log1p_height_above_ground")
    tree = cKDTree(cloud.points)
    for j, radius in enumerate((1.0, 2.0, 4.0)):
        few = tree.query_ball_point(cloud.points, radius, return_length=True) < 5
        np.testing.assert_array_equal(np.isnan(table.values[:, j]), few)
    assert few.sum() == 0 and np.isfinite(table.values[:, 3]).all()
    np.testing.assert_allclose(table.values, shifted.values, rtol=1e-7, atol=1e-9)


def test_training_and_test_seeds_are_disjoint():
    assert not set(D.CLASSIFIER_TRAIN_SEEDS) & set(D.CLASSIFIER_HELDOUT_SEEDS)
    with pytest.raises(InputError, match="disjoint"):
        E.evaluate_synthetic(train_seeds=(1, 2), test_seeds=(2,), presets=("lunar",))



def test_other_cell_classifiers_are_trained_and_decided_like_the_gmm(tmp_path):
    """A boosted cell model given in ``others`` is fitted on the training cells and decides the held-out cells
    through the same cost method: its figures equal those of the same model fitted and decided by hand, and the
    report has its row."""
    from terrain_rl.classify.boosted import BoostedTerrainClassifier
    from terrain_rl.classify.costs import ClassifierCostMethod

    gmm = E.default_classifier().set_params(max_components=1, max_fit_samples=400)
    boosted = E.boosted_cell_classifier(max_iter=10)
    result = E.evaluate_synthetic(train_seeds=(11,), test_seeds=(21,), presets=("lunar",), classifier=gmm,
                                  others={"BoostedTerrainClassifier": boosted})
    ours = result["methods"]["BoostedTerrainClassifier"]
    train, test = D.synthetic_scans((11,), ("lunar",)), D.synthetic_scans((21,), ("lunar",))
    X, y, _ = D.stack_scans(train)
    by_hand = BoostedTerrainClassifier(**boosted.get_params()).fit(X, y)
    method = ClassifierCostMethod(by_hand)
    predicted = np.concatenate([method.decide(s.layers)["class"].ravel()[s.cells.ravel()] for s in test])
    truth = np.concatenate([s.truth for s in test])
    labels = [TerrainClass[name.upper()] for name in result["class_names"]]
    np.testing.assert_allclose(ours["classes"]["f1"][:len(labels)],
                               f1_score(truth, np.nan_to_num(predicted, nan=7).astype(int), labels=labels,
                                        average=None, zero_division=0), rtol=0, atol=1e-12)
    assert ours["hazard"]["cells"] == result["test_cells"] and "hazard_before_fuse" in ours
    text = R.markdown_report(result, [])
    assert "| BoostedTerrainClassifier | " in text and "| SaliencyGMMClassifier | " in text

def test_synthetic_benchmark_compares_both_methods_on_the_same_cells(tmp_path):
    classifier = E.default_classifier().set_params(max_components=2, max_fit_samples=800)
    result = E.evaluate_synthetic(train_seeds=(11, 12), test_seeds=(21,), presets=("lunar",),
                                  classifier=classifier)
    gmm = result["methods"]["SaliencyGMMClassifier"]
    base = result["methods"]["ThresholdBaseline"]
    assert gmm["hazard"]["cells"] == base["hazard"]["cells"] == result["test_cells"] > 1000
    assert gmm["hazard"]["hazards"] == base["hazard"]["hazards"] > 0
    assert sum(gmm["classes"]["support"]) == sum(base["classes"]["support"]) == result["test_cells"]
    # Hazards: the paper's threshold rule is a detector built for exactly this call; the classifier beats it.
    assert gmm["hazard"]["f1"] > base["hazard"]["f1"]
    # Terrain types: the threshold rule cannot name most of them, so the fair baseline is scikit-learn's
    # Gaussian naive Bayes on the same cells and features (one diagonal Gaussian per class, the simplest
    # member of the GMM's family). The mixtures with full covariances beat it.
    train, test = D.synthetic_scans((11, 12), ("lunar",)), D.synthetic_scans((21,), ("lunar",))
    X = np.vstack([s.table.values for s in train])
    truth = np.concatenate([s.truth for s in test])
    assert truth.size == result["test_cells"]
    naive = GaussianNB().fit(X, np.concatenate([s.truth for s in train]))
    labels = [TerrainClass[name.upper()] for name in result["class_names"]]
    naive_f1 = f1_score(truth, naive.predict(np.vstack([s.table.values for s in test])), labels=labels,
                        average=None, zero_division=0).mean()
    assert gmm["macro_f1"] > naive_f1 + 0.03
    written = R.write_report(result, [], tmp_path / "r.md", tmp_path / "fig")
    # one row per true class (0.9 in each + 1.8 in) at 120 dpi
    for tag in ("gmm", "threshold"):
        assert Image.open(tmp_path / "fig" / f"confusion_synthetic_{tag}.png").size[1] == round(
            (0.9 * len(labels) + 1.8) * 120)
    text = (tmp_path / "r.md").read_text()
    assert "| smooth |" in text and "ThresholdBaseline (paper)" in text
    assert f"| SaliencyGMMClassifier | {gmm['macro_f1']:.3f} | {gmm['hazard']['precision']:.3f} |" in text
    assert json.loads((tmp_path / "r.json").read_text())["synthetic"]["test_cells"] == result["test_cells"]
    assert len(written) == 4


def test_confusion_figure_has_a_row_per_true_class_and_a_column_per_named_one(tmp_path):
    # smooth and rough are true; rock is neither true nor predicted; unknown is predicted once
    metrics = {"labels": ["0", "1", "5", "7"],
               "confusion": [[5, 1, 0, 0], [0, 3, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]]}
    R.plot_confusion(metrics, ["smooth", "rough", "rock"], "t", tmp_path / "a.png")
    # (1.1 in a column + 2.2 in) × (0.9 in a row + 1.8 in) at 120 dpi: 3 columns, 2 rows
    assert Image.open(tmp_path / "a.png").size == (660, 432)
    metrics["confusion"][1] = [0, 4, 0, 0]
    R.plot_confusion(metrics, ["smooth", "rough", "rock"], "t", tmp_path / "b.png")
    assert Image.open(tmp_path / "b.png").size == (528, 432)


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


def test_las_evaluation_takes_a_learner_and_a_feature_set(data_dir):
    stub = FixedPredictions(["ground"] * 276)
    result = E.evaluate_las(data_dir / "pdal-warsaw-small.las", data_dir / "laspy-simple.las", classifier=stub,
                            features="multiscale")
    assert result["learner"] == "FixedPredictions" and result["features"] == "multiscale"
    assert result["accuracy"] == 1.0
    # the stub saw the multiscale set's columns, not the LAS set's
    assert any(name.startswith("log1p_neighbors@") for name in stub.fit_columns)
    assert len(stub.fit_columns) == 48
    with pytest.raises(InputError, match="unknown feature set 'sift' for the LAS benchmark"):
        E.evaluate_las(data_dir / "pdal-warsaw-small.las", data_dir / "laspy-simple.las", features="sift")
