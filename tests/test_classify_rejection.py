"""SaliencyGMMClassifier.predict_with_rejection, the public form of what the cost method reads: it agrees with
predict, predict_proba and score_samples, and says which samples the threshold rejected."""

import numpy as np
import pytest

from terrain_rl.classes import TerrainClass
from terrain_rl.classify import PredictionWithRejection, SaliencyGMMClassifier

UNKNOWN = int(TerrainClass.UNKNOWN)


def data(rng):
    X = np.vstack([rng.normal(0.0, 1.0, (200, 3)), rng.normal(4.0, 1.0, (200, 3))])
    y = np.repeat([0, 5], 200)
    test = np.vstack([X[::40], np.full((2, 3), 40.0), [[np.nan, 0.0, 0.0]], [[2.0, 2.0, 2.0]]])
    return X, y, test


@pytest.mark.parametrize("reject", [{"reject_quantile": 0.01}, {}])
def test_it_agrees_with_predict_predict_proba_and_score_samples(rng, reject):
    X, y, test = data(rng)
    model = SaliencyGMMClassifier(n_components=1, random_state=0, **reject).fit(X, y)
    out = model.predict_with_rejection(test)
    assert isinstance(out, PredictionWithRejection)
    labels, posteriors, rejected, familiarity = out  # it unpacks as a tuple
    np.testing.assert_array_equal(labels, model.predict(test))
    np.testing.assert_array_equal(posteriors, model.predict_proba(test))
    np.testing.assert_array_equal(familiarity, model.score_samples(test))
    assert posteriors.shape == (len(test), 2) and rejected.dtype == bool
    nan_row = len(test) - 2
    assert labels[nan_row] == UNKNOWN and not rejected[nan_row] and np.isnan(posteriors[nan_row]).all()
    finite = np.isfinite(familiarity)
    if model.threshold_ is None:
        assert not rejected.any()
        assert set(labels[finite]) <= {0, 5}
    else:
        np.testing.assert_array_equal(rejected[finite], familiarity[finite] < model.threshold_)
        assert rejected[-4:-2].all() and not rejected[:10].all()
        assert (labels[rejected] == UNKNOWN).all()
        # a rejected sample keeps its posteriors, and the others get the maximum-posterior class
        np.testing.assert_allclose(posteriors[rejected].sum(axis=1), 1.0)
        kept = finite & ~rejected
        np.testing.assert_array_equal(labels[kept], model.classes_[np.argmax(posteriors[kept], axis=1)])


def test_string_labels_and_a_chosen_unknown_label(rng):
    X, y, test = data(rng)
    model = SaliencyGMMClassifier(n_components=1, random_state=0, reject_quantile=0.01,
                                  unknown_label=-1).fit(X, np.where(y == 0, 2, 3))
    out = model.predict_with_rejection(test)
    assert out.labels[out.rejected].tolist() == [-1] * int(out.rejected.sum()) and out.rejected.any()
    named = SaliencyGMMClassifier(n_components=1, random_state=0, reject_quantile=0.01).fit(
        X, np.where(y == 0, "ground", "rock"))
    out = named.predict_with_rejection(test)
    assert set(out.labels[out.rejected]) == {"unknown"} and out.labels.dtype.kind == "U"
