"""Exploratory: a contextual second stage (auto-context, stacked boosted trees) on CMU Oakland part 2, three classes.

    python experiments/oakland_autocontext.py [--data ../shared/data/oakland] [--draw N]

Leave one file out, one training draw per fold. Stage 1 is the shipped point models' recipe (``POINT_MODEL_PARAMS``
on ``multiscale_features``, at most 150,000 training points). Stage 2 is the same recipe on those features plus
each point's stage-1 probabilities, their means over its 10 and 25 nearest labelled points, and the linear class's
largest probability among them. The training files' stage-1 probabilities are out of fold: the nine training files
in three groups, each predicted by a stage-1 model fitted on the other six, so stage 2 learns from probabilities
like those it will get on the test file. Prints both stages' macro-F1 and per-class F1 over all test points; writes
nothing. About 20–25 minutes on 2 cores. A lead for issue 13, not the shipped models: draws 0 and 1 gave macro-F1
0.813 → 0.835 and 0.812 → 0.841 (docs/design-notes.md).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: Largest training set each boosted model is fitted on (a seeded subsample), as experiments/oakland_classifier.py.
CAP = 150_000
#: Nearest labelled points the second stage reads the first stage's probabilities over.
CONTEXT_K = (10, 25)


def fit(x, y, seed):
    """The shipped point models' recipe on at most CAP rows of (x, y), drawn with ``seed``."""
    from terrain_rl.classify.boosted import BoostedTerrainClassifier
    from terrain_rl.classify.evaluate import POINT_MODEL_PARAMS

    if len(y) > CAP:
        keep = np.random.default_rng(seed).choice(len(y), CAP, replace=False)
        x, y = x[keep], y[keep]
    return BoostedTerrainClassifier(**POINT_MODEL_PARAMS, random_state=0).fit(x, y)


def context(proba, neighbours, linear: int) -> np.ndarray:
    """A point's probabilities, their means over its CONTEXT_K nearest points and the linear class's largest."""
    columns = [proba]
    for k in CONTEXT_K:
        around = proba[neighbours[:, :k]]
        columns += [around.mean(axis=1), around[:, :, linear].max(axis=1)[:, None]]
    return np.hstack(columns)


def main() -> int:
    from terrain_rl.classify.datasets import MULTISCALE_K, MULTISCALE_RADII, multiscale_features
    from terrain_rl.classify.labels import LabelMapping
    from terrain_rl.classify.metrics import class_metrics
    from terrain_rl.features._knn import knn_index
    from terrain_rl.io import read_points

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "oakland"))
    parser.add_argument("--draw", type=int, default=0, help="training subsample draw (default 0)")
    args = parser.parse_args()
    files = sorted(Path(args.data).glob("*.xyz_label_conf"))
    prefix = [args.draw] if args.draw else []
    if len(files) < 3:
        raise SystemExit(f"need the Oakland part-2 files (.xyz_label_conf), found {len(files)}; give --data")
    began = time.perf_counter()
    mapping = LabelMapping.named("oakland-3class")
    X, Y, near = [], [], []
    for path in files:
        cloud = read_points(path)
        table = multiscale_features(cloud.points, MULTISCALE_RADII, MULTISCALE_K)
        named, labelled = mapping.apply(cloud.fields["classification"])
        X.append(table.values[labelled])
        Y.append(named[labelled].astype(str))
        near.append(knn_index(np.ascontiguousarray(cloud.points[labelled]), max(CONTEXT_K)))
    labels = sorted(set(np.concatenate(Y)))
    linear = labels.index("linear")
    truth, first, second = [], [], []
    for test in range(len(files)):
        train = [i for i in range(len(files)) if i != test]
        out_of_fold = {}
        for group in (train[0::3], train[1::3], train[2::3]):
            rest = [i for i in train if i not in group]
            model = fit(np.concatenate([X[i] for i in rest]), np.concatenate([Y[i] for i in rest]),
                        [*prefix, test, len(group), group[0]])
            for i in group:
                out_of_fold[i] = model.predict_proba(X[i])
        stage1 = fit(np.concatenate([X[i] for i in train]), np.concatenate([Y[i] for i in train]), [*prefix, test])
        proba = stage1.predict_proba(X[test])
        first.append(stage1.classes_[np.argmax(proba, axis=1)].astype(str))
        stage2 = fit(np.concatenate([np.hstack([X[i], context(out_of_fold[i], near[i], linear)]) for i in train]),
                     np.concatenate([Y[i] for i in train]), [*prefix, test, 99])
        second.append(np.asarray(stage2.predict(np.hstack([X[test], context(proba, near[test], linear)]))).astype(str))
        truth.append(Y[test])
        print(f"{files[test].name} tested ({time.perf_counter() - began:.0f} s)", flush=True)
    for name, predicted in (("stage 1 (the shipped recipe)", first), ("stage 2 (with context)", second)):
        result = class_metrics(np.concatenate(truth), np.concatenate(predicted), labels)
        per_class = ", ".join(f"{label} {f1:.3f}" for label, f1 in zip(result["labels"], result["f1"], strict=True))
        print(f"{name}: macro-F1 {result['macro_f1']:.3f}; F1 {per_class}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
