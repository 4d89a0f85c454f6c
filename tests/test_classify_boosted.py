"""BoostedTerrainClassifier: the same trees as scikit-learn's, calibrated probabilities, the reject option, and
persistence that runs no code."""

import pickle

import numpy as np
import pytest
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.utils.estimator_checks import check_estimator

from terrain_rl.classify.boosted import BoostedTerrainClassifier
from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.features.table import FeatureTable


def overlapping(n, seed):
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 3, n)
    X = rng.normal(size=(n, 4)) + np.eye(3, 4)[y] * 1.2
    X[rng.random(n) < 0.05, 3] = np.nan  # missing values go to the side each split learned
    return X, y


def test_it_passes_scikit_learns_estimator_checks():
    check_estimator(BoostedTerrainClassifier(max_iter=10, min_samples_leaf=1, random_state=0))


def test_its_exported_trees_score_exactly_as_scikit_learns_own():
    X, y = overlapping(1500, 1)
    ours = BoostedTerrainClassifier(max_iter=20, calibration_fraction=0.0, random_state=0).fit(X, y)
    theirs = HistGradientBoostingClassifier(max_iter=20, early_stopping=False, random_state=0).fit(X, y)
    X_test, _ = overlapping(5003, 2)  # three blocks of rows, and a tail beside the eight rows in lockstep
    np.testing.assert_array_equal(ours.decision_function(X_test), theirs.decision_function(X_test))
    np.testing.assert_allclose(ours.predict_proba(X_test), theirs.predict_proba(X_test), rtol=0, atol=1e-12)
    ours.set_params(n_jobs=2)
    np.testing.assert_array_equal(ours.decision_function(X_test), theirs.decision_function(X_test))
    # a value exactly on a split goes left (x ≤ threshold) and NaN to its learned side, on the nodes whose
    # missing values go right as on the others
    forest = ours.forest_
    inner = np.nonzero(~forest["is_leaf"])[0]
    assert forest["missing_left"][inner].any() and not forest["missing_left"][inner].all()
    on_split = np.repeat(X_test[:len(inner)], 2, axis=0)
    rows = np.arange(len(inner))
    on_split[2 * rows, forest["feature"][inner]] = forest["threshold"][inner]
    on_split[2 * rows + 1, forest["feature"][inner]] = np.nan
    np.testing.assert_array_equal(ours.decision_function(on_split), theirs.decision_function(on_split))
    with pytest.raises(InputError, match="n_jobs"):
        BoostedTerrainClassifier(n_jobs=0).fit(X, y)


def test_a_feature_without_any_training_value_is_left_out_not_a_crash():
    # a neighbourhood scale too small for a sparse survey gives a column of NaN; scikit-learn's binning fails on
    # it ("window shape cannot be larger than input array shape"); the model is then the other features' model
    X, y = overlapping(800, 3)
    with_empty = np.insert(X, 1, np.nan, axis=1)
    ours = BoostedTerrainClassifier(max_iter=15, random_state=0).fit(with_empty, y)
    without = BoostedTerrainClassifier(max_iter=15, random_state=0).fit(X, y)
    X_test, _ = overlapping(500, 4)
    test_with = np.insert(X_test, 1, 3.0, axis=1)  # whatever the column holds when predicting
    np.testing.assert_allclose(ours.predict_proba(test_with), without.predict_proba(X_test), rtol=0, atol=1e-12)
    assert np.isnan(with_empty[:, 1]).all()  # the caller's array is left as it was


def _log_loss(proba, y):
    return -np.mean(np.log(np.clip(proba[np.arange(y.size), y], 1e-12, None)))


def test_the_temperature_calibrates_an_overconfident_model_on_unseen_data():
    X, y = overlapping(2000, 3)
    X_test, y_test = overlapping(2000, 4)
    params = dict(max_iter=60, learning_rate=0.5, max_leaf_nodes=31, min_samples_leaf=2, random_state=0)
    raw = BoostedTerrainClassifier(calibration_fraction=0.0, **params).fit(X, y)
    calibrated = BoostedTerrainClassifier(calibration_fraction=0.2, **params).fit(X, y)
    assert calibrated.temperature_ > 1.5  # the overfit trees are overconfident
    assert _log_loss(calibrated.predict_proba(X_test), y_test) < 0.8 * _log_loss(raw.predict_proba(X_test), y_test)


def test_the_reject_option_labels_unsure_rows_unknown():
    X, y = overlapping(2000, 5)
    names = np.array(["rock", "sand", "grass"])[y]
    model = BoostedTerrainClassifier(max_iter=30, reject_threshold=0.8, random_state=0).fit(X, names)
    proba = model.predict_proba(X)
    labels = model.predict(X)
    unsure = proba.max(axis=1) < 0.8
    assert 0 < unsure.sum() < len(X)
    assert np.all(labels[unsure] == "unknown")
    assert np.all(labels[~unsure] == model.classes_[np.argmax(proba[~unsure], axis=1)])
    ints = BoostedTerrainClassifier(max_iter=30, reject_threshold=0.8, random_state=0).fit(X, y)
    unsure = ints.predict_proba(X).max(axis=1) < 0.8
    assert np.all(ints.predict(X)[unsure] == 7)  # TerrainClass.UNKNOWN


def test_a_row_without_any_feature_value_is_unknown_not_the_trees_prior():
    X, y = overlapping(1000, 6)
    model = BoostedTerrainClassifier(max_iter=10, random_state=0).fit(X, y)
    rows = X[:4].copy()
    rows[1] = np.nan  # no neighbours at any scale
    rows[2, :3] = np.nan  # some features missing: the trees decide as they learned
    labels = model.predict(rows)
    assert labels[1] == 7 and labels[0] != 7 and labels[2] != 7 and labels[3] != 7  # TerrainClass.UNKNOWN
    named = BoostedTerrainClassifier(max_iter=10, random_state=0).fit(X, np.array(["rock", "sand", "grass"])[y])
    assert named.predict(rows).tolist()[1] == "unknown"


def test_a_saved_model_predicts_what_the_fitted_one_did(tmp_path):
    X, y = overlapping(2000, 6)
    table = FeatureTable(X, ("a", "b", "c", "d"))
    model = BoostedTerrainClassifier(max_iter=25, random_state=0).fit(table, np.array(["x", "y", "z"])[y])
    model.save(tmp_path / "m.npz")
    loaded = BoostedTerrainClassifier.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(loaded.predict_proba(table), model.predict_proba(table))
    assert loaded.feature_set_ == ("a", "b", "c", "d") and list(loaded.classes_) == ["x", "y", "z"]
    with pytest.raises(InputError, match="not the ones this model was fitted on"):
        loaded.predict(FeatureTable(X, ("a", "b", "d", "c")))


def test_loading_a_hostile_file_runs_no_code_and_names_the_problem(tmp_path):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    model = BoostedTerrainClassifier(max_iter=5, random_state=0).fit(*overlapping(500, 7))
    model.save(tmp_path / "good.npz")
    with np.load(tmp_path / "good.npz") as data:
        arrays = {name: data[name] for name in data.files}
    arrays["forest_value"] = np.array([Payload()], dtype=object)  # an object array: only pickle can read it
    with open(tmp_path / "hostile.npz", "wb") as out:
        np.savez(out, **arrays)
    with pytest.raises(FileFormatError, match="hostile.npz"):
        BoostedTerrainClassifier.load(tmp_path / "hostile.npz")
    assert not marker.exists()
    (tmp_path / "pickled.npz").write_bytes(pickle.dumps(model))
    with pytest.raises(FileFormatError, match="pickled.npz"):
        BoostedTerrainClassifier.load(tmp_path / "pickled.npz")


@pytest.mark.parametrize("change, message", [
    (lambda a: a.update(__format__=np.array("terrain_rl.costmap")), "not a terrain_rl boosted classifier"),
    (lambda a: a.update(__version__=np.array(99)), "version 99"),
    (lambda a: a.update(forest_left=a["forest_left"] + 10_000), "indices out of range"),
    (lambda a: a.update(forest_feature=a["forest_feature"] + 50), "indices out of range"),
    # both children one node: the walk would meet it twice (a loop, in a hand-made file, would never end)
    (lambda a: a.update(forest_left=np.where(a["forest_is_leaf"], a["forest_left"], a["forest_right"])),
     "a node reached twice"),
    (lambda a: a.pop("forest_threshold"), "lacks the tree arrays threshold"),
])
def test_a_model_file_of_the_wrong_kind_version_or_shape_is_refused(tmp_path, change, message):
    model = BoostedTerrainClassifier(max_iter=5, random_state=0).fit(*overlapping(500, 8))
    model.save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as data:
        arrays = {name: data[name] for name in data.files}
    change(arrays)
    with open(tmp_path / "bad.npz", "wb") as out:
        np.savez(out, **arrays)
    with pytest.raises(FileFormatError, match=message):
        BoostedTerrainClassifier.load(tmp_path / "bad.npz")
