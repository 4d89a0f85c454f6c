"""Every point of a cloud labelled by a point model: the features the model was fitted on, rebuilt from its
feature names, then its calibrated probabilities and reject option, in chunks (``terrain-rl classify``)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

#: Points predicted per chunk (and per step of a progress bar).
CHUNK = 100_000


def feature_maker(model):
    """(the feature function, its radii, its nearest-neighbour counts) that built the columns ``model`` was fitted
    on, from their names: ``make(points, radii, k)`` rebuilds them."""
    from .datasets import (
        CONTEXT_COLUMNS,
        NEIGHBOUR_COUNT_FEATURES,
        context_features,
        las_features,
        multiscale_features,
        saliency_features,
    )

    names = getattr(model, "feature_set_", None)
    if not names:
        raise InputError("this model records no feature names, so the features it needs are unknown; refit it on "
                         "a FeatureTable")
    if not all("@" in n or n == "log1p_height_above_ground" or n in CONTEXT_COLUMNS for n in names):
        raise InputError(f"this is not a point model (its features are {', '.join(names[:4])} …); a cell model "
                         "labels cost-map cells: terrain-rl costmap, or build_costmap(method=...)")
    labels = {n.split("@")[1] for n in names if "@" in n}
    k = tuple(sorted(int(label[1:]) for label in labels if label.startswith("k")))
    scales = tuple(sorted(float(label) for label in labels if not label.startswith("k")))
    if CONTEXT_COLUMNS[0] in names:
        make = context_features
    elif any(n.startswith("log1p_neighbors@") for n in names):
        make = multiscale_features
    elif any(n.startswith("linear@") for n in names):
        make = saliency_features
    else:
        make = las_features
    if make in NEIGHBOUR_COUNT_FEATURES:
        return make, scales, k
    if k:
        raise InputError(f"this model's features ({', '.join(names[:4])} …) mix nearest-neighbour scales into a "
                         "feature set that has none; it was not fitted on terrain_rl's point features")
    return (lambda points, radii, _k: make(points, radii)), scales, k


def label_points(model, points, *, on_chunk=None) -> tuple[np.ndarray, np.ndarray]:
    """(labels as class names, "unknown" where rejected or undefined; probabilities (N, classes) float32).
    ``on_chunk(n)`` is called after each chunk of ``n`` points (a progress bar)."""
    from ..features.table import FeatureTable
    from .boosted import BoostedTerrainClassifier
    from .contextual import ContextualPointClassifier

    make, scales, k = feature_maker(model)
    features = make(points, scales, k)
    if features.names != tuple(model.feature_set_):
        raise InputError(f"the features built for this model ({', '.join(features.names)}) are not the ones it was "
                         f"fitted on ({', '.join(model.feature_set_)})")
    n = len(points)
    if isinstance(model, ContextualPointClassifier):  # its second stage reads the whole cloud's first answers
        proba = model.predict_proba(points, features, on_chunk=on_chunk, chunk=CHUNK).astype(np.float32)
    else:
        proba = np.empty((n, len(model.classes_)), np.float32)
        for lo in range(0, n, CHUNK):
            hi = min(n, lo + CHUNK)
            proba[lo:hi] = model.predict_proba(FeatureTable(features.values[lo:hi], features.names))
            if on_chunk is not None:
                on_chunk(hi - lo)
    labels = np.asarray(model.classes_).astype(str).astype(object)[np.argmax(proba, axis=1)]
    threshold = getattr(model, "reject_threshold", None)
    if threshold is not None:
        labels[proba.max(axis=1) < threshold] = "unknown"
    if not isinstance(model, (BoostedTerrainClassifier, ContextualPointClassifier)):  # trees route a missing value
        labels[~np.isfinite(features.values).all(axis=1)] = "unknown"
    return labels.astype(str), proba


def save_labels(path, model, points, labels, proba) -> None:
    """The labels file ``terrain-rl classify`` writes: points, label, probability, classes."""
    from .._atomic import save_npz_atomic

    save_npz_atomic(path, {"points": points, "label": labels, "probability": proba,
                           "classes": np.asarray(model.classes_).astype(str)}, compressed=False)


def class_counts(labels) -> dict:
    return {str(c): int(k) for c, k in zip(*np.unique(labels, return_counts=True), strict=True)}
