"""SaliencyGMMClassifier: scikit-learn's estimator checks, Bayes' rule, rejection and bad input."""

import warnings

import numpy as np
import pytest
from scipy.special import logsumexp
from sklearn.mixture import GaussianMixture
from sklearn.utils.estimator_checks import check_estimator

from terrain_rl.classes import TerrainClass
from terrain_rl.classify import SaliencyGMMClassifier
from terrain_rl.errors import InputError
from terrain_rl.features.table import FeatureTable


def blobs(rng, n=200, d=3, shift=4.0, labels=(0, 5)):
    X = np.vstack([rng.normal(0.0, 1.0, (n, d)), rng.normal(shift, 1.0, (n, d))])
    y = np.repeat(np.array(labels), n)
    return X, y


def test_passes_sklearn_check_estimator():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = check_estimator(SaliencyGMMClassifier(random_state=0), on_fail=None)
    failed = [(r["check_name"], repr(r["exception"])) for r in results if r["status"] == "failed"]
    assert failed == []
    assert sum(r["status"] == "passed" for r in results) > 40


def test_posteriors_are_bayes_rule_over_per_class_mixtures(rng):
    X, y = blobs(rng, n=150)
    y = np.where(y == 0, 0, 5)
    model = SaliencyGMMClassifier(n_components=2, random_state=0, priors={0: 0.3, 5: 0.7}).fit(X, y)
    Z = (X - model.mean_) / model.scale_
    manual = np.column_stack([GaussianMixture(n_components=2, reg_covar=model.reg_covar, random_state=0,
                                              max_iter=model.max_iter).fit(Z[y == c]).score_samples(Z)
                              for c in (0, 5)]) + np.log([0.3, 0.7])
    expected = np.exp(manual - logsumexp(manual, axis=1, keepdims=True))
    np.testing.assert_allclose(model.predict_proba(X), expected, rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(model.predict(X), np.array([0, 5])[np.argmax(expected, axis=1)])


def test_log_space_posteriors_survive_samples_far_from_every_class(rng):
    # class 0: unit spread at the origin; class 5: twice the spread at 4. Far from both, the quadratic term wins:
    # the wider class takes all the posterior in every direction.
    X = np.vstack([rng.normal(0.0, 1.0, (200, 3)), rng.normal(4.0, 2.0, (200, 3))])
    y = np.repeat([0, 5], 200)
    model = SaliencyGMMClassifier(n_components=1, random_state=0, priors={0: 0.5, 5: 0.5}).fit(X, y)
    far = np.array([[1e4] * 3, [-1e4] * 3, [1e4, -1e4, 0.0], [1.0] * 3])
    # log-likelihoods near −10^8, whose exp is 0 in double precision: Bayes' rule in log space (scikit-learn's
    # mixture scores, scipy's logsumexp) is the reference
    Z, Zx = (far - model.mean_) / model.scale_, (X - model.mean_) / model.scale_
    loglik = np.column_stack([GaussianMixture(n_components=1, reg_covar=model.reg_covar, random_state=0,
                                              max_iter=model.max_iter).fit(Zx[y == c]).score_samples(Z)
                              for c in (0, 5)]) + np.log(0.5)
    assert loglik[:3].max() < -1e6
    expected = np.exp(loglik - logsumexp(loglik, axis=1, keepdims=True))
    assert expected[:3].tolist() == [[0.0, 1.0]] * 3
    np.testing.assert_allclose(model.predict_proba(far), expected, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(model.predict_log_proba(far)[:3, 1], 0.0, atol=1e-9)
    assert model.predict(far[:3]).tolist() == [5, 5, 5]


def test_bic_picks_more_components_for_a_multimodal_class(rng):
    X, y = blobs(rng, n=300)
    X[y == 5] += np.where(rng.random((300, 1)) < 0.5, 0.0, 12.0)
    model = SaliencyGMMClassifier(n_components="bic", random_state=0).fit(X, y)
    assert model.n_components_[0] == 1
    assert model.n_components_[1] >= 2


def test_unfamiliar_samples_are_rejected_as_unknown(rng):
    X, y = blobs(rng)
    model = SaliencyGMMClassifier(random_state=0, reject_quantile=0.01).fit(X, y)
    test = np.vstack([X[:3], np.full((2, 3), 40.0)])
    labels = model.predict(test)
    assert list(labels[3:]) == [int(TerrainClass.UNKNOWN)] * 2
    assert set(labels[:3]) <= {0, 5}
    assert np.mean(model.predict(X) == int(TerrainClass.UNKNOWN)) < 0.05
    fixed = SaliencyGMMClassifier(random_state=0, reject_threshold=model.threshold_).fit(X, y)
    np.testing.assert_array_equal(fixed.predict(test), labels)


def test_string_labels_reject_to_unknown_string(rng):
    X, y = blobs(rng)
    names = np.where(y == 0, "ground", "vegetation")
    model = SaliencyGMMClassifier(random_state=0, reject_quantile=0.01).fit(X, names)
    assert model.predict(np.full((1, 3), 40.0))[0] == "unknown"


def test_nan_rows_are_dropped_with_a_count_and_predicted_unknown(rng):
    X, y = blobs(rng)
    X[:7, 1] = np.nan
    with pytest.warns(UserWarning, match="dropped 7 of 400 training samples with NaN"):
        model = SaliencyGMMClassifier(random_state=0).fit(X, y)
    assert model.n_dropped_nan_ == 7
    labels = model.predict(X[:8])
    assert list(labels[:7]) == [int(TerrainClass.UNKNOWN)] * 7 and labels[7] in (0, 5)
    assert np.isnan(model.predict_proba(X[:7])).all()


def test_all_nan_features_are_an_error(rng):
    X, y = blobs(rng)
    with pytest.raises(InputError, match="all 400 training samples have NaN"):
        SaliencyGMMClassifier().fit(np.full_like(X, np.nan), y)


def test_single_class_is_an_error(rng):
    X, _ = blobs(rng)
    with pytest.raises(InputError, match="at least two classes, got one class"):
        SaliencyGMMClassifier().fit(X, np.zeros(len(X), dtype=int))


def test_fewer_samples_than_components_is_an_error(rng):
    X, y = blobs(rng)
    X, y = np.vstack([X, X[:2] + 10]), np.concatenate([y, [7, 7]])
    with pytest.raises(InputError, match="n_components=3 needs at least 3 training samples per class.*7: 2"):
        SaliencyGMMClassifier(n_components=3).fit(X, y)


@pytest.mark.parametrize("n_components", ["bic", 1])
def test_a_class_of_one_sample_is_named_whatever_the_components(rng, n_components):
    """One sample spreads over nothing: scikit-learn's mixture said 'Found array with 1 sample(s)'."""
    X, y = blobs(rng)
    X, y = np.vstack([X, X[:1] + 10]), np.concatenate([y, [7]])
    with pytest.raises(InputError, match=r"needs at least 2 training samples per class.*\(7: 1\)"):
        SaliencyGMMClassifier(n_components=n_components).fit(X, y)


def test_a_different_feature_set_is_refused(rng):
    X, y = blobs(rng)
    train = FeatureTable(X, ("a", "b", "c"))
    model = SaliencyGMMClassifier(random_state=0).fit(train, y)
    assert model.feature_set_ == ("a", "b", "c")
    with pytest.raises(InputError, match=r"feature set .*missing \['c'\], unexpected \['d'\]"):
        model.predict(FeatureTable(X, ("a", "b", "d")))
    with pytest.raises(InputError, match="another column order"):
        model.predict(FeatureTable(X, ("b", "a", "c")))
    with pytest.raises(InputError, match="trained on 3 features"):
        model.predict(X[:, :2])


@pytest.mark.parametrize("params, message", [
    ({"n_components": "aic"}, "n_components"),
    ({"n_components": 0}, "n_components"),
    ({"covariance_type": "banded"}, "covariance_type"),
    ({"priors": "flat"}, "priors"),
    ({"priors": {0: 1.0}}, "no entry for the classes"),
    ({"reject_threshold": -3.0, "reject_quantile": 0.1}, "not both"),
    ({"reject_quantile": 1.5}, "reject_quantile"),
])
def test_bad_parameters_are_named(rng, params, message):
    X, y = blobs(rng)
    with pytest.raises(InputError, match=message):
        SaliencyGMMClassifier(**params).fit(X, y)
