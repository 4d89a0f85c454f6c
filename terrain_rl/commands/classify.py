"""``terrain-rl classify INPUT -o labels.npz --model MODEL``: every point of a cloud labelled by a point model."""

from __future__ import annotations

import time

from ._common import add_cloud_arguments, check_output

#: Points predicted per step of the progress bar.
CHUNK = 100_000


def add_parser(subparsers):
    p = subparsers.add_parser(
        "classify", help="label every point of a cloud with a trained point classifier",
        description="Label the points of a cloud (any format terrain-rl reads) with a point model: a shipped one "
                    "by name (oakland-3class, oakland-5class) or a .npz written by save_model. The model's own "
                    "feature names say which features at which radii it needs; they are computed from the "
                    "cloud's points. Writes an .npz of points, label (class name), probability (one column per "
                    "class) and classes.",
    )
    p.add_argument("input", help="point cloud file")
    p.add_argument("-o", "--output", required=True, help="labels to write (.npz)")
    p.add_argument("--model", required=True, help="a shipped model name or a model .npz")
    add_cloud_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def feature_maker(model):
    """(the feature function, its radii) that built the columns ``model`` was fitted on, from their names."""
    from ..classify.datasets import CONTEXT_COLUMNS, context_features, las_features, saliency_features
    from ..errors import InputError

    names = getattr(model, "feature_set_", None)
    if not names:
        raise InputError("this model records no feature names, so the features it needs are unknown; refit it on "
                         "a FeatureTable")
    if not all("@" in n or n == "log1p_height_above_ground" or n in CONTEXT_COLUMNS for n in names):
        raise InputError(f"this is not a point model (its features are {', '.join(names[:4])} …); a cell model "
                         "labels cost-map cells: terrain-rl costmap, or build_costmap(method=...)")
    scales = tuple(sorted({float(n.split("@")[1]) for n in names if "@" in n}))
    if CONTEXT_COLUMNS[0] in names:
        make = context_features
    else:
        make = saliency_features if any(n.startswith("linear@") for n in names) else las_features
    return make, scales


def run(args) -> int:
    import sys

    import numpy as np
    from tqdm import tqdm

    from .._atomic import save_npz_atomic
    from ..classify.persistence import load_model
    from ..errors import InputError
    from ..features.table import FeatureTable
    from ..io import read_points

    start = time.perf_counter()
    output = check_output(args.output, (".npz",), what="labels")
    model = load_model(args.model)
    make, scales = feature_maker(model)
    cloud = read_points(args.input, units=args.units, format=args.format)
    features = make(cloud.points, scales)
    if features.names != tuple(model.feature_set_):
        raise InputError(f"the features built for this model ({', '.join(features.names)}) are not the ones it was "
                         f"fitted on ({', '.join(model.feature_set_)})")
    n = len(cloud)
    proba = np.empty((n, len(model.classes_)), np.float32)
    show = not args.no_progress and sys.stderr.isatty()
    with tqdm(total=n, unit="pt", unit_scale=True, disable=not show, desc="classify", file=sys.stderr) as bar:
        for lo in range(0, n, CHUNK):
            hi = min(n, lo + CHUNK)
            proba[lo:hi] = model.predict_proba(FeatureTable(features.values[lo:hi], features.names))
            bar.update(hi - lo)
    labels = np.asarray(model.classes_).astype(str).astype(object)[np.argmax(proba, axis=1)]
    threshold = getattr(model, "reject_threshold", None)
    if threshold is not None:
        labels[proba.max(axis=1) < threshold] = "unknown"
    if not hasattr(model, "forest_"):  # the trees route an undefined feature; the mixtures have no posterior for it
        labels[~np.isfinite(features.values).all(axis=1)] = "unknown"
    labels = labels.astype(str)
    save_npz_atomic(output, {"points": cloud.points, "label": labels, "probability": proba,
                             "classes": np.asarray(model.classes_).astype(str)}, compressed=False)
    counts = {str(c): int(k) for c, k in zip(*np.unique(labels, return_counts=True), strict=True)}
    print(f"wrote {output}: {n} points labelled by {args.model} in {time.perf_counter() - start:.1f} s")
    print("classes     " + ", ".join(f"{name} {count}" for name, count in counts.items()))
    return 0
