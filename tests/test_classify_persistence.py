"""Saving and loading classifiers without pickle: identical predictions, clear errors for bad files."""

import json

import numpy as np
import pytest

from terrain_rl.classify import SaliencyGMMClassifier, ThresholdClassifier, load_model, save_model
from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.features.cells import CELL_FEATURES
from terrain_rl.features.table import FeatureTable


def fitted(rng, labels=(0, 2, 5), **params):
    X = np.vstack([rng.normal(3.0 * i, 1.0, (120, 4)) for i in range(len(labels))])
    y = np.repeat(np.array(labels), 120)
    table = FeatureTable(X, ("f1", "f2", "f3", "f4"))
    return SaliencyGMMClassifier(random_state=0, **params).fit(table, y), table


@pytest.mark.parametrize("suffix", [".npz", ".json"])
@pytest.mark.parametrize("covariance_type", ["full", "diag"])
def test_a_loaded_model_predicts_identically(tmp_path, rng, suffix, covariance_type):
    model, table = fitted(rng, covariance_type=covariance_type, reject_quantile=0.02)
    path = tmp_path / f"model{suffix}"
    save_model(model, path)
    loaded = load_model(path)
    probe = FeatureTable(np.vstack([table.values, np.full((1, 4), 50.0)]), table.names)
    np.testing.assert_array_equal(loaded.predict_proba(probe), model.predict_proba(probe))
    np.testing.assert_array_equal(loaded.predict(probe), model.predict(probe))
    np.testing.assert_array_equal(loaded.score_samples(probe), model.score_samples(probe))
    assert loaded.feature_set_ == model.feature_set_
    assert loaded.get_params() == model.get_params()


def test_string_labels_survive_a_round_trip(tmp_path, rng):
    model, table = fitted(rng, labels=("building", "ground", "vegetation"))
    save_model(model, tmp_path / "m.npz")
    loaded = load_model(tmp_path / "m.npz")
    np.testing.assert_array_equal(loaded.predict(table), model.predict(table))
    assert loaded.classes_.tolist() == ["building", "ground", "vegetation"]


def test_the_file_holds_no_pickle(tmp_path, rng):
    model, _ = fitted(rng)
    save_model(model, tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as data:
        header = json.loads(str(data["__header__"]))
        assert header["format"] == "terrain_rl.classifier" and header["version"] == 1
        assert all(data[name].dtype != object for name in data.files)


def test_threshold_classifier_round_trip(tmp_path):
    model = ThresholdClassifier(continuity_threshold=0.2).fit(np.zeros((0, len(CELL_FEATURES))))
    save_model(model, tmp_path / "t.json")
    assert load_model(tmp_path / "t.json").get_params() == model.get_params()


def test_unfitted_models_and_unknown_suffixes_are_refused(tmp_path, rng):
    with pytest.raises(InputError, match="not fitted"):
        save_model(SaliencyGMMClassifier(), tmp_path / "m.npz")
    model, _ = fitted(rng)
    with pytest.raises(InputError, match=".npz or .json"):
        save_model(model, tmp_path / "m.pkl")


def test_bad_files_raise_file_format_errors(tmp_path, rng):
    with pytest.raises(FileFormatError, match="no such file"):
        load_model(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(FileFormatError, match="corrupt or unreadable"):
        load_model(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", a=np.arange(3))
    with pytest.raises(FileFormatError, match="not a terrain_rl model"):
        load_model(tmp_path / "other.npz")
    model, _ = fitted(rng)
    save_model(model, tmp_path / "m.json")
    data = json.loads((tmp_path / "m.json").read_text())
    data["version"] = 99
    (tmp_path / "new.json").write_text(json.dumps(data))
    with pytest.raises(FileFormatError, match="newer than this terrain_rl reads"):
        load_model(tmp_path / "new.json")
    del data["mixtures"]
    data["version"] = 1
    (tmp_path / "broken.json").write_text(json.dumps(data))
    with pytest.raises(FileFormatError, match="inconsistent model file"):
        load_model(tmp_path / "broken.json")


@pytest.mark.parametrize("name", [None, 3, ["oakland-3class"]])
def test_a_model_named_by_neither_a_name_nor_a_path_is_refused_with_the_shipped_names(name):
    with pytest.raises(InputError, match="shipped model's name.*oakland-3class.*or a path"):
        load_model(name)
