"""ContextualPointClassifier: two boosted stages, the second reading the first's answers at each point's
neighbours, learned from out-of-fold answers; saved without pickle."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from terrain_rl.classify import BoostedTerrainClassifier, load_model, save_model
from terrain_rl.classify.contextual import (
    CONTEXTUAL_FORMAT,
    ContextualPointClassifier,
    context_columns,
    context_names,
    neighbour_index,
)
from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.features.table import FeatureTable

SMALL = {"max_iter": 10, "max_leaf_nodes": 15, "learning_rate": 0.3, "class_weight": "balanced"}


def _clusters(seed, n_clusters=40, per=30, noise=1.0):
    """Clusters of 30 points 0.2 m apart, each wholly class a or b; a point's one feature is its class's mean (0 or
    1) plus noise as large, so a point alone is a guess (about 70 % right) and its cluster is nearly certain."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 200, (n_clusters, 3)) * [1, 1, 0.1]
    kind = rng.integers(0, 2, n_clusters)
    points = (centres[:, None, :] + rng.normal(0, 0.2, (n_clusters, per, 3))).reshape(-1, 3)
    truth = np.repeat(kind, per)
    feature = truth + rng.normal(0, noise, truth.size)
    return points, FeatureTable(feature[:, None], ("f@0.5",)), np.where(truth == 1, "b", "a")


def test_context_columns_are_the_neighbours_means_and_largest_by_definition():
    rng = np.random.default_rng(3)
    points = rng.uniform(0, 10, (400, 3))
    proba = rng.dirichlet([1, 1, 1], 400)
    neighbours = neighbour_index(points, 25)
    _, expected_index = cKDTree(points).query(points, 25)
    np.testing.assert_array_equal(neighbours, expected_index)  # random reals: no ties
    columns = context_columns(proba, neighbours, (10, 25))
    assert columns.shape == (400, 3 * 5) and len(context_names(["a", "b", "c"], (10, 25))) == 15
    for i in (0, 17, 399):
        row = [proba[i]]
        for k in (10, 25):
            around = proba[expected_index[i, :k]]
            row += [around.mean(axis=0), around.max(axis=0)]
        np.testing.assert_allclose(columns[i], np.concatenate(row), rtol=0, atol=1e-15)


def test_the_second_stage_reads_the_neighbours_and_beats_the_first():
    train = [_clusters(seed) for seed in range(4)]
    points, features, truth = _clusters(10)
    model = ContextualPointClassifier(stage_params=SMALL, random_state=0).fit(*zip(*train, strict=True))
    assert model.fold_by_ == "cloud" and list(model.classes_) == ["a", "b"]
    alone = np.mean(np.asarray(model.first_.predict(features)) == truth)
    together = np.mean(model.predict(points, features) == truth)
    assert alone < 0.8 and together > 0.95, (alone, together)
    proba = model.predict_proba(points, features)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-12)


def test_the_second_stage_learns_from_out_of_fold_answers(monkeypatch):
    """Every training point's stage-1 answer comes from a model that was not fitted on it."""
    seen, asked = {}, []  # the rows each stage model was fitted on, by model; the rows each was asked about
    fit, predict_proba = BoostedTerrainClassifier.fit, BoostedTerrainClassifier.predict_proba

    alive = []  # held, so no model's id is reused by the next

    def spy_fit(self, X, y):
        alive.append(self)
        seen[id(self)] = set(np.asarray(X)[:, 1].tolist())
        return fit(self, X, y)

    def spy_predict(self, X):
        asked.append((id(self), set(np.asarray(X)[:, 1].tolist())))
        return predict_proba(self, X)

    monkeypatch.setattr(BoostedTerrainClassifier, "fit", spy_fit)
    monkeypatch.setattr(BoostedTerrainClassifier, "predict_proba", spy_predict)
    clouds, start = [], 0
    for seed in range(2):  # two clouds, three folds: slabs of each cloud
        points, features, truth = _clusters(seed)
        ids = np.arange(start, start + len(points), dtype=float)
        start += len(points)
        clouds.append((points, FeatureTable(np.column_stack([features.values[:, 0], ids]), ("f@0.5", "id")),
                       truth))
    model = ContextualPointClassifier(stage_params=SMALL, random_state=0).fit(*zip(*clouds, strict=True))
    assert model.fold_by_ == "slab"
    assert len(seen) == 5 and len(asked) == 6  # stage 1 on all, three fold models, stage 2; two clouds a fold
    answered = set()
    for model_id, ids in asked:
        assert model_id not in (id(model.first_), id(model.second_)) and not ids & seen[model_id]
        answered |= ids
    assert answered == set(range(start))  # every point has its out-of-fold answer


def test_slabs_split_each_cloud_in_equal_bands_along_its_longer_axis():
    points = np.column_stack([np.linspace(0, 1, 90), np.linspace(0, 30, 90)[::-1], np.zeros(90)])
    folds, by = ContextualPointClassifier(n_folds=3)._folds([points])
    assert by == "slab"
    np.testing.assert_array_equal(np.bincount(folds[0]), [30, 30, 30])
    assert folds[0][0] == 2 and folds[0][-1] == 0  # banded along y, which falls as the index grows


def test_a_saved_model_predicts_what_the_fitted_one_did(tmp_path):
    model = ContextualPointClassifier(stage_params=SMALL, random_state=0).fit(*zip(*[_clusters(s) for s in range(3)],
                                                                               strict=True))
    points, features, _ = _clusters(7)
    save_model(model, tmp_path / "m.npz")
    loaded = load_model(tmp_path / "m.npz")
    assert isinstance(loaded, ContextualPointClassifier) and loaded.context_k == (10, 25)
    np.testing.assert_array_equal(loaded.predict_proba(points, features), model.predict_proba(points, features))
    with np.load(tmp_path / "m.npz", allow_pickle=False) as data:
        assert str(data["__format__"]) == CONTEXTUAL_FORMAT
        assert all(data[name].dtype != object for name in data.files)


def _rewrite(source, target, **changes):
    with np.load(source, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    arrays.update(changes)
    np.savez(target, **arrays)


def test_a_hostile_or_inconsistent_model_file_is_refused(tmp_path):
    model = ContextualPointClassifier(stage_params=SMALL, random_state=0).fit(*zip(*[_clusters(s) for s in range(3)],
                                                                               strict=True))
    model.save(tmp_path / "m.npz")
    # an object array in the header: loading it would unpickle, so it must be refused unread
    _rewrite(tmp_path / "m.npz", tmp_path / "pickled.npz", __header__=np.array([{"a": 1}], dtype=object))
    with pytest.raises(FileFormatError, match="corrupt or unreadable contextual"):
        load_model(tmp_path / "pickled.npz")
    _rewrite(tmp_path / "m.npz", tmp_path / "v9.npz", __version__=np.array(9))
    with pytest.raises(FileFormatError, match="version 9 is newer"):
        load_model(tmp_path / "v9.npz")
    import json

    with np.load(tmp_path / "m.npz", allow_pickle=False) as data:
        header = json.loads(str(data["__header__"]))
    header["stages"]["second"]["feature_set"][-1] = "something_else"
    _rewrite(tmp_path / "m.npz", tmp_path / "mixed.npz", __header__=np.array(json.dumps(header)))
    with pytest.raises(FileFormatError, match="do not fit together"):
        load_model(tmp_path / "mixed.npz")
    _rewrite(tmp_path / "m.npz", tmp_path / "torn.npz", **{"second/forest_left": np.array([5, 7])})
    with pytest.raises(FileFormatError, match="inconsistent"):
        load_model(tmp_path / "torn.npz")


def test_bad_training_and_prediction_input_is_named():
    points, features, truth = _clusters(0)
    clf = ContextualPointClassifier(stage_params=SMALL)
    with pytest.raises(InputError, match="at least two classes"):
        clf.fit([points], [features], [np.full(len(points), "a")])
    with pytest.raises(InputError, match="one per cloud"):
        clf.fit([points, points], [features], [truth])
    nan = points.copy()
    nan[3, 2] = np.nan
    with pytest.raises(InputError, match="NaN"):
        clf.fit([nan], [features], [truth])
    with pytest.raises(InputError, match="not cloud 0's"):
        clf.fit([points, points], [features, FeatureTable(features.values, ("g@1",))], [truth, truth])
    # every b point in the first slab: the model fitted on the other two, whose answers the first gets, never
    # sees a b
    first_slab = np.zeros(len(points), bool)
    first_slab[np.argsort(points[:, np.argmax(np.ptp(points[:, :2], axis=0))])[:100]] = True
    with pytest.raises(InputError, match="no b points"):
        clf.fit([points], [features], [np.where(first_slab, "b", "a")])
    with pytest.raises(InputError, match="n_folds"):
        ContextualPointClassifier(n_folds=1).fit([points], [features], [truth])
    with pytest.raises(InputError, match="not fitted"):
        clf.predict(points, features)
    clf.fit([points], [features], [truth])
    with pytest.raises(InputError, match="not the ones this model was fitted on"):
        clf.predict(points, FeatureTable(features.values, ("g@1",)))
    with pytest.raises(InputError, match="one row per point"):
        clf.predict(points[:10], features)


def test_label_points_reports_every_point_once_on_its_progress_bar():
    from terrain_rl.classify.datasets import multiscale_features
    from terrain_rl.classify.labelling import label_points

    clouds = []
    for seed in range(3):
        points, _, truth = _clusters(seed)
        clouds.append((points, multiscale_features(points, (0.5, 1.0), (10,)), truth))
    model = ContextualPointClassifier(stage_params=SMALL, random_state=0).fit(*zip(*clouds, strict=True))
    points, features, _ = _clusters(5)
    steps = []
    labels, proba = label_points(model, points, on_chunk=steps.append)
    assert sum(steps) == len(points) and proba.dtype == np.float32
    np.testing.assert_allclose(proba, model.predict_proba(points, multiscale_features(points, (0.5, 1.0), (10,))),
                               atol=1e-6)
    np.testing.assert_array_equal(labels, model.classes_[np.argmax(proba, axis=1)])


def test_evaluate_files_fits_the_contextual_model_cloud_by_cloud(tmp_path):
    from terrain_rl.classify.evaluate import evaluate_files, file_classifier
    from terrain_rl.classify.labels import LabelMapping

    data = Path(__file__).parent / "data" / "oakland"
    files = sorted(data.glob("*.xyz_label_conf"))
    classifier = file_classifier("contextual")
    classifier.stage_params = SMALL
    result = evaluate_files(files[:1], files[1:], LabelMapping.named("oakland-3class"), classifier=classifier,
                            features="multiscale", k=(10, 25))
    assert result["classifier"] == "ContextualPointClassifier" and classifier.fold_by_ == "slab"
    assert result["test_points"] > 4000 and result["accuracy"] > 0.85


def test_a_balanced_subsample_keeps_a_rare_class_whole_and_shares_the_rest_equally():
    from terrain_rl.classify.contextual import subsample

    y = np.array(["wire"] * 300 + ["tree"] * 20_000 + ["ground"] * 70_000)
    keep = subsample(y, 15_000, "balanced", [0])
    assert keep.size == np.unique(keep).size == 15_000 and np.all(np.diff(keep) > 0)
    names, counts = np.unique(y[keep], return_counts=True)
    assert dict(zip(names.tolist(), counts.tolist(), strict=True)) == {"wire": 300, "tree": 7_350, "ground": 7_350}
    np.testing.assert_array_equal(keep, subsample(y, 15_000, "balanced", [0]))  # seeded
    assert not np.array_equal(keep, subsample(y, 15_000, "balanced", [1]))
    uniform = subsample(y, 15_000, "uniform", [0])
    assert uniform.size == 15_000 and np.count_nonzero(y[uniform] == "wire") < 150  # a draw of the rare class
    points, features, truth = _clusters(0)
    with pytest.raises(InputError, match="balanced"):
        ContextualPointClassifier(subsample="stratified").fit([points], [features], [truth])


def test_the_rarest_class_alone_can_give_the_neighbourhood_maximum(tmp_path):
    rng = np.random.default_rng(4)
    proba = rng.dirichlet([1, 1, 1], 50)
    neighbours = neighbour_index(rng.uniform(0, 5, (50, 3)), 10)
    columns = context_columns(proba, neighbours, (10,), max_of=(2,))
    assert context_names(["a", "b", "c"], (10,), (2,)) == ("stage1_p:a", "stage1_p:b", "stage1_p:c",
                                                          "stage1_mean@k10:a", "stage1_mean@k10:b",
                                                          "stage1_mean@k10:c", "stage1_max@k10:c")
    np.testing.assert_array_equal(columns[:, 6], proba[neighbours[:, :10], 2].max(axis=1))
    clouds = []
    for seed in range(3):
        points, features, truth = _clusters(seed)
        truth = truth.copy()
        truth[::7] = "c"  # the rarest class
        clouds.append((points, features, truth))
    model = ContextualPointClassifier(stage_params=SMALL, context_max="rarest").fit(*zip(*clouds, strict=True))
    assert model.max_of_ == (list(model.classes_).index("c"),)
    assert model.second_.feature_set_[-1] == "stage1_max@k25:c" and len(model.second_.feature_set_) == 1 + 3 + 8
    model.save(tmp_path / "m.npz")
    points, features, _ = clouds[0]
    np.testing.assert_array_equal(load_model(tmp_path / "m.npz").predict_proba(points, features),
                                  model.predict_proba(points, features))


def test_terrain_rl_classify_labels_a_cloud_with_a_saved_contextual_model(tmp_path):
    from terrain_rl.classify.datasets import multiscale_features
    from terrain_rl.classify.labels import LabelMapping
    from terrain_rl.cli import main
    from terrain_rl.io import read_points

    data = Path(__file__).parent / "data" / "oakland"
    train, test = sorted(data.glob("*.xyz_label_conf"))
    cloud = read_points(train)
    names, mapped = LabelMapping.named("oakland-3class").apply(cloud.fields["classification"])
    features = multiscale_features(cloud.points, (0.5, 1.0), (10,))
    model = ContextualPointClassifier(stage_params=SMALL).fit([cloud.points], [features], [names.astype(str)],
                                                              [mapped])
    model.save(tmp_path / "contextual.npz")
    assert main(["classify", str(test), "-o", str(tmp_path / "labels.npz"), "--model",
                 str(tmp_path / "contextual.npz"), "--no-progress"]) == 0
    points = read_points(test).points
    expected = model.predict_proba(points, multiscale_features(points, (0.5, 1.0), (10,)))
    with np.load(tmp_path / "labels.npz", allow_pickle=False) as out:
        np.testing.assert_allclose(out["probability"], expected, atol=1e-6)
        np.testing.assert_array_equal(out["label"], model.classes_[np.argmax(expected, axis=1)])
