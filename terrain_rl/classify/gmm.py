"""The EM/Bayesian saliency classifier: one Gaussian mixture per class, posteriors by Bayes' rule.

Vandapel et al. (2004) fit each terrain class's distribution of eigenvalue saliencies with EM and classify by
Bayes' rule; the paper names learned classification as its future work. Here each class c gets a
``sklearn.mixture.GaussianMixture`` p(x | c) on standardised features, and

    log P(c | x) = log p(x | c) + log π_c − logsumexp_c' (log p(x | c') + log π_c'),

all in log space, so a sample far from every class never underflows to 0/0. The best class log-likelihood
max_c log p(x | c) is the "familiarity" of a sample: below ``reject_threshold`` the prediction is the unknown
label, so a terrain unlike anything in training is not called safe.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.mixture import GaussianMixture
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from .._threads import check_threads
from ..classes import TerrainClass
from ..errors import InputError
from ._gmm_kernels import score

#: Largest number of mixture components tried per class by ``n_components="bic"``.
DEFAULT_MAX_COMPONENTS = 4


class PredictionWithRejection(NamedTuple):
    """What :meth:`SaliencyGMMClassifier.predict_with_rejection` returns (see there)."""

    labels: np.ndarray
    posteriors: np.ndarray
    rejected: np.ndarray
    familiarity: np.ndarray


def _feature_names_of(X):
    names = getattr(X, "feature_names", None)
    return None if names is None else tuple(str(n) for n in names)


class SaliencyGMMClassifier(ClassifierMixin, BaseEstimator):
    """Class-conditional Gaussian mixtures fitted by EM, classification by Bayes' rule in log space.

    Args:
        n_components: components per class: an int, or ``"bic"`` to choose 1 … ``max_components`` per class
            by the Bayesian information criterion (the search stops once two larger mixtures in a row score
            worse).
        covariance_type: ``GaussianMixture``'s ``"full"``, ``"tied"``, ``"diag"`` or ``"spherical"``.
        priors: ``"empirical"`` (class frequencies in training), ``"uniform"``, or a dict label → prior
            (normalised; every class needs one).
        reject_threshold: best-class log-likelihood (standardised feature space) below which ``predict``
            returns ``unknown_label``. None: never reject (unless ``reject_quantile`` is given).
        reject_quantile: instead of a fixed threshold, reject below this quantile (0 … 1) of the training
            samples' own best-class log-likelihood, e.g. 0.005.
        unknown_label: the label of rejected samples and of rows with NaN features; None means
            ``TerrainClass.UNKNOWN`` (7) for integer labels and ``"unknown"`` for string labels.
        max_components: upper limit for ``"bic"``.
        max_fit_samples: fit each class's mixture on at most this many of its samples (a seeded random
            subset; priors still count them all), which bounds EM's time on large classes. None: all.
        reg_covar: added to covariance diagonals (features are standardised, so this is relative).
        max_iter, n_init, random_state: passed to each ``GaussianMixture``.
        n_jobs: threads that prediction scores blocks of rows on; None: every core this process may use
            (prediction is one matrix product per block and a few compiled passes; results do not depend on
            the number of threads).

    Fitted attributes: ``classes_``, ``n_features_in_``, ``feature_set_`` (column names when fitted on a
    :class:`~terrain_rl.features.table.FeatureTable`, else None), ``mixtures_`` (one per class),
    ``n_components_`` (chosen per class), ``class_log_prior_``, ``mean_``/``scale_`` (standardisation),
    ``threshold_`` (the rejection threshold in use, or None), ``n_dropped_nan_`` (training rows dropped),
    ``n_iter_`` (the most EM iterations any class took).
    """

    def __init__(self, n_components="bic", covariance_type="full", priors="empirical", reject_threshold=None,
                 random_state=None, *, reject_quantile=None, unknown_label=None,
                 max_components=DEFAULT_MAX_COMPONENTS, max_fit_samples=None, reg_covar=1e-3, max_iter=200,
                 n_init=1, n_jobs=None):
        self.n_components = n_components
        self.covariance_type = covariance_type
        self.priors = priors
        self.reject_threshold = reject_threshold
        self.random_state = random_state
        self.reject_quantile = reject_quantile
        self.unknown_label = unknown_label
        self.max_components = max_components
        self.max_fit_samples = max_fit_samples
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.n_init = n_init
        self.n_jobs = n_jobs

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = True
        return tags

    # ----------------------------------------------------------------------------------------------- fitting
    def _check_params(self):
        if isinstance(self.n_components, str):
            if self.n_components != "bic":
                raise InputError(f'n_components must be a positive int or "bic", got {self.n_components!r}')
        elif int(self.n_components) != self.n_components or self.n_components < 1:
            raise InputError(f'n_components must be a positive int or "bic", got {self.n_components!r}')
        if self.covariance_type not in ("full", "tied", "diag", "spherical"):
            raise InputError(f"covariance_type must be full, tied, diag or spherical, got {self.covariance_type!r}")
        if int(self.max_components) != self.max_components or self.max_components < 1:
            raise InputError(f"max_components must be a positive int, got {self.max_components!r}")
        if self.max_fit_samples is not None and (int(self.max_fit_samples) != self.max_fit_samples
                                                 or self.max_fit_samples < 1):
            raise InputError(f"max_fit_samples must be a positive int or None, got {self.max_fit_samples!r}")
        if self.reject_threshold is not None and self.reject_quantile is not None:
            raise InputError("give reject_threshold or reject_quantile, not both")
        if self.reject_threshold is not None and not np.isfinite(self.reject_threshold):
            raise InputError(f"reject_threshold must be a finite log-likelihood, got {self.reject_threshold}")
        if self.reject_quantile is not None and not 0 < self.reject_quantile < 1:
            raise InputError(f"reject_quantile must be in (0, 1), got {self.reject_quantile}")
        check_threads(self.n_jobs, "n_jobs")

    def fit(self, X, y):
        """Fit one Gaussian mixture per class by EM. Rows with NaN features are dropped (with a warning).

        Raises :class:`InputError` for a single class, a class with fewer samples than components, all-NaN
        features, or priors that do not match the classes.
        """
        self._check_params()
        names = _feature_names_of(X)
        X, y = validate_data(self, X, y, ensure_all_finite="allow-nan", dtype=np.float64)
        check_classification_targets(y)
        keep = np.isfinite(X).all(axis=1)
        dropped = int(X.shape[0] - np.count_nonzero(keep))
        if dropped == X.shape[0]:
            raise InputError(f"all {dropped} training samples have NaN features: there is nothing to fit; "
                             "check the neighbourhood radius (too few neighbours give NaN features)")
        if dropped:
            warnings.warn(f"dropped {dropped} of {X.shape[0]} training samples with NaN features", stacklevel=2)
        X, y = X[keep], y[keep]
        classes, y_index, counts = np.unique(y, return_inverse=True, return_counts=True)
        if classes.size < 2:
            raise InputError(f"fitting needs at least two classes, got one class ({classes[0]!r}) in "
                             f"{y.size} samples: a classifier of one class has nothing to decide")
        # a Gaussian needs two samples to spread over, a mixture of k components k of them
        least = 2 if isinstance(self.n_components, str) else max(2, self.n_components)
        small = [(c, int(n)) for c, n in zip(classes, counts, strict=True) if n < least]
        if small:
            listed = ", ".join(f"{c.item() if isinstance(c, np.generic) else c!r}: {n}" for c, n in small)
            remedy = ("label more samples of them, or leave them out" if isinstance(self.n_components, str)
                      else "lower n_components, use 'bic', or label more samples of them")
            raise InputError(f"n_components={self.n_components!r} needs at least {least} training samples per class "
                             f"(a Gaussian needs two to spread over); these classes have fewer ({listed}); "
                             f"{remedy}")
        self.classes_ = classes
        self.feature_set_ = names
        self.n_dropped_nan_ = dropped
        self.mean_ = X.mean(axis=0)
        scale = X.std(axis=0)
        self.scale_ = np.where(scale > 0, scale, 1.0)
        Z = (X - self.mean_) / self.scale_
        self.class_log_prior_ = self._log_priors(classes, counts)
        self.mixtures_ = []
        self.n_components_ = []
        subsample = np.random.default_rng(self.random_state if isinstance(self.random_state, (int, np.integer))
                                          else None)
        for index in range(classes.size):
            rows = np.flatnonzero(y_index == index)
            if self.max_fit_samples is not None and rows.size > self.max_fit_samples:
                rows = np.sort(subsample.choice(rows, size=int(self.max_fit_samples), replace=False))
            mixture = self._fit_class(Z[rows])
            self.mixtures_.append(mixture)
            self.n_components_.append(int(mixture.n_components))
        self.n_iter_ = max(int(mixture.n_iter_) for mixture in self.mixtures_)
        self.threshold_ = None
        if self.reject_threshold is not None:
            self.threshold_ = float(self.reject_threshold)
        elif self.reject_quantile is not None:
            self.threshold_ = float(np.quantile(self._best_class_loglik(self._class_loglik(Z)),
                                                self.reject_quantile))
        return self

    def _log_priors(self, classes, counts):
        if isinstance(self.priors, str):
            if self.priors == "empirical":
                prior = counts / counts.sum()
            elif self.priors == "uniform":
                prior = np.full(classes.size, 1.0 / classes.size)
            else:
                raise InputError(f'priors must be "empirical", "uniform" or a dict label → prior, '
                                 f"got {self.priors!r}")
        elif isinstance(self.priors, dict):
            keyed = {self._label_key(k): float(v) for k, v in self.priors.items()}
            missing = [c for c in classes if self._label_key(c) not in keyed]
            if missing:
                raise InputError(f"priors has no entry for the classes {[str(c) for c in missing]}")
            prior = np.array([keyed[self._label_key(c)] for c in classes])
            if not np.all(np.isfinite(prior)) or np.any(prior <= 0):
                raise InputError(f"priors must be positive numbers, got {self.priors}")
            prior = prior / prior.sum()
        else:
            raise InputError(f'priors must be "empirical", "uniform" or a dict label → prior, got {self.priors!r}')
        return np.log(prior)

    @staticmethod
    def _label_key(label):
        value = label.item() if isinstance(label, np.generic) else label
        return str(int(value)) if isinstance(value, (int, np.integer)) else str(value)

    def _mixture(self, k):
        return GaussianMixture(n_components=k, covariance_type=self.covariance_type, reg_covar=self.reg_covar,
                               max_iter=self.max_iter, n_init=self.n_init, random_state=self.random_state)

    def _fit_class(self, Z):
        with warnings.catch_warnings():
            # A class of a few identical samples converges in one step; EM's warning says nothing useful.
            warnings.filterwarnings("ignore", message=".*did not converge.*")
            warnings.filterwarnings("ignore", message=".*Number of distinct clusters.*")
            if not isinstance(self.n_components, str):
                return self._mixture(int(self.n_components)).fit(Z)
            best, best_bic, worse = None, np.inf, 0
            for k in range(1, min(int(self.max_components), Z.shape[0]) + 1):
                mixture = self._mixture(k).fit(Z)
                bic = mixture.bic(Z)
                if bic < best_bic:
                    best, best_bic, worse = mixture, bic, 0
                else:
                    worse += 1
                    if worse == 2:  # BIC has turned: two larger mixtures in a row were worse
                        break
            return best

    # -------------------------------------------------------------------------------------------- prediction
    def _validated(self, X):
        check_is_fitted(self, "mixtures_")
        names = _feature_names_of(X)
        if self.feature_set_ is not None and names is not None and names != self.feature_set_:
            extra = [n for n in names if n not in self.feature_set_]
            absent = [n for n in self.feature_set_ if n not in names]
            detail = f"missing {absent}, unexpected {extra}" if (extra or absent) else "in another column order"
            raise InputError(f"this model was trained on the feature set {list(self.feature_set_)}; the input "
                             f"has a different one ({detail}); compute the features as in training")
        if self.feature_set_ is not None and np.ndim(X) == 2 and np.shape(X)[1] != len(self.feature_set_):
            raise InputError(f"this model was trained on {len(self.feature_set_)} features "
                             f"{list(self.feature_set_)}; the input has {np.shape(X)[1]} columns")
        X = validate_data(self, X, reset=False, ensure_all_finite="allow-nan", dtype=np.float64)
        return X

    def _class_loglik(self, Z):
        """log p(z | c) of standardised rows (all finite), shape (n, classes)."""
        return score(self.mixtures_, Z, np.zeros_like(self.mean_), np.ones_like(self.scale_),
                     threads=self.n_jobs).loglik

    @staticmethod
    def _best_class_loglik(loglik):
        return loglik.max(axis=1)

    def _scores(self, X, *, decide: bool):
        return score(self.mixtures_, X, self.mean_, self.scale_, self.class_log_prior_ if decide else None,
                     threads=self.n_jobs)

    def predict_log_proba(self, X):
        """log P(c | x), shape (n, classes); NaN rows for samples with NaN features."""
        X = self._validated(X)
        scores = self._scores(X, decide=False)
        finite = scores.finite
        joint = scores.loglik[finite] + self.class_log_prior_
        out = np.full((X.shape[0], self.classes_.size), np.nan)
        out[finite] = joint - _logsumexp_rows(joint)[:, None]
        return out

    def predict_proba(self, X):
        """P(c | x) by Bayes' rule, shape (n, classes); rows sum to 1 (NaN for samples with NaN features)."""
        return self._scores(self._validated(X), decide=True).posteriors

    def score_samples(self, X):
        """The best class log-likelihood max_c log p(x | c) (familiarity; rejection compares it)."""
        X = self._validated(X)
        scores = self._scores(X, decide=False)
        out = np.full(X.shape[0], np.nan)
        out[scores.finite] = self._best_class_loglik(scores.loglik[scores.finite])
        return out

    def predict(self, X):
        """The maximum-posterior class; ``unknown_label`` for rejected samples and NaN features."""
        return self.predict_with_rejection(X).labels

    def _unknown(self):
        if self.unknown_label is not None:
            return self.unknown_label
        return "unknown" if self.classes_.dtype.kind in "USO" else int(TerrainClass.UNKNOWN)

    def predict_with_rejection(self, X):
        """Labels, posteriors, the rejection and the familiarity of each sample, from one pass over the mixtures.

        What :meth:`predict`, :meth:`predict_proba` and :meth:`score_samples` return, together, plus which
        samples the rejection threshold turned into ``unknown_label``; the cost method
        (:class:`~terrain_rl.classify.costs.ClassifierCostMethod`) reads all four for a map's cells.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Feature rows, e.g. a :class:`~terrain_rl.features.table.FeatureTable` of the feature set the model
            was fitted on; rows with NaN features are allowed.

        Returns
        -------
        labels : ndarray of shape (n_samples,)
            As :meth:`predict`: the maximum-posterior class, ``unknown_label`` where rejected or where a
            feature is NaN.
        posteriors : ndarray of shape (n_samples, n_classes)
            As :meth:`predict_proba`: P(c | x) by Bayes' rule, columns in ``classes_`` order, rows summing to
            1; a rejected sample keeps its posteriors; NaN rows where a feature is NaN.
        rejected : ndarray of bool, shape (n_samples,)
            True where the familiarity is below ``threshold_``; all False when ``threshold_`` is None, and
            False where a feature is NaN (those samples are unknown without being rejected).
        familiarity : ndarray of shape (n_samples,)
            As :meth:`score_samples`: the best class log-likelihood max_c log p(x | c) in the standardised
            feature space; NaN where a feature is NaN.

        The four come back as a :class:`PredictionWithRejection` (a named tuple, so it unpacks as one).
        """
        X = self._validated(X)
        finite, _, proba, best, familiarity = self._scores(X, decide=True)
        rejected = np.zeros(X.shape[0], dtype=bool)
        if self.threshold_ is not None:
            rejected[finite] = familiarity[finite] < self.threshold_
        all_finite = bool(finite.all())
        if rejected.any() or not all_finite:
            # The unknown label joins the classes in one array, so labels keep a common dtype.
            choices = np.concatenate([self.classes_, np.asarray([self._unknown()])])
            pick = np.where(finite & ~rejected, best, self.classes_.size)
            labels = choices[pick]
        else:
            labels = self.classes_[best]
        return PredictionWithRejection(labels, proba, rejected, familiarity)

    # --------------------------------------------------------------------------------------- cost-map method
    def decide(self, features: dict) -> dict:
        """Use the fitted classifier as a ``build_costmap`` method with the default K10 cost table."""
        from .costs import ClassifierCostMethod

        return ClassifierCostMethod(self).decide(features)

    def describe(self) -> dict:
        from .costs import ClassifierCostMethod

        return ClassifierCostMethod(self).describe()


def _logsumexp_rows(a: np.ndarray) -> np.ndarray:
    """log Σ exp over axis 1 (finite inputs), without scipy's generic-array overhead."""
    top = a.max(axis=1)
    return top + np.log(np.exp(a - top[:, None]).sum(axis=1))
