"""SaliencyGMMClassifier's Bayes rule on overlapping classes with skewed priors, where the priors decide.

The oracle is built outside the classifier: the standardisation from the training data, each class's mixture
scored by scikit-learn's own ``GaussianMixture.score_samples``, the priors counted from the labels, and the
posterior normalised with ``scipy.special.logsumexp``.
"""

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from terrain_rl.classify import SaliencyGMMClassifier
from terrain_rl.errors import InputError

MEANS = {0: np.array([0.0, 0.0]), 1: np.array([1.2, 0.6])}
COUNTS = {0: 9000, 1: 1000}  # a 90 / 10 split: the rare class needs clearly more evidence


def _overlapping(rng, counts=COUNTS):
    X = np.vstack([rng.normal(MEANS[c], 1.0, (n, 2)) for c, n in counts.items()])
    y = np.concatenate([np.full(n, c) for c, n in counts.items()])
    return X, y


def _oracle_log_posterior(model, X_train, y_train, X, priors="empirical"):
    mean, scale = X_train.mean(axis=0), X_train.std(axis=0)
    Z = (X - mean) / scale
    loglik = np.column_stack([mixture.score_samples(Z) for mixture in model.mixtures_])
    labels, counts = np.unique(y_train, return_counts=True)
    prior = counts / counts.sum() if priors == "empirical" else np.full(len(labels), 1 / len(labels))
    joint = loglik + np.log(prior)
    return joint - logsumexp(joint, axis=1, keepdims=True), loglik


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(7)
    X, y = _overlapping(rng)
    X_test, y_test = _overlapping(rng, {0: 4500, 1: 500})
    return X, y, X_test, y_test


@pytest.fixture(scope="module")
def model(data):
    X, y, _, _ = data
    return SaliencyGMMClassifier(n_components=1, random_state=0).fit(X, y)


def test_posteriors_are_bayes_rule_over_the_class_mixtures(model, data):
    X, y, X_test, _ = data
    oracle, _ = _oracle_log_posterior(model, X, y, X_test)
    np.testing.assert_allclose(model.predict_log_proba(X_test), oracle, rtol=0, atol=1e-9)
    np.testing.assert_allclose(model.predict_proba(X_test), np.exp(oracle), rtol=0, atol=1e-12)


def test_predict_is_the_maximum_posterior_class_and_the_priors_matter(model, data):
    X, y, X_test, _ = data
    oracle, loglik = _oracle_log_posterior(model, X, y, X_test)
    predicted = model.predict(X_test)
    np.testing.assert_array_equal(predicted, model.classes_[np.argmax(model.predict_proba(X_test), axis=1)])
    np.testing.assert_array_equal(predicted, model.classes_[np.argmax(oracle, axis=1)])
    # The test has teeth only if ignoring the priors would change answers: here it changes many.
    by_likelihood = model.classes_[np.argmax(loglik, axis=1)]
    assert np.mean(by_likelihood != predicted) > 0.05


def test_posteriors_approach_the_generating_distribution(model, data):
    # Independent of any fit: the true posterior of two unit Gaussians with a 9:1 prior.
    _, _, X_test, _ = data
    true_joint = np.column_stack([np.log(COUNTS[c] / 10000) + multivariate_normal(MEANS[c], np.eye(2)).logpdf(X_test)
                                  for c in (0, 1)])
    true_posterior = np.exp(true_joint - logsumexp(true_joint, axis=1, keepdims=True))
    error = np.abs(model.predict_proba(X_test)[:, 1] - true_posterior[:, 1])
    # estimation error of 1,000 rare-class samples, largest in the far tails
    assert np.mean(error) < 0.01 and np.quantile(error, 0.99) < 0.05


def test_bayes_rule_beats_the_likelihood_rule_on_skewed_data(model, data):
    # Maximum posterior minimises the expected error; maximum likelihood alone does measurably worse here.
    X, y, X_test, y_test = data
    _, loglik = _oracle_log_posterior(model, X, y, X_test)
    posterior_error = np.mean(model.predict(X_test) != y_test)
    likelihood_error = np.mean(model.classes_[np.argmax(loglik, axis=1)] != y_test)
    assert posterior_error < likelihood_error - 0.03


def test_uniform_and_given_priors_enter_bayes_rule(data):
    X, y, X_test, _ = data
    uniform = SaliencyGMMClassifier(n_components=1, priors="uniform", random_state=0).fit(X, y)
    oracle, loglik = _oracle_log_posterior(uniform, X, y, X_test, priors="uniform")
    np.testing.assert_allclose(uniform.predict_log_proba(X_test), oracle, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(uniform.predict(X_test), uniform.classes_[np.argmax(loglik, axis=1)])
    given = SaliencyGMMClassifier(n_components=1, priors={0: 1.0, 1: 99.0}, random_state=0).fit(X, y)
    np.testing.assert_allclose(given.class_log_prior_, np.log([0.01, 0.99]), rtol=0, atol=1e-15)
    # with 99:1 for the rare class nearly everything is called rare
    assert np.mean(given.predict(X_test) == 1) > 0.8


def test_rejection_uses_the_best_class_likelihood(model, data):
    X, y, X_test, _ = data
    _, loglik = _oracle_log_posterior(model, X, y, X_test)
    best = loglik.max(axis=1)
    np.testing.assert_allclose(model.score_samples(X_test), best, rtol=0, atol=1e-9)
    threshold = float(np.quantile(best, 0.2))
    rejecting = SaliencyGMMClassifier(n_components=1, reject_threshold=threshold, unknown_label=-1,
                                      random_state=0).fit(X, y)
    labels = rejecting.predict(X_test)
    np.testing.assert_array_equal(labels == -1, best < threshold)
    kept = best >= threshold
    np.testing.assert_array_equal(labels[kept], model.predict(X_test)[kept])


def test_nan_rows_are_unknown_and_do_not_disturb_the_others(model, data):
    _, _, X_test, _ = data
    X_nan = X_test[:50].copy()
    X_nan[::7, 1] = np.nan
    labels = model.predict(X_nan)
    proba = model.predict_proba(X_nan)
    bad = np.isnan(X_nan).any(axis=1)
    assert np.all(labels[bad] == 7) and np.isnan(proba[bad]).all()
    np.testing.assert_array_equal(labels[~bad], model.predict(X_test[:50][~bad]))
    np.testing.assert_allclose(proba[~bad].sum(axis=1), 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("covariance_type", ["full", "diag", "tied", "spherical"])
def test_block_loglik_matches_scikit_learn_for_every_covariance_type(covariance_type, data):
    X, y, X_test, _ = data
    model = SaliencyGMMClassifier(n_components=3, covariance_type=covariance_type, random_state=0).fit(X, y)
    _, loglik = _oracle_log_posterior(model, X, y, X_test)
    np.testing.assert_allclose(model.score_samples(X_test), loglik.max(axis=1), rtol=0, atol=1e-9)


def test_uniform_priors_are_one_over_the_number_of_classes(data):
    X, y, _, _ = data
    uniform = SaliencyGMMClassifier(n_components=1, priors="uniform", random_state=0).fit(X, y)
    np.testing.assert_allclose(uniform.class_log_prior_, np.log([0.5, 0.5]), rtol=0, atol=1e-15)
    empirical = SaliencyGMMClassifier(n_components=1, random_state=0).fit(X, y)
    np.testing.assert_allclose(empirical.class_log_prior_, np.log([0.9, 0.1]), rtol=0, atol=1e-15)


@pytest.mark.parametrize("priors", [{0: 0.0, 1: 1.0}, {0: -1.0, 1: 2.0}, {0: np.inf, 1: 1.0}, {0: np.nan, 1: 1.0}])
def test_priors_must_be_positive_finite_numbers(data, priors):
    X, y, _, _ = data
    with pytest.raises(InputError, match="priors must be positive"):
        SaliencyGMMClassifier(n_components=1, priors=priors).fit(X[::20], y[::20])


def test_a_sample_exactly_at_the_rejection_threshold_is_kept(model, data):
    X, y, X_test, _ = data
    at = float(model.score_samples(X_test[:1])[0])
    rejecting = SaliencyGMMClassifier(n_components=1, reject_threshold=at, unknown_label=-1, random_state=0).fit(X, y)
    # "below reject_threshold" is rejected; the threshold itself is not below it
    assert rejecting.predict(X_test[:1])[0] == model.predict(X_test[:1])[0]
    assert rejecting.predict(X_test[:1] * 0 + 50.0)[0] == -1


@pytest.mark.parametrize("covariance_type", ["full", "diag", "tied", "spherical"])
def test_all_nan_rows_are_unknown_for_every_covariance_type(data, covariance_type):
    X, y, _, _ = data
    model = SaliencyGMMClassifier(n_components=2, covariance_type=covariance_type, random_state=0).fit(X, y)
    labels = model.predict(np.full((3, 2), np.nan))
    np.testing.assert_array_equal(labels, [7, 7, 7])
    assert np.isnan(model.predict_proba(np.full((3, 2), np.nan))).all()


@pytest.mark.parametrize("covariance_type", ["full", "diag", "tied", "spherical"])
def test_every_class_and_component_enters_the_scores_in_many_dimensions(covariance_type):
    """Six correlated features, three classes of three components, rows over several blocks (the scores are
    one matrix product per block of 2048 rows): every class's log-likelihood, not only the best, equals
    scikit-learn's, and the posteriors do not depend on the number of threads."""
    rng = np.random.default_rng(11)
    mixing = rng.normal(size=(6, 6))
    X = np.vstack([rng.normal(c, 1.0, (900, 6)) @ mixing for c in (-1.5, 0.0, 2.0)])
    y = np.repeat([3, 4, 6], 900)
    X_test = rng.normal(0.0, 2.0, (9000, 6)) @ mixing
    X_test[5000, 2] = np.nan
    model = SaliencyGMMClassifier(n_components=3, covariance_type=covariance_type, random_state=0,
                                  n_jobs=1).fit(X, y)
    oracle, loglik = _oracle_log_posterior(model, X, y, np.nan_to_num(X_test))
    finite = np.isfinite(X_test).all(axis=1)
    np.testing.assert_allclose(model.predict_log_proba(X_test)[finite], oracle[finite], rtol=0, atol=1e-9)
    threaded = SaliencyGMMClassifier(**{**model.get_params(), "n_jobs": 2}).fit(X, y)
    labels, posteriors, _, familiarity = threaded.predict_with_rejection(X_test)
    np.testing.assert_allclose(familiarity[finite], loglik[finite].max(axis=1), rtol=0, atol=1e-9)
    np.testing.assert_allclose(posteriors[finite], np.exp(oracle[finite]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(posteriors, model.predict_proba(X_test))
    np.testing.assert_array_equal(labels[finite], model.classes_[np.argmax(oracle[finite], axis=1)])
    assert labels[5000] == 7 and np.isnan(posteriors[5000]).all()


def test_n_jobs_must_be_a_positive_int(data):
    X, y, _, _ = data
    with pytest.raises(InputError, match="n_jobs"):
        SaliencyGMMClassifier(n_components=1, n_jobs=0).fit(X, y)


def test_the_scores_exponential_is_accurate_to_a_few_ulps():
    """The compiled exp the component sums use: within 2 ulp of NumPy's from −700 to 700 (the scores it gets are
    ≤ 0), including exact powers of two and zero; below −700 it stops at exp(−700)."""
    from terrain_rl.classify._gmm_kernels import _exp_kernel

    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-700, 0, 20000), rng.uniform(-1, 1, 5000), rng.uniform(0, 700, 2000),
                        np.log(2.0) * np.arange(-1000, 1001), [0.0, -700.0, 700.0]]).reshape(-1, 1)
    x = x[np.all(np.abs(x) <= 700, axis=1)]
    got = x.copy()
    _exp_kernel(got, np.empty_like(got))
    want = np.exp(x)
    assert np.max(np.abs(got - want) / want) <= 2 * np.finfo(float).eps  # measured 1.4 ulp
    below = np.array([[-701.0, -745.0, -1e300, -np.inf]])
    _exp_kernel(below, np.empty_like(below))
    np.testing.assert_array_equal(below, np.exp(-700.0))


@pytest.mark.parametrize("covariance_type, terms", [("diag", 2 * 2 + 1), ("spherical", 2 * 2 + 1),
                                                    ("full", 3 * 4 // 2), ("tied", 3 * 4 // 2)])
def test_diagonal_precisions_take_the_squares_only_path(covariance_type, terms, data):
    """A model whose precisions are all diagonal is scored on [z_i², z, 1] (2d + 1 terms), the others on every
    product of z extended by a 1 ((d + 1)(d + 2) / 2 terms): the shortcut is taken exactly when it is exact."""
    from terrain_rl.classify._gmm_kernels import quadratic_bank

    X, y, _, _ = data
    model = SaliencyGMMClassifier(n_components=2, covariance_type=covariance_type, random_state=0).fit(X, y)
    bank = quadratic_bank(model.mixtures_)
    assert bank.weights.shape[1] == terms and bank.full == (covariance_type in ("full", "tied"))


def test_samples_far_from_every_class_keep_exact_log_likelihoods(model, data):
    """Rejection compares log-likelihoods of samples far from everything seen: thousands of units below zero,
    where exp underflows unless each class is shifted by its own best component. They still equal
    scikit-learn's."""
    X, y, _, _ = data
    far = np.array([[60.0, -45.0], [-80.0, 90.0], [300.0, 0.0]])
    _, loglik = _oracle_log_posterior(model, X, y, far)
    assert loglik.max() < -700  # past where a plain exp of the scores would give 0
    np.testing.assert_allclose(model.score_samples(far), loglik.max(axis=1), rtol=1e-12)
    mixture3 = SaliencyGMMClassifier(n_components=3, random_state=0).fit(X, y)
    _, loglik3 = _oracle_log_posterior(mixture3, X, y, far)
    np.testing.assert_allclose(mixture3.score_samples(far), loglik3.max(axis=1), rtol=1e-12)


def test_a_tie_between_classes_goes_to_the_first_as_numpys_argmax(rng):
    """Two classes fitted on the same samples have the same mixture and prior, so every joint ties: the label
    is the first class, as ``np.argmax`` of the posteriors (and scikit-learn) would pick."""
    X = rng.normal(size=(300, 3))
    model = SaliencyGMMClassifier(n_components=1, random_state=0).fit(np.vstack([X, X]), np.repeat([4, 2], 300))
    probe = rng.normal(size=(50, 3))
    proba = model.predict_proba(probe)
    np.testing.assert_array_equal(proba[:, 0], proba[:, 1])
    np.testing.assert_array_equal(model.predict(probe), np.full(50, model.classes_[0]))
