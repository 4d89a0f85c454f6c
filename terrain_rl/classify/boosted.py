"""Gradient-boosted trees for terrain classes: scikit-learn's HistGradientBoostingClassifier, with temperature-
calibrated probabilities, a reject option, and trees exported to plain arrays (no pickle).

:class:`BoostedTerrainClassifier` fits a ``HistGradientBoostingClassifier`` on the training points, then copies
its trees (each node's feature, threshold, missing-value side, children and leaf value) into arrays; prediction
walks those arrays in compiled code, fitted or loaded alike, so a saved model predicts exactly what the fitted
one did. Probabilities are the softmax of the raw scores over a temperature fitted on a held-out part of the
training points (one number, by minimum log-loss; Guo et al. 2017), so a 0.9 means about 90 %.
"""

from __future__ import annotations

import json
import math

import numba
import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from .._atomic import save_npz_atomic
from .._threads import check_threads
from ..classes import TerrainClass
from ..errors import FileFormatError, InputError
from ._blocks import available_threads, run_in_blocks

BOOSTED_FORMAT = "terrain_rl.boosted_classifier"
BOOSTED_VERSION = 1


#: Bits of a packed node word that hold its feature column; the rest hold its first child's index.
_FEATURE_BITS = np.uint64(16)
_FEATURE_MASK = np.uint64((1 << 16) - 1)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _next(X, offset, node, packed, split):
    """One level down a packed tree: the first child when X's value is not above the split, the second when it
    is; a leaf (split +inf, its own first child) stays where it is."""
    word = packed[node]
    return (word >> _FEATURE_BITS) + np.uint64(X[offset + (word & _FEATURE_MASK)] > split[node])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def forest_raw_kernel(X, n, width, roots, tree_class, packed, split, leaf_value, baseline, out):
    """Raw scores: ``baseline`` plus, for every tree, the value of the leaf row i reaches, added to the tree's
    class, trees in order (so the sums are the fitted model's to the last bit).

    ``X`` is the flattened (n, width) block of rows and their negations (:func:`pack_forest`); the nodes are
    packed: a word of feature column and first child (the second is the next node), a split, a leaf value.
    Trees are the outer loop, so one tree's nodes stay in cache while a block of rows walks it, and eight rows
    walk it in lockstep, two levels between checks: their loads are independent, so the core overlaps them,
    and a leaf is its own child, so a row that arrived waits there without a test of its own. Eight chains
    keep every node and offset in registers (x86-64 has 16); four left the core waiting on loads (1.4× slower),
    and lanes held in an array (8 to 32 of them) spill to memory and are slower still.
    """
    for i in range(n):
        for k in range(baseline.shape[0]):
            out[i, k] = baseline[k]
    stride = np.uint64(width)
    for t in range(roots.shape[0]):
        root, c = roots[t], tree_class[t]
        i = 0
        while i + 8 <= n:
            o0 = np.uint64(i) * stride
            o1 = o0 + stride
            o2 = o1 + stride
            o3 = o2 + stride
            o4 = o3 + stride
            o5 = o4 + stride
            o6 = o5 + stride
            o7 = o6 + stride
            n0 = n1 = n2 = n3 = n4 = n5 = n6 = n7 = root
            while True:
                m0 = _next(X, o0, n0, packed, split)
                m1 = _next(X, o1, n1, packed, split)
                m2 = _next(X, o2, n2, packed, split)
                m3 = _next(X, o3, n3, packed, split)
                m4 = _next(X, o4, n4, packed, split)
                m5 = _next(X, o5, n5, packed, split)
                m6 = _next(X, o6, n6, packed, split)
                m7 = _next(X, o7, n7, packed, split)
                if ((m0 == n0) & (m1 == n1) & (m2 == n2) & (m3 == n3)
                        & (m4 == n4) & (m5 == n5) & (m6 == n6) & (m7 == n7)):
                    break
                n0 = _next(X, o0, m0, packed, split)
                n1 = _next(X, o1, m1, packed, split)
                n2 = _next(X, o2, m2, packed, split)
                n3 = _next(X, o3, m3, packed, split)
                n4 = _next(X, o4, m4, packed, split)
                n5 = _next(X, o5, m5, packed, split)
                n6 = _next(X, o6, m6, packed, split)
                n7 = _next(X, o7, m7, packed, split)
            out[i, c] += leaf_value[n0]
            out[i + 1, c] += leaf_value[n1]
            out[i + 2, c] += leaf_value[n2]
            out[i + 3, c] += leaf_value[n3]
            out[i + 4, c] += leaf_value[n4]
            out[i + 5, c] += leaf_value[n5]
            out[i + 6, c] += leaf_value[n6]
            out[i + 7, c] += leaf_value[n7]
            i += 8
        while i < n:
            o0 = np.uint64(i) * stride
            n0 = root
            m0 = _next(X, o0, n0, packed, split)
            while m0 != n0:
                n0 = m0
                m0 = _next(X, o0, n0, packed, split)
            out[i, c] += leaf_value[n0]
            i += 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _pack_kernel(starts, feature, threshold, flipped_threshold, missing_left, left, right, is_leaf, value,
                 n_features, packed, split, leaf_value, roots):
    """Lay each tree out breadth first with siblings side by side (see :func:`pack_forest`). Returns the
    number of nodes laid out, or −1 when a tree is not a tree (a child out of range or reached twice: a
    corrupt file, whose walk could loop for ever)."""
    size_max = 0
    for t in range(starts.size - 1):
        size_max = max(size_max, starts[t + 1] - starts[t])
    queue = np.empty(size_max, np.int64)
    new_index = np.empty(size_max, np.int64)
    reached = np.zeros(size_max, np.bool_)
    laid = 0
    for t in range(starts.size - 1):
        first, size = starts[t], starts[t + 1] - starts[t]
        reached[:size] = False
        reached[0] = True
        queue[0] = 0
        new_index[0] = laid
        roots[t] = laid
        laid += 1
        head, tail = 0, 1
        while head < tail:
            old = queue[head]
            head += 1
            me = new_index[old]
            g = first + old
            if is_leaf[g]:
                packed[me] = np.uint64(me) << _FEATURE_BITS
                split[me] = np.inf
                leaf_value[me] = value[g]
                continue
            a, b = left[g], right[g]
            if a < 0 or a >= size or b < 0 or b >= size or reached[a] or reached[b] or a == b:
                return -1
            reached[a] = True
            reached[b] = True
            if missing_left[g]:  # x > threshold goes right, NaN (never above) left: as laid out
                column, near, far, cut = feature[g], a, b, threshold[g]
            else:  # NaN goes right: test −x > −threshold⁺ (x ≤ threshold), children swapped; NaN fails it
                column, near, far, cut = feature[g] + n_features, b, a, flipped_threshold[g]
            new_index[near] = laid
            new_index[far] = laid + 1
            queue[tail] = near
            queue[tail + 1] = far
            tail += 2
            packed[me] = (np.uint64(laid) << _FEATURE_BITS) | np.uint64(column)
            split[me] = cut
            leaf_value[me] = 0.0
            laid += 2
    return laid


def pack_forest(forest: dict, n_features: int) -> tuple | None:
    """The exported forest (:data:`FOREST_ARRAYS`) of a model of ``n_features`` columns in the kernel's layout:
    (roots, tree_class, packed, split, leaf_value, baseline), or None if its trees are not trees.

    Each tree is laid out breadth first with a node's two children side by side, so the next node is the
    first child plus the comparison, and a leaf is its own first child with a split no value exceeds. A node
    whose missing values go right is turned round: it compares the negated column (:func:`forest_raw_rows`)
    with the negated next float above its threshold, −x > −t⁺ being x ≤ t, with its children swapped, and NaN
    fails every comparison, so it takes the far child either way round.
    """
    if 2 * n_features > int(_FEATURE_MASK) + 1:
        raise InputError(f"the boosted trees take at most {(int(_FEATURE_MASK) + 1) // 2} feature columns, "
                         f"this model has {n_features}")
    starts = forest["tree_start"]
    n_nodes = int(starts[-1])
    packed = np.empty(n_nodes, np.uint64)
    split = np.empty(n_nodes, np.float64)
    leaf_value = np.empty(n_nodes, np.float64)
    roots = np.empty(starts.size - 1, np.uint64)
    threshold = forest["threshold"]
    flipped = -np.nextafter(threshold, np.inf)
    laid = _pack_kernel(starts, forest["feature"], threshold, flipped, forest["missing_left"], forest["left"],
                        forest["right"], forest["is_leaf"], forest["value"], n_features, packed, split,
                        leaf_value, roots)
    if laid < 0:
        return None
    return (roots, forest["tree_class"].astype(np.uint64), packed[:laid], split[:laid], leaf_value[:laid],
            np.ascontiguousarray(forest["baseline"]))


#: Rows per block of the walk: a block's rows and their negations, 256 × 2 × the columns, stay in the core's L2
#: cache while every tree walks them (2,048 rows walked at 0.75 of the speed).
PREDICT_BLOCK_ROWS = 256

#: Pieces of work per thread: a thread takes a run of blocks in one compiled call (:func:`forest_raw_rows`), and a
#: few pieces each keep the threads level when one core is slower (the machine is shared).
PIECES_PER_THREAD = 4


@numba.njit(cache=True, nogil=True, error_model="numpy")
def forest_raw_rows(X, roots, tree_class, packed, split, leaf_value, baseline, out, no_value):
    """:func:`forest_raw_kernel` over the rows of ``X`` (n, columns), block by block: each block's rows and
    their negations (the columns the turned-round nodes of :func:`pack_forest` read) are laid side by side in
    one reused buffer, and ``no_value[i]`` says whether row i has no value at all (every column NaN). One call
    walks many blocks: with a Python call, an allocation and a future per 256-row block, two threads made 1.3×
    one thread's rows a second, this way 1.9×."""
    n, columns = X.shape
    block = np.empty(PREDICT_BLOCK_ROWS * 2 * columns)
    for start in range(0, n, PREDICT_BLOCK_ROWS):
        m = min(PREDICT_BLOCK_ROWS, n - start)
        for i in range(m):
            empty = True
            base = i * 2 * columns
            for f in range(columns):
                x = X[start + i, f]
                block[base + f] = x
                block[base + columns + f] = -x
                empty &= x != x
            no_value[start + i] = empty
        forest_raw_kernel(block, m, 2 * columns, roots, tree_class, packed, split, leaf_value, baseline,
                          out[start:start + m])


class BoostedTerrainClassifier(ClassifierMixin, BaseEstimator):
    """Histogram gradient-boosted trees with calibrated probabilities and a reject option.

    Args:
        max_iter, learning_rate, max_leaf_nodes, min_samples_leaf, l2_regularization: passed to
            ``HistGradientBoostingClassifier``.
        class_weight: ``None``, ``"balanced"`` (rare classes, e.g. wires, weigh as much as common ones) or a dict
            label → weight.
        calibration_fraction: share of the training points (per class, seeded) held out to fit the temperature;
            0 for none (temperature 1).
        reject_threshold: a calibrated probability below which ``predict`` returns ``unknown_label``; None
            never rejects.
        unknown_label: the label of rejected rows; None means ``TerrainClass.UNKNOWN`` (7) for integer labels
            and ``"unknown"`` for string labels.
        random_state: seeds the held-out split and the trees.
        n_jobs: threads that prediction walks blocks of rows on; None: every core this process may use (the
            result does not depend on it).

    Fitted attributes: ``classes_``, ``n_features_in_``, ``feature_set_`` (column names of a FeatureTable, or
    None), ``temperature_``, ``n_iter_``, the exported trees ``forest_`` (a dict of arrays, what is saved) and
    ``packed_forest_``, the same trees in the walk's layout (:func:`pack_forest`), laid out once, not per call.
    """

    def __init__(self, max_iter=200, learning_rate=0.1, max_leaf_nodes=31, min_samples_leaf=20,
                 l2_regularization=0.0, class_weight=None, calibration_fraction=0.1, reject_threshold=None,
                 unknown_label=None, random_state=None, n_jobs=None):
        self.max_iter = max_iter
        self.learning_rate = learning_rate
        self.max_leaf_nodes = max_leaf_nodes
        self.min_samples_leaf = min_samples_leaf
        self.l2_regularization = l2_regularization
        self.class_weight = class_weight
        self.calibration_fraction = calibration_fraction
        self.reject_threshold = reject_threshold
        self.unknown_label = unknown_label
        self.random_state = random_state
        self.n_jobs = n_jobs

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = True
        return tags

    def _check_params(self):
        check_threads(self.n_jobs, "n_jobs")
        if not 0.0 <= float(self.calibration_fraction) < 0.5:
            raise InputError(f"calibration_fraction must be in [0, 0.5), got {self.calibration_fraction!r}")
        if self.reject_threshold is not None and not 0.0 <= float(self.reject_threshold) <= 1.0:
            raise InputError(f"reject_threshold is a probability in [0, 1] or None, got {self.reject_threshold!r}")
        if self.class_weight is not None and self.class_weight != "balanced" and not isinstance(self.class_weight,
                                                                                                  dict):
            raise InputError(f"class_weight must be None, 'balanced' or a dict label → weight, got "
                             f"{self.class_weight!r}")

    def fit(self, X, y):
        """Fit the trees on all but a held-out part of each class, then the temperature on that part."""
        from sklearn.ensemble import HistGradientBoostingClassifier

        self._check_params()
        names = getattr(X, "feature_names", None)
        X, y = validate_data(self, X, y, ensure_all_finite="allow-nan")
        check_classification_targets(y)
        self.feature_set_ = None if names is None else tuple(str(n) for n in names)
        classes, y_index = np.unique(y, return_inverse=True)
        if classes.size < 2:
            raise InputError(f"fitting needs at least two classes, got one class ({classes[0]!r}) in {y.size} "
                             "samples: a classifier of one class has nothing to decide")
        self.classes_ = classes
        rng = np.random.default_rng(self.random_state if isinstance(self.random_state, (int, np.integer))
                                    else None)
        held = np.zeros(y.size, bool)
        if self.calibration_fraction > 0:
            for k in range(classes.size):
                members = np.nonzero(y_index == k)[0]
                take = int(round(members.size * self.calibration_fraction))
                if members.size - take >= 2 and take >= 1:
                    held[rng.choice(members, take, replace=False)] = True
        model = HistGradientBoostingClassifier(
            max_iter=self.max_iter, learning_rate=self.learning_rate, max_leaf_nodes=self.max_leaf_nodes,
            min_samples_leaf=self.min_samples_leaf, l2_regularization=self.l2_regularization,
            class_weight=self.class_weight, early_stopping=False, random_state=self.random_state)
        fit_rows = ~held if held.any() and np.unique(y_index[~held]).size == classes.size else np.ones(y.size, bool)
        fit_X = X[fit_rows]
        # a feature with no value in the training rows (a neighbourhood scale too small for a sparse survey) makes
        # scikit-learn's binning fail deep inside; as a constant column no tree splits on it, which is what an
        # empty feature deserves, and the trees are those of the other features alone
        empty = np.isnan(fit_X).all(axis=0)
        if empty.any():
            fit_X[:, empty] = 0.0
        model.fit(fit_X, y_index[fit_rows])
        if model.classes_.size != classes.size:
            raise InputError("a class lost all its points to the calibration split; lower calibration_fraction")
        self.forest_ = export_forest(model)
        self.packed_forest_ = pack_forest(self.forest_, self.n_features_in_)
        self.n_iter_ = int(model.n_iter_)
        self.temperature_ = 1.0
        if held.any() and fit_rows.sum() < y.size:
            self.temperature_ = fit_temperature(self._raw(X[held]), y_index[held])
        return self

    def _validated(self, X):
        check_is_fitted(self, "forest_")
        names = getattr(X, "feature_names", None)
        if self.feature_set_ is not None and names is not None and tuple(str(n) for n in names) != self.feature_set_:
            raise InputError(f"the features {list(names)} are not the ones this model was fitted on "
                             f"({list(self.feature_set_)}); build them with the same feature set")
        return validate_data(self, X, reset=False, ensure_all_finite="allow-nan")

    def _raw(self, X):
        return self._scores(X)[0]

    def _scores(self, X):
        """The raw scores of the rows of X, and which rows have no feature value at all."""
        packed = self.packed_forest_
        X = np.ascontiguousarray(X, dtype=np.float64)
        n = X.shape[0]
        out = np.empty((n, self.forest_["baseline"].size))
        no_value = np.empty(n, np.bool_)
        threads = available_threads() if self.n_jobs is None else int(self.n_jobs)
        blocks = -(-n // PREDICT_BLOCK_ROWS)
        piece = PREDICT_BLOCK_ROWS * max(1, -(-blocks // (threads * PIECES_PER_THREAD)))

        def run(rows):
            forest_raw_rows(X[rows], *packed, out[rows], no_value[rows])

        run_in_blocks(run, n, piece, threads)
        return out, no_value

    def decision_function(self, X):
        raw = self._raw(self._validated(X))
        return raw[:, 0] if raw.shape[1] == 1 else raw

    def predict_proba(self, X):
        """Calibrated class probabilities, (N, n_classes)."""
        return self._calibrated(self._validated(X))

    def _calibrated(self, X):
        return _probabilities(self._raw(X) / self.temperature_)

    def predict(self, X):
        """The most probable class; ``unknown_label`` for a row below ``reject_threshold`` and for a row with no
        feature value at all (a point without neighbours at any scale: the trees would answer with their prior,
        a guess about nothing, where the saliency GMM says unknown)."""
        X = self._validated(X)
        raw, rejected = self._scores(X)
        if self.reject_threshold is None:
            # the most probable class is the highest score: the softmax is monotone, so it is skipped (it took
            # a tenth of a large prediction's time)
            labels = self.classes_[(raw[:, 0] > 0).astype(np.intp) if raw.shape[1] == 1 else np.argmax(raw, axis=1)]
        else:
            proba = _probabilities(raw / self.temperature_)
            labels = self.classes_[np.argmax(proba, axis=1)]
            rejected |= proba.max(axis=1) < self.reject_threshold
        if not rejected.any():
            return labels
        unknown = self._unknown()
        out = labels.astype(object) if not isinstance(unknown, type(labels.flat[0])) else labels.copy()
        out[rejected] = unknown
        return out

    def _unknown(self):
        if self.unknown_label is not None:
            return self.unknown_label
        return "unknown" if self.classes_.dtype.kind in "UO" else int(TerrainClass.UNKNOWN)

    # -------------------------------------------------------------------------------------- persistence
    def save(self, path) -> None:
        """Write the model as ``.npz`` of plain arrays and a JSON header: no pickle, nothing that runs code."""
        header, arrays = self.to_record()
        save_npz_atomic(path, {"__format__": np.array(BOOSTED_FORMAT), "__version__": np.array(BOOSTED_VERSION),
                               "__header__": np.array(json.dumps(header)), **arrays})

    def to_record(self) -> tuple[dict, dict]:
        """(JSON-able header, arrays ``forest_<name>``): what :meth:`save` writes and :meth:`from_record` reads
        (a model of two stages stores each stage's record under its own prefix)."""
        check_is_fitted(self, "forest_")
        header = {"params": self.get_params(), "classes": self.classes_.tolist(),
                  "classes_kind": self.classes_.dtype.kind, "temperature": self.temperature_,
                  "n_features_in": int(self.n_features_in_), "n_iter": self.n_iter_,
                  "feature_set": None if self.feature_set_ is None else list(self.feature_set_)}
        return header, {f"forest_{name}": value for name, value in self.forest_.items()}

    @classmethod
    def load(cls, path) -> BoostedTerrainClassifier:
        """Read a model written by :meth:`save`; refuse any other file with a :class:`FileFormatError`."""
        from .._npz import CORRUPT_FILE_ERRORS, load_npz

        try:
            with load_npz(path) as data:
                files = set(data.files)
                if "__format__" not in files or str(data["__format__"]) != BOOSTED_FORMAT:
                    raise FileFormatError(f"{path}: not a terrain_rl boosted classifier (expected format "
                                          f"{BOOSTED_FORMAT})")
                version = int(data["__version__"])
                if version != BOOSTED_VERSION:
                    raise FileFormatError(f"{path}: boosted classifier format version {version}; this terrain_rl "
                                          f"reads version {BOOSTED_VERSION}")
                header = json.loads(str(data["__header__"]))
                forest = {name[len("forest_"):]: data[name] for name in files if name.startswith("forest_")}
        except FileFormatError:
            raise
        except CORRUPT_FILE_ERRORS as exc:
            raise FileFormatError(f"{path}: not a readable boosted classifier ({type(exc).__name__}: {exc})") \
                from exc
        return cls.from_record(header, forest, path)

    @classmethod
    def from_record(cls, header: dict, forest: dict, path) -> BoostedTerrainClassifier:
        """The model of a :meth:`to_record` header and its tree arrays (``forest`` without the prefix); a
        record that is incomplete or whose trees are inconsistent raises :class:`FileFormatError` naming
        ``path``."""
        missing = sorted(set(FOREST_ARRAYS) - set(forest))
        if missing:
            raise FileFormatError(f"{path}: the model lacks the tree arrays {', '.join(missing)}")
        try:
            model = cls(**header["params"])
            kind = header["classes_kind"]
            model.classes_ = np.asarray(header["classes"], dtype=np.int64 if kind in "iu" else
                                        (np.float64 if kind == "f" else None))
            if model.classes_.dtype.kind == "O":
                model.classes_ = model.classes_.astype(str)
            model.temperature_ = float(header["temperature"])
            model.n_features_in_ = int(header["n_features_in"])
            model.n_iter_ = int(header["n_iter"])
            model.feature_set_ = None if header["feature_set"] is None else tuple(header["feature_set"])
            model.forest_ = {name: np.ascontiguousarray(forest[name], dtype=dtype)
                             for name, dtype in FOREST_ARRAYS.items()}
        except (KeyError, TypeError, ValueError) as exc:
            raise FileFormatError(f"{path}: inconsistent boosted classifier header ({type(exc).__name__}: "
                                  f"{exc})") from exc
        model.packed_forest_ = _check_forest(model.forest_, model.n_features_in_, path)
        return model


#: The arrays of an exported forest and their dtypes.
FOREST_ARRAYS = {"tree_class": np.int64, "tree_start": np.int64, "feature": np.int64, "threshold": np.float64,
                 "missing_left": np.bool_, "left": np.int64, "right": np.int64, "is_leaf": np.bool_,
                 "value": np.float64, "baseline": np.float64}


def export_forest(model) -> dict:
    """A fitted ``HistGradientBoostingClassifier``'s trees as flat arrays (node indices relative to each tree's
    first node). Categorical splits are not used by terrain_rl's features, and refused."""
    nodes, tree_class, starts = [], [], [0]
    for per_iteration in model._predictors:
        for k, predictor in enumerate(per_iteration):
            if np.any(predictor.nodes["is_categorical"]):
                raise InputError("categorical splits cannot be exported; the features must be numeric")
            nodes.append(predictor.nodes)
            tree_class.append(k)
            starts.append(starts[-1] + len(predictor.nodes))
    all_nodes = np.concatenate(nodes)
    return {"tree_class": np.asarray(tree_class, np.int64), "tree_start": np.asarray(starts, np.int64),
            "feature": all_nodes["feature_idx"].astype(np.int64),
            "threshold": all_nodes["num_threshold"].astype(np.float64),
            "missing_left": all_nodes["missing_go_to_left"].astype(bool),
            "left": all_nodes["left"].astype(np.int64),
            "right": all_nodes["right"].astype(np.int64), "is_leaf": all_nodes["is_leaf"].astype(bool),
            "value": all_nodes["value"].astype(np.float64),
            "baseline": np.asarray(model._baseline_prediction, np.float64).reshape(-1)}


def _check_forest(forest: dict, n_features: int, path) -> tuple:
    """The forest in the walk's layout (:func:`pack_forest`); refuse one whose indices would walk outside its
    arrays, or whose walk could loop (a corrupt or hostile file)."""
    starts, n_nodes = forest["tree_start"], forest["feature"].size
    sizes = np.diff(starts)
    ok = starts.size >= 2 and starts[0] == 0 and starts[-1] == n_nodes and np.all(sizes > 0)
    ok = ok and all(forest[name].size == n_nodes for name in ("threshold", "missing_left", "left", "right",
                                                              "is_leaf", "value"))
    ok = ok and forest["tree_class"].size == sizes.size and np.all(forest["tree_class"] >= 0) \
        and np.all(forest["tree_class"] < forest["baseline"].size)
    if ok:
        tree_of = np.repeat(np.arange(sizes.size), sizes)
        inner = ~forest["is_leaf"]
        size_of = sizes[tree_of]
        ok = bool(np.all((forest["feature"][inner] >= 0) & (forest["feature"][inner] < n_features))
                  and np.all((forest["left"][inner] > 0) & (forest["left"][inner] < size_of[inner]))
                  and np.all((forest["right"][inner] > 0) & (forest["right"][inner] < size_of[inner])))
    packed = pack_forest(forest, n_features) if ok else None
    if packed is None:
        raise FileFormatError(f"{path}: the model's trees are inconsistent (indices out of range, or a node "
                              "reached twice); the file is corrupt or not written by terrain_rl")
    return packed


def _probabilities(raw: np.ndarray) -> np.ndarray:
    if raw.shape[1] == 1:  # binary: one score, the log-odds of the second class
        p1 = 1.0 / (1.0 + np.exp(-raw[:, 0]))
        return np.column_stack([1.0 - p1, p1])
    shifted = raw - raw.max(axis=1, keepdims=True)
    e = np.exp(shifted)
    return e / e.sum(axis=1, keepdims=True)


def fit_temperature(raw: np.ndarray, y_index: np.ndarray) -> float:
    """The temperature T > 0 minimising the log-loss of softmax(raw / T) on held-out rows."""
    from scipy.optimize import minimize_scalar

    def loss(log_t):
        p = _probabilities(raw / math.exp(log_t))
        return -float(np.mean(np.log(np.clip(p[np.arange(y_index.size), y_index], 1e-12, None))))

    result = minimize_scalar(loss, bounds=(-3.0, 3.0), method="bounded")
    return float(math.exp(result.x))
