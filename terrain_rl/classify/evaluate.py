"""Evaluation of the saliency classifier against the paper's threshold rule, on the same cells and points.

Two benchmarks, on the data of :mod:`terrain_rl.classify.datasets`:

* **Synthetic** (:func:`evaluate_synthetic`): the classifier is trained on the cells of the training seeds'
  scans, and both methods decide on exactly the same cells of the held-out seeds' scans.
* **Real labelled LAS** (:func:`evaluate_las`): per-point classes, train on one file, test on another.

Reported (:mod:`terrain_rl.classify.metrics`): per-class precision/recall/F1, confusion matrices,
hazard-vs-passable precision/recall/F1 for both methods, and timings. :func:`run_evaluation` runs both and
:func:`~terrain_rl.classify.report.write_report` writes the Markdown table and the figures.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from ..classes import CLASS_NAMES, TerrainClass
from ..errors import InputError
from ..features.table import FeatureTable
from ..io import read_points
from ..rover import K10, RoverProfile
from ..sim.presets import PRESETS
from .contextual import ContextualPointClassifier
from .costs import CELL_RESOLUTION, ClassifierCostMethod, CostTable
from .datasets import (
    CLASSIFIER_HELDOUT_SEEDS,
    CLASSIFIER_TRAIN_SEEDS,
    LAS_SCALES,
    MULTISCALE_K,
    MULTISCALE_RADII,
    NEIGHBOUR_COUNT_FEATURES,
    QUICK_CLASSIFIER_HELDOUT_SEEDS,
    QUICK_CLASSIFIER_TRAIN_SEEDS,
    context_features,
    las_features,
    multiscale_features,
    read_labelled,
    saliency_features,
    stack_scans,
    synthetic_scans,
)
from .gmm import SaliencyGMMClassifier
from .labels import LabelMapping
from .metrics import class_metrics, hazard_metrics
from .report import write_report
from .threshold import ThresholdClassifier


def default_classifier(random_state: int = 0) -> SaliencyGMMClassifier:
    """The classifier configuration of the benchmark.

    ``reg_covar`` = 0.1 (on standardised features) was chosen on a validation split of the *training* seeds
    (seeds 1000–1006 against 1007–1009): macro-F1 tied with 1e-3 and 1e-2, hazard F1 0.871 against 0.854,
    and a 3 × faster fit. The held-out seeds played no part in the choice.
    """
    return SaliencyGMMClassifier(n_components="bic", covariance_type="full", priors="empirical",
                                 random_state=random_state, max_components=8, max_fit_samples=3000, reg_covar=0.1)


def evaluate_synthetic(train_seeds=CLASSIFIER_TRAIN_SEEDS, test_seeds=CLASSIFIER_HELDOUT_SEEDS, presets=PRESETS,
                       classifier=None, rover: RoverProfile = K10, others: dict | None = None) -> dict:
    """Train the saliency classifier on ``train_seeds`` scans, test both methods on ``test_seeds`` scans.

    ``others``: more cell classifiers (name → unfitted estimator with ``predict_proba``, e.g. a
    :class:`~terrain_rl.classify.boosted.BoostedTerrainClassifier`), each trained and decided the same way as the
    saliency classifier, and reported under its name in ``methods``.
    """
    overlap = set(train_seeds) & set(test_seeds)
    if overlap:
        raise InputError(f"training and test seeds must be disjoint; both contain {sorted(overlap)}")
    t0 = time.perf_counter()
    train = synthetic_scans(train_seeds, presets, rover)
    test = synthetic_scans(test_seeds, presets, rover)
    t_data = time.perf_counter() - t0
    X_train, y_train, _ = stack_scans(train)
    classifier = default_classifier() if classifier is None else classifier
    learners = {"SaliencyGMMClassifier": classifier, **(others or {})}
    baseline = ThresholdClassifier(continuity_threshold=rover.max_step).fit(X_train)
    truth = np.concatenate([scan.truth for scan in test])
    hazard = np.concatenate([scan.hazard for scan in test])
    labels = [int(c) for c in TerrainClass if c != TerrainClass.UNKNOWN and np.any(truth == c)]
    label_names = [CLASS_NAMES[c] for c in labels]
    results = {"benchmark": "synthetic", "presets": list(presets), "train_seeds": list(train_seeds),
               "test_seeds": list(test_seeds), "train_cells": int(y_train.size), "test_cells": int(truth.size),
               "cell_resolution": CELL_RESOLUTION, "rover_max_step": rover.max_step, "class_names": label_names,
               "methods": {}}

    def scored(pred, haz, seconds):
        per_class = class_metrics(truth, pred, labels + [int(TerrainClass.UNKNOWN)])
        return {"classes": per_class,
                "macro_f1": float(np.mean([per_class["f1"][i] for i in range(len(labels))])),
                "hazard": hazard_metrics(hazard, haz),
                "hazard_recall_by_class": {CLASS_NAMES[c]: float(np.mean(np.nan_to_num(haz[truth == c], nan=1.0) > 0.5))
                                           for c in labels},
                "decide_seconds": seconds,
                "cells_per_second": truth.size / seconds if seconds > 0 else float("inf")}

    for name, learner in learners.items():
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            learner.fit(X_train, y_train)
        t_fit = time.perf_counter() - t0
        method = ClassifierCostMethod(learner, CostTable.for_rover(rover), rover)
        pred, haz, only, seconds = [], [], [], 0.0
        for scan in test:
            t0 = time.perf_counter()
            decision = method.decide(scan.layers)
            cell_labels = decision["class"].ravel()[scan.cells.ravel()]
            passable = decision["passable"].ravel()[scan.cells.ravel()]
            seconds += time.perf_counter() - t0
            pred.append(np.where(np.isfinite(cell_labels), cell_labels, TerrainClass.UNKNOWN).astype(int))
            haz.append(np.where(np.isfinite(passable), 1.0 - passable, np.nan))
            only.append(decision["hazard_class"].ravel()[scan.cells.ravel()])
        results["methods"][name] = scored(np.concatenate(pred), np.concatenate(haz), seconds)
        # the classifier's own hazard call, before the continuity fuse
        results["methods"][name]["hazard_before_fuse"] = hazard_metrics(hazard, np.concatenate(only))
        results["methods"][name]["fit_seconds"] = t_fit
    t_base, base_pred, base_hazard = 0.0, [], []
    for scan in test:
        t0 = time.perf_counter()
        rows = baseline.decide_rows(scan.table)  # one scan at a time: the paper normalises per scan
        t_base += time.perf_counter() - t0
        base_pred.append(rows["labels"])
        base_hazard.append(rows["hazard"])
    results["methods"]["ThresholdBaseline"] = scored(np.concatenate(base_pred), np.concatenate(base_hazard), t_base)
    results["methods"]["SaliencyGMMClassifier"]["n_components"] = [int(k) for k in classifier.n_components_]
    results["data_seconds"] = t_data
    return results


def boosted_cell_classifier(random_state: int = 0, max_iter: int = 200):
    """The gradient-boosted cell classifier of the synthetic benchmark: classes balanced (ditch edges and linear
    structures are a few per cent of the cells), temperature-calibrated."""
    from .boosted import BoostedTerrainClassifier

    return BoostedTerrainClassifier(max_iter=max_iter, class_weight="balanced", random_state=random_state)


def fit_predict(classifier, train: FeatureTable, names, test: FeatureTable):
    """(predicted names, fit seconds, predict seconds) of ``classifier`` fitted on ``train`` → ``names``."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():  # EM's convergence chatter on tiny classes says nothing a user can act on
        warnings.simplefilter("ignore")
        classifier.fit(train, np.asarray(names).astype(str))
    t_fit = time.perf_counter() - t0
    t0 = time.perf_counter()
    pred = np.asarray(classifier.predict(test)).astype(str)
    return pred, t_fit, time.perf_counter() - t0


#: The per-point feature sets :func:`evaluate_las` builds, by name (each at its own default scales).
LAS_FEATURE_SETS = {"las": las_features, "multiscale": multiscale_features}


def evaluate_las(train_path, test_path, mapping: LabelMapping | None = None, classifier=None,
                 features: str = "las") -> dict:
    """Train on one labelled LAS/LAZ file, test on another (per point). ``classifier`` defaults to the
    paper-faithful saliency GMM; ``features`` names a set of :data:`LAS_FEATURE_SETS` (default the LAS set)."""
    if features not in LAS_FEATURE_SETS:
        raise InputError(f"unknown feature set {features!r} for the LAS benchmark; choose "
                         f"{', '.join(LAS_FEATURE_SETS)}")
    make = LAS_FEATURE_SETS[features]
    mapping = LabelMapping.default() if mapping is None else mapping
    t0 = time.perf_counter()
    p_train, n_train, m_train = read_labelled(train_path, mapping)
    p_test, n_test, m_test = read_labelled(test_path, mapping)
    t_read = time.perf_counter() - t0
    t0 = time.perf_counter()
    f_train = make(p_train)
    t_feat_train = time.perf_counter() - t0
    t0 = time.perf_counter()
    f_test = make(p_test)
    t_feat = time.perf_counter() - t0
    classifier = SaliencyGMMClassifier(covariance_type="diag", random_state=0) if classifier is None else classifier
    pred, t_fit, t_pred = fit_predict(classifier, f_train.select(m_train), n_train[m_train],
                                       f_test.select(m_test))
    truth = n_test[m_test].astype(str)
    labels = list(mapping.names)
    metrics = class_metrics(truth, pred, labels + ["unknown"])
    return {
        "benchmark": "las", "train": Path(train_path).name, "test": Path(test_path).name,
        "learner": type(classifier).__name__, "features": features,
        "mapping": mapping.to_dict(), "train_points": int(m_train.sum()), "test_points": int(m_test.sum()),
        "class_names": labels, "classes": metrics, "accuracy": metrics["accuracy"],
        "seconds": {"read": t_read, "features_train": t_feat_train, "features_test": t_feat, "fit": t_fit,
                    "predict": t_pred},
        "test_points_per_second_features": int(m_test.size / t_feat) if t_feat > 0 else None,
        "test_points_without_features": int(np.count_nonzero(~f_test.valid[m_test])),
    }


def evaluate_files(train_paths, test_paths, mapping: LabelMapping, *, classifier=None, scales=None, k=None,
                   features: str = "las", log=None) -> dict:
    """Train on labelled files, test on others, per point: the split is by file, never by point (neighbouring
    points are not independent). Each file's features come from its own points (no neighbourhood spans two
    files): ``features`` is ``"las"`` (:func:`~terrain_rl.classify.datasets.las_features`), ``"saliency"``
    (:func:`~terrain_rl.classify.datasets.saliency_features`), ``"context"`` or ``"multiscale"`` (the shipped
    Oakland models' set, :func:`~terrain_rl.classify.datasets.multiscale_features`), at the radii ``scales``
    and, for saliency and multiscale, the nearest-neighbour counts ``k`` (None: the set's defaults).
    ``mapping`` groups the files' class codes; a class of it without a training point is refused."""
    feature_sets = {"las": las_features, "saliency": saliency_features, "context": context_features,
                    "multiscale": multiscale_features}
    if features not in feature_sets:
        raise InputError(f"unknown feature set {features!r}; choose {', '.join(feature_sets)}")
    scales = (MULTISCALE_RADII if features == "multiscale" else LAS_SCALES) if scales is None else tuple(scales)
    if k is None:
        k = MULTISCALE_K if features == "multiscale" else ()
    k = tuple(k)
    chosen = feature_sets[features]
    takes_k = chosen in NEIGHBOUR_COUNT_FEATURES
    if k and not takes_k:
        raise InputError(f"the {features} features have no nearest-neighbour scales; give k only with the "
                         "saliency or multiscale features")

    def make_features(points, radii):
        return chosen(points, radii, k) if takes_k else chosen(points, radii)

    train_paths, test_paths = [Path(p) for p in train_paths], [Path(p) for p in test_paths]
    if not train_paths or not test_paths:
        raise InputError("give at least one training file and one test file")
    overlap = sorted({p.resolve() for p in train_paths} & {p.resolve() for p in test_paths})
    if overlap:
        raise InputError(f"{overlap[0].name} is both a training and a test file; split by file, or the figures "
                         "measure memory, not generalisation")

    def features_of(paths, role):
        clouds = []
        for path in paths:
            t0 = time.perf_counter()
            cloud = read_points(path)
            if "classification" not in cloud.fields:
                raise InputError(f"{path}: has no per-point classification to {role} on")
            named, mapped = mapping.apply(cloud.fields["classification"], source=str(path))
            clouds.append((cloud.points, make_features(cloud.points, scales), named, mapped,
                           cloud.fields["classification"]))
            if log:
                log(f"  {role} {path.name}: {int(mapped.sum())} labelled points, features in "
                    f"{time.perf_counter() - t0:.1f} s")
        return clouds

    def stacked(clouds):
        """The clouds' labelled rows as one table, and their class names."""
        tables = [c[1] for c in clouds]
        values = np.concatenate([t.values[c[3]] for t, c in zip(tables, clouds, strict=True)])
        return (FeatureTable(values, tables[0].names, None, dict(tables[0].info)),
                np.concatenate([np.asarray(c[2])[c[3]] for c in clouds]))

    train_clouds = features_of(train_paths, "train")
    mapping.check_training(np.concatenate([c[4] for c in train_clouds]),
                           source=", ".join(p.name for p in train_paths))
    test_clouds = features_of(test_paths, "test")
    classifier = default_file_classifier() if classifier is None else classifier
    if isinstance(classifier, ContextualPointClassifier):  # it reads each cloud's points, one cloud at a time
        t0 = time.perf_counter()
        classifier.fit([c[0] for c in train_clouds], [c[1] for c in train_clouds],
                       [np.asarray(c[2]).astype(str) for c in train_clouds], [c[3] for c in train_clouds])
        t_fit = time.perf_counter() - t0
        t0 = time.perf_counter()
        pred = np.concatenate([classifier.predict(c[0], c[1])[c[3]] for c in test_clouds])
        t_pred = time.perf_counter() - t0
    else:
        (f_train, n_train), (f_test, _) = stacked(train_clouds), stacked(test_clouds)
        pred, t_fit, t_pred = fit_predict(classifier, f_train, n_train, f_test)
    truth = np.concatenate([np.asarray(c[2])[c[3]] for c in test_clouds]).astype(str)
    n_train_points = sum(int(np.count_nonzero(c[3])) for c in train_clouds)
    labels = list(mapping.names)
    metrics = class_metrics(truth, pred, labels + ["unknown"])
    return {"benchmark": "files", "train": [p.name for p in train_paths], "test": [p.name for p in test_paths],
            "mapping": mapping.to_dict(), "class_names": labels, "scales": [float(s) for s in scales], "k": list(k),
            "features": features,
            "classifier": type(classifier).__name__, "train_points": n_train_points,
            "test_points": int(truth.size), "classes": metrics, "accuracy": metrics["accuracy"],
            "macro_f1": metrics["macro_f1"], "seconds": {"fit": t_fit, "predict": t_pred}}


#: The boosted point models' recipe (the shipped Oakland models, their leave-one-file-out figures, and
#: ``evaluate --model boosted``): classes balanced, so wires weigh as much as roads; 20 rounds of 255-leaf trees at
#: a learning rate of 0.3. Chosen by experiments/oakland_tree_shapes.py (three classes, leave one file out, the same
#: two training draws for each shape): macro-F1 0.819 and 0.812 against 0.733 and 0.728 for the 60 rounds of 63-leaf
#: trees before, in a third of the trees (60 for three classes), 1.5x as fast to predict; 12 rounds of 511 leaves
#: were faster still and scored 0.814 and 0.797.
POINT_MODEL_PARAMS = {"max_iter": 20, "max_leaf_nodes": 255, "learning_rate": 0.3, "class_weight": "balanced"}


def file_classifier(model: str = "gmm", random_state: int = 0):
    """The learner ``evaluate_files`` fits: ``"gmm"`` (:func:`default_file_classifier`), ``"boosted"``
    (:class:`~terrain_rl.classify.boosted.BoostedTerrainClassifier` with :data:`POINT_MODEL_PARAMS`) or
    ``"contextual"`` (:class:`~terrain_rl.classify.contextual.ContextualPointClassifier`: that recipe twice, the
    second stage reading the first's answers at each point's neighbours)."""
    if model == "gmm":
        return default_file_classifier(random_state)
    if model == "boosted":
        from .boosted import BoostedTerrainClassifier

        return BoostedTerrainClassifier(**POINT_MODEL_PARAMS, random_state=random_state)
    if model == "contextual":
        return ContextualPointClassifier(random_state=random_state)
    raise InputError(f"unknown model {model!r}; choose gmm, boosted or contextual")


def default_file_classifier(random_state: int = 0) -> SaliencyGMMClassifier:
    """The classifier ``evaluate_files`` fits by default: as the LAS benchmark's, diagonal covariances (the
    per-point features are many and correlated less than the cells'), components chosen by BIC, each class's
    mixture fitted on at most 20,000 of its points."""
    return SaliencyGMMClassifier(n_components="bic", covariance_type="diag", random_state=random_state,
                                 max_fit_samples=20_000)


def run_evaluation(las_pairs=(), mapping: LabelMapping | None = None, synthetic: bool = True, quick: bool = False,
                   out_md=None, figure_dir=None, model_path=None, log=print) -> dict:
    """The whole evaluation: the synthetic benchmark and each (train, test) LAS pair; optionally the report.

    ``model_path`` also saves the synthetic benchmark's fitted classifier (.npz/.json).
    """
    synthetic_result, las_results = None, []
    if synthetic:
        classifier = default_classifier()
        if quick:
            classifier.set_params(max_components=3, max_fit_samples=1000)
        log("synthetic benchmark: generating and scanning terrains …")
        synthetic_result = evaluate_synthetic(QUICK_CLASSIFIER_TRAIN_SEEDS if quick else CLASSIFIER_TRAIN_SEEDS,
                                              QUICK_CLASSIFIER_HELDOUT_SEEDS if quick else CLASSIFIER_HELDOUT_SEEDS,
                                              classifier=classifier, others={
                                                  "BoostedTerrainClassifier": boosted_cell_classifier(
                                                      max_iter=30 if quick else 200)})
        gmm = synthetic_result["methods"]["SaliencyGMMClassifier"]
        base = synthetic_result["methods"]["ThresholdBaseline"]
        log(f"synthetic: GMM macro-F1 {gmm['macro_f1']:.3f}, hazard F1 {gmm['hazard']['f1']:.3f}; "
            f"threshold macro-F1 {base['macro_f1']:.3f}, hazard F1 {base['hazard']['f1']:.3f}")
        if model_path is not None:
            from .persistence import save_model

            save_model(classifier, model_path)
            log(f"wrote {model_path}")
    for train, test in las_pairs:
        # the paper-faithful GMM on the LAS set, and the shipped point models' recipe (boosted trees on the
        # multiscale set), on the same files
        boosted = file_classifier("boosted")
        for result in (evaluate_las(train, test, mapping),
                       evaluate_las(train, test, mapping, classifier=boosted, features="multiscale")):
            las_results.append(result)
            log(f"LAS {result['train']} → {result['test']} ({result['learner']}, {result['features']} features): "
                f"overall accuracy {result['accuracy']:.3f}")
    if out_md is not None:
        for path in write_report(synthetic_result, las_results, out_md, figure_dir or Path(out_md).parent):
            log(f"wrote {path}")
    return {"synthetic": synthetic_result, "las": las_results}
