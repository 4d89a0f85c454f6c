"""A point classifier that reads its neighbours' answers: two boosted stages over a cloud (auto-context).

Per-point features see a point's neighbourhood geometry, not what the neighbourhood *is*: a wire's points are
few and thin, and alone they look like the edge of a facade or a branch. :class:`ContextualPointClassifier`
answers twice (Tu and Bai's auto-context; stacked generalisation, Wolpert 1992). Stage 1 is a
:class:`~terrain_rl.classify.boosted.BoostedTerrainClassifier` on the point features. Stage 2 is another, on the
same features plus, for each point, stage 1's probabilities, their means over its nearest points
(:data:`CONTEXT_K`: 10 and 25) and each class's largest among them. Stage 2 must learn from stage-1 answers
like those it will meet on a new cloud, not from answers on points stage 1 was fitted on (those are near
perfect), so its training probabilities are out of fold: the training clouds fall in ``n_folds`` groups (by cloud
where there are that many, else by slabs of each cloud along its longer horizontal axis), and each group's
probabilities come from a stage 1 fitted on the other groups.

Unlike a scikit-learn estimator it takes the points' coordinates with their features (its context needs
neighbours), so ``fit``, ``predict_proba`` and ``predict`` take (points, features) pairs; its two stages are
BoostedTerrainClassifiers, each the estimator scikit-learn's checks hold. Saved as one ``.npz`` of both stages'
exported trees and a JSON header (:meth:`ContextualPointClassifier.save`), never pickle.

Measured on CMU Oakland part 2, three classes, leave one file out: see docs/results/oakland.md.
"""

from __future__ import annotations

import json

import numpy as np

from .._atomic import save_npz_atomic
from ..errors import FileFormatError, InputError
from ..features.table import FeatureTable
from .boosted import BoostedTerrainClassifier

CONTEXTUAL_FORMAT = "terrain_rl.contextual_point_classifier"
CONTEXTUAL_VERSION = 1
#: Nearest points (the point itself included) over which stage 2 reads stage 1's probabilities.
CONTEXT_K = (10, 25)
#: Points whose context is built at once (a bound on the (rows, k, classes) gather's memory).
_CONTEXT_CHUNK = 100_000


def context_names(classes, context_k=CONTEXT_K, max_of=None) -> tuple[str, ...]:
    """The names of the context columns stage 2 reads, after the point features; ``max_of``: the indices of the
    classes whose largest neighbour probability is read (None: every class)."""
    classes = [str(c) for c in classes]
    max_of = range(len(classes)) if max_of is None else max_of
    names = [f"stage1_p:{c}" for c in classes]
    for k in context_k:
        names += [f"stage1_mean@k{k}:{c}" for c in classes]
        names += [f"stage1_max@k{k}:{classes[i]}" for i in max_of]
    return tuple(names)


def neighbour_index(points, k: int) -> np.ndarray:
    """(N, min(k, N)) each point's nearest points of its cloud, itself first (exact, deterministic)."""
    from ..features._knn import knn_index

    points = np.asarray(points, dtype=np.float64)
    centred = np.ascontiguousarray(points - points.mean(axis=0))
    return knn_index(centred, k)


def context_columns(proba: np.ndarray, neighbours: np.ndarray, context_k=CONTEXT_K, max_of=None) -> np.ndarray:
    """The probabilities, then for each k their means over the k nearest points and the largest among them of the
    classes ``max_of`` (None: every class), as :func:`context_names` names them (a cloud smaller than k: over
    all its points)."""
    n, c = proba.shape
    max_of = np.arange(c) if max_of is None else np.asarray(max_of, np.intp)
    width = c + max_of.size
    out = np.empty((n, c + width * len(context_k)))
    out[:, :c] = proba
    for lo in range(0, n, _CONTEXT_CHUNK):
        hi = min(n, lo + _CONTEXT_CHUNK)
        for j, k in enumerate(context_k):
            around = proba[neighbours[lo:hi, :k]]
            base = c + width * j
            out[lo:hi, base:base + c] = around.mean(axis=1)
            out[lo:hi, base + c:base + width] = around[:, :, max_of].max(axis=1)
    return out


def subsample(y, size: int, how: str, seed) -> np.ndarray:
    """Sorted indices of ``size`` of the rows of ``y``, drawn with ``seed``: ``"uniform"`` over all rows, or
    ``"balanced"``: every class an equal share, a class smaller than its share kept whole and what it leaves over
    shared among the others (a rare class's few points are all kept, not a draw of them)."""
    rng = np.random.default_rng(seed)
    if how == "uniform":
        return np.sort(rng.choice(len(y), size, replace=False))
    classes, index, counts = np.unique(y, return_inverse=True, return_counts=True)
    quota, left, budget = {}, sorted(range(classes.size), key=lambda k: counts[k]), size
    for place, k in enumerate(left):
        share = budget // (len(left) - place)
        quota[k] = min(int(counts[k]), share)
        budget -= quota[k]
    picked = [rng.choice(np.flatnonzero(index == k), quota[k], replace=False) for k in range(classes.size)]
    return np.sort(np.concatenate(picked))


class ContextualPointClassifier:
    """Two boosted stages over a point cloud: stage 2 reads stage 1's answers at each point's neighbours.

    Args:
        stage_params: the parameters of both stages' BoostedTerrainClassifier (None: the shipped point models'
            recipe, :data:`~terrain_rl.classify.evaluate.POINT_MODEL_PARAMS`).
        context_k: nearest-point counts stage 2 reads stage 1's probabilities over.
        n_folds: groups the training clouds fall in for stage 2's out-of-fold probabilities (at least 2).
        max_train_points: largest number of labelled points each stage is fitted on (a seeded subsample, which
            bounds the fit's time and memory); None fits on all.
        subsample: how that subsample is drawn (:func:`subsample`): ``"uniform"`` or ``"balanced"`` (a rare
            class's points all kept; on Oakland it scored lower, see docs/results/oakland.md).
        context_max: whose largest probability among a point's neighbours stage 2 reads: the ``"rarest"`` class's
            (the class with the fewest labelled training points: wires among a city's points), or ``"all"``
            classes' (on Oakland no better than stage 1 alone, where the rarest class's alone was better).
        reject_threshold: a calibrated probability below which ``predict`` says ``"unknown"``; None never
            rejects.
        random_state: seeds the subsamples and both stages.

    Fitted attributes: ``classes_``, ``feature_set_`` (the point features' names, what stage 1 reads),
    ``first_`` and ``second_`` (the stages), ``fold_by_`` (``"cloud"`` or ``"slab"``: how the training points
    were grouped), ``max_of_`` (the indices of the classes whose neighbourhood maximum stage 2 reads).
    """

    def __init__(self, stage_params=None, context_k=CONTEXT_K, n_folds=3, max_train_points=150_000,
                 subsample="uniform", context_max="rarest", reject_threshold=None, random_state=0):
        self.stage_params = stage_params
        self.context_k = context_k
        self.n_folds = n_folds
        self.max_train_points = max_train_points
        self.subsample = subsample
        self.context_max = context_max
        self.reject_threshold = reject_threshold
        self.random_state = random_state

    def get_params(self, deep=False) -> dict:
        return {"stage_params": self.stage_params, "context_k": self.context_k, "n_folds": self.n_folds,
                "max_train_points": self.max_train_points, "subsample": self.subsample,
                "context_max": self.context_max, "reject_threshold": self.reject_threshold,
                "random_state": self.random_state}

    # ------------------------------------------------------------------------------------------ fitting
    def _stage(self, seed_offset: int) -> BoostedTerrainClassifier:
        from .evaluate import POINT_MODEL_PARAMS

        params = dict(POINT_MODEL_PARAMS if self.stage_params is None else self.stage_params)
        params.pop("random_state", None)
        return BoostedTerrainClassifier(**params, random_state=int(self.random_state) + seed_offset)

    def _fit_stage(self, x, y, names, seed):
        if self.max_train_points is not None and len(y) > self.max_train_points:
            keep = subsample(y, int(self.max_train_points), self.subsample, seed)
            x, y = x[keep], y[keep]
        return self._stage(seed[-1]).fit(FeatureTable(x, names), y)

    def _check_params(self):
        k = tuple(int(v) for v in self.context_k) if np.iterable(self.context_k) else ()
        if not k or any(v < 1 for v in k):
            raise InputError(f"context_k is a tuple of neighbour counts of at least 1, got {self.context_k!r}")
        if int(self.n_folds) < 2:
            raise InputError(f"n_folds must be at least 2 (stage 2 learns from out-of-fold answers), got "
                             f"{self.n_folds!r}")
        if self.max_train_points is not None and int(self.max_train_points) < 2:
            raise InputError(f"max_train_points must be at least 2 or None, got {self.max_train_points!r}")
        if self.reject_threshold is not None and not 0.0 <= float(self.reject_threshold) <= 1.0:
            raise InputError(f"reject_threshold is a probability in [0, 1] or None, got {self.reject_threshold!r}")
        if self.subsample not in ("balanced", "uniform"):
            raise InputError(f"subsample is 'balanced' or 'uniform', got {self.subsample!r}")
        if self.context_max not in ("all", "rarest"):
            raise InputError(f"context_max is 'all' or 'rarest', got {self.context_max!r}")
        return k

    def fit(self, points, features, labels, labelled=None):
        """Fit on labelled clouds: ``points``, ``features`` (FeatureTables of the same rows), ``labels`` (class
        names per point) and optionally ``labelled`` (which points count; the others are context only) are
        lists with one entry per cloud. Returns self."""
        context_k = self._check_params()
        points, features, labels = list(points), list(features), list(labels)
        labelled = [None] * len(points) if labelled is None else list(labelled)
        if not points or not len(points) == len(features) == len(labels) == len(labelled):
            raise InputError(f"give the same number of point arrays, feature tables and label arrays, one per "
                             f"cloud (got {len(points)}, {len(features)}, {len(labels)}, {len(labelled)})")
        names = self._check_clouds(points, features)
        labels = [np.asarray(y).astype(str) for y in labels]
        labelled = [np.ones(len(y), bool) if m is None else np.asarray(m, bool) for y, m in zip(labels, labelled,
                                                                                                 strict=True)]
        for p, y, m in zip(points, labels, labelled, strict=True):
            if y.shape != (len(p),) or m.shape != (len(p),):
                raise InputError(f"each cloud needs one label and one labelled flag per point ({len(p)}), got "
                                 f"{y.shape} and {m.shape}")
        folds, self.fold_by_ = self._folds(points)
        seed = int(self.random_state)
        x_all = np.concatenate([f.values[m] for f, m in zip(features, labelled, strict=True)])
        y_all = np.concatenate([y[m] for y, m in zip(labels, labelled, strict=True)])
        fold_all = np.concatenate([f[m] for f, m in zip(folds, labelled, strict=True)])
        classes = np.unique(y_all)
        if classes.size < 2:
            raise InputError(f"fitting needs at least two classes among the labelled points, got "
                             f"{classes.tolist()}")
        self.first_ = self._fit_stage(x_all, y_all, names, [seed, 0, 0])
        self.classes_ = self.first_.classes_
        counts = np.array([np.count_nonzero(y_all == c) for c in self.classes_])
        self.max_of_ = tuple(range(self.classes_.size)) if self.context_max == "all" else (int(np.argmin(counts)),)
        out_of_fold = [np.empty((len(p), self.classes_.size)) for p in points]
        for fold in range(int(self.n_folds)):
            rest = fold_all != fold
            if np.unique(y_all[rest]).size < self.classes_.size:
                missing = sorted(set(self.classes_) - set(np.unique(y_all[rest])))
                raise InputError(f"the training points outside fold {fold} have no {', '.join(missing)} points, "
                                 "so stage 2 cannot learn from out-of-fold answers; give more clouds with every "
                                 "class, or fewer folds (n_folds)")
            model = self._fit_stage(x_all[rest], y_all[rest], names, [seed, 1, fold])
            for f, cloud_folds, oof in zip(features, folds, out_of_fold, strict=True):
                here = cloud_folds == fold
                if here.any():
                    oof[here] = model.predict_proba(FeatureTable(f.values[here], names))
        stage2 = [np.hstack([f.values[m], context_columns(oof, neighbour_index(p, max(context_k)), context_k,
                                                          self.max_of_)[m]])
                  for p, f, m, oof in zip(points, features, labelled, out_of_fold, strict=True)]
        self.feature_set_ = names
        self.second_ = self._fit_stage(np.concatenate(stage2), y_all,
                                       names + context_names(self.classes_, context_k, self.max_of_), [seed, 2, 0])
        return self

    def _check_clouds(self, points, features) -> tuple[str, ...]:
        names = None
        for i, (p, f) in enumerate(zip(points, features, strict=True)):
            p = np.asarray(p)
            if p.ndim != 2 or p.shape[1] != 3 or not np.isfinite(p).all():
                raise InputError(f"cloud {i}: points must be a finite (N, 3) array, got shape {p.shape}"
                                 + ("" if p.ndim != 2 or p.shape[1] != 3 else " with NaN or inf"))
            if not isinstance(f, FeatureTable) or len(f) != len(p):
                raise InputError(f"cloud {i}: give a FeatureTable with one row per point ({len(p)})")
            if names is None:
                names = f.names
            elif f.names != names:
                raise InputError(f"cloud {i}'s features ({', '.join(f.names[:3])} …) are not cloud 0's "
                                 f"({', '.join(names[:3])} …); build every cloud's with the same feature set")
        return names

    def _folds(self, points) -> tuple[list[np.ndarray], str]:
        """Each point's fold: its cloud's index mod n_folds where there are as many clouds as folds, else its
        slab (equal-count bands along the cloud's longer horizontal axis)."""
        n_folds = int(self.n_folds)
        if len(points) >= n_folds:
            return [np.full(len(p), i % n_folds) for i, p in enumerate(points)], "cloud"
        folds = []
        for p in points:
            p = np.asarray(p, dtype=np.float64)
            axis = int(np.argmax(np.ptp(p[:, :2], axis=0)))
            rank = np.empty(len(p), np.int64)
            rank[np.argsort(p[:, axis], kind="stable")] = np.arange(len(p))
            folds.append(rank * n_folds // max(1, len(p)))
        return folds, "slab"

    # --------------------------------------------------------------------------------------- prediction
    def _validated(self, points, features) -> FeatureTable:
        if not hasattr(self, "second_"):
            raise InputError("the classifier is not fitted: fit it (or load a saved one) before predicting")
        points = np.asarray(points)
        if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
            raise InputError(f"points must be a finite (N, 3) array, got shape {points.shape}")
        if not isinstance(features, FeatureTable) or len(features) != len(points):
            raise InputError(f"give a FeatureTable with one row per point ({len(points)})")
        if features.names != self.feature_set_:
            raise InputError(f"the features {list(features.names)[:4]} … are not the ones this model was fitted on "
                             f"({list(self.feature_set_)[:4]} …); build them with the same feature set")
        return features

    def predict_proba(self, points, features, *, on_chunk=None, chunk: int = 100_000) -> np.ndarray:
        """Stage 2's calibrated probabilities (N, n_classes) for one cloud's points and features.
        ``on_chunk(n)`` reports progress: the points' two stages each count half of them."""
        features = self._validated(points, features)
        n = len(features)
        first = np.empty((n, self.classes_.size))
        for lo in range(0, n, chunk):
            hi = min(n, lo + chunk)
            first[lo:hi] = self.first_.predict_proba(FeatureTable(features.values[lo:hi], features.names))
            if on_chunk is not None:
                on_chunk((hi - lo) // 2)
        context_k = tuple(int(k) for k in self.context_k)
        context = context_columns(first, neighbour_index(points, max(context_k)), context_k, self.max_of_)
        names = self.second_.feature_set_
        proba = np.empty_like(first)
        for lo in range(0, n, chunk):
            hi = min(n, lo + chunk)
            proba[lo:hi] = self.second_.predict_proba(FeatureTable(np.hstack([features.values[lo:hi],
                                                                              context[lo:hi]]), names))
            if on_chunk is not None:
                on_chunk((hi - lo) - (hi - lo) // 2)
        return proba

    def predict(self, points, features) -> np.ndarray:
        """The most probable class per point; ``"unknown"`` below ``reject_threshold``."""
        proba = self.predict_proba(points, features)
        labels = self.classes_.astype(str).astype(object)[np.argmax(proba, axis=1)]
        if self.reject_threshold is not None:
            labels[proba.max(axis=1) < float(self.reject_threshold)] = "unknown"
        return labels.astype(str)

    # -------------------------------------------------------------------------------------- persistence
    def save(self, path) -> None:
        """One ``.npz``: both stages' tree arrays (``first/…``, ``second/…``) and a JSON header; no pickle."""
        if not hasattr(self, "second_"):
            raise InputError("the classifier is not fitted: fit it before saving")
        header = {"params": {**self.get_params(), "context_k": [int(k) for k in self.context_k]},
                  "classes": self.classes_.astype(str).tolist(), "feature_set": list(self.feature_set_),
                  "fold_by": self.fold_by_, "max_of": [int(i) for i in self.max_of_], "stages": {}}
        arrays = {}
        for stage in ("first", "second"):
            record, forest = getattr(self, f"{stage}_").to_record()
            header["stages"][stage] = record
            arrays.update({f"{stage}/{name}": value for name, value in forest.items()})
        save_npz_atomic(path, {"__format__": np.array(CONTEXTUAL_FORMAT),
                               "__version__": np.array(CONTEXTUAL_VERSION),
                               "__header__": np.array(json.dumps(header)), **arrays})

    @classmethod
    def load(cls, path) -> ContextualPointClassifier:
        """Read a model written by :meth:`save`; any other file raises :class:`FileFormatError`."""
        from .._npz import read_versioned_npz

        with read_versioned_npz(path, format_key="__format__", version_key="__version__",
                                expected_format=CONTEXTUAL_FORMAT, max_version=CONTEXTUAL_VERSION,
                                kind="contextual point classifier", writer="ContextualPointClassifier.save") as data:
            header = json.loads(str(data["__header__"]))
            arrays = {name: data[name] for name in data.files if "/" in name}
        try:
            params = dict(header["params"])
            params["context_k"] = tuple(int(k) for k in params["context_k"])
            model = cls(**params)
            model._check_params()
            stages = {}
            for stage in ("first", "second"):
                prefix = f"{stage}/forest_"
                forest = {name[len(prefix):]: value for name, value in arrays.items() if name.startswith(prefix)}
                stages[stage] = BoostedTerrainClassifier.from_record(header["stages"][stage], forest, path)
            model.first_, model.second_ = stages["first"], stages["second"]
            model.classes_ = model.first_.classes_
            model.feature_set_ = tuple(header["feature_set"])
            model.fold_by_ = str(header["fold_by"])
            model.max_of_ = tuple(int(i) for i in header["max_of"])
            if not all(0 <= i < model.classes_.size for i in model.max_of_):
                raise ValueError(f"class indices {model.max_of_} out of range")
        except FileFormatError:
            raise
        except (KeyError, TypeError, ValueError, InputError) as exc:
            raise FileFormatError(f"{path}: inconsistent contextual classifier header ({type(exc).__name__}: "
                                  f"{exc})") from exc
        expected = model.feature_set_ + context_names(model.classes_, model.context_k, model.max_of_)
        if (model.first_.feature_set_ != model.feature_set_ or model.second_.feature_set_ != expected
                or not np.array_equal(model.second_.classes_, model.classes_)):
            raise FileFormatError(f"{path}: the two stages' features or classes do not fit together; the file is "
                                  "corrupt or not written by terrain_rl")
        return model
