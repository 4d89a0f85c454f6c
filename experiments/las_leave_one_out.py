"""The classifiers on real airborne LIDAR, leave one file out: each labelled LAS sample the test file once.

    python experiments/las_leave_one_out.py [--data ../shared/data/las]

The three shared samples that carry ground, vegetation and building labels in one projected frame
(laspy-ground-veg-building.las, pdal-sample-c.las, pdal-warsaw-small.las; ASPRS codes grouped by the shipped
``asprs`` mapping): each is the test file once and the other two the training set, split by file, never by point.
pdal-mvk-thin.las is left out: a 5 km tile thinned to one point per 29 m, where neighbourhoods of a few metres hold
no neighbour. Learners, each as in the pair table of experiments/classifier_vs_threshold.py: the paper-faithful
saliency GMM (``default_file_classifier``) on ``las_features`` at (1, 2, 4) m, the boosted trees (the point
models' recipe, ``POINT_MODEL_PARAMS``) on ``multiscale_features`` at their defaults, and the contextual model
(``ContextualPointClassifier``: that recipe twice, the second stage reading the first's answers at each point's
neighbours; with two training files its out-of-fold answers come from slabs of each file) on the same features.
Accuracy and per-class F1 over the test file's labelled points (points without features count as errors).
Replaces the generated block ``las-leave-one-out`` of docs/results/classifier_vs_threshold.md; exits 1 if both
tree models' accuracy is below 0.90 on any file (issue 13's target). About two minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "classifier_vs_threshold.md"
BLOCK = "las-leave-one-out"
FILES = ("laspy-ground-veg-building.las", "pdal-sample-c.las", "pdal-warsaw-small.las")
TARGET_ACCURACY = 0.90


def main(argv=None) -> int:
    import warnings

    from terrain_rl.classify.evaluate import evaluate_files, file_classifier
    from terrain_rl.classify.labels import LabelMapping
    from terrain_rl.results import Target, check_targets, require_markers, write_generated

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "las"),
                        help="folder with the labelled LAS samples")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    data = Path(args.data)
    missing = [name for name in FILES if not (data / name).is_file()]
    if missing:
        print(f"error: {', '.join(missing)} not under {data}; give --data", file=sys.stderr)
        return 2
    require_markers(RESULTS, BLOCK)
    mapping = LabelMapping.named("asprs")
    learners = (("SaliencyGMMClassifier", "gmm", "las"), ("BoostedTerrainClassifier", "boosted", "multiscale"),
                ("ContextualPointClassifier", "contextual", "multiscale"))
    began = time.perf_counter()
    rows, best = [], {}
    for test in FILES:
        train = [data / name for name in FILES if name != test]
        for learner, model, features in learners:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result = evaluate_files(train, [data / test], mapping, classifier=file_classifier(model),
                                        features=features)
            metrics = result["classes"]
            f1 = {name: metrics["f1"][i] for i, name in enumerate(metrics["labels"]) if metrics["support"][i] > 0}
            cells = " | ".join(f"{f1[name]:.2f}" if name in f1 else "— (absent)" for name in result["class_names"])
            rows.append(f"| {test} | {learner} ({features}) | {result['test_points']:,} | **{result['accuracy']:.3f}** "
                        f"| {result['macro_f1']:.3f} | {cells} |")
            best[test] = max(best.get(test, 0.0), result["accuracy"]) if model != "gmm" else best.get(test, 0.0)
            print(rows[-1], flush=True)
    names = " | ".join(f"{name} F1" for name in mapping.names)
    command = shlex.join(["python", "experiments/las_leave_one_out.py", *argv])
    body = (f"`{command}` ({time.perf_counter() - began:.0f} s): each labelled sample the test file once, the other "
            "two the training set (the `asprs` grouping); macro-F1 over the classes the test file holds.\n\n"
            f"| test file (trained on the other two) | learner (features) | test points | accuracy | macro-F1 | "
            f"{names} |\n|---|---|---:|---:|---:|" + "---:|" * len(mapping.names) + "\n" + "\n".join(rows) + "\n")
    write_generated(RESULTS, BLOCK, body)
    print(body)
    return check_targets([Target(f"LAS leave one out, {name}: accuracy (the better of the boosted and contextual "
                                 "models)", best.get(name), ">=", TARGET_ACCURACY) for name in FILES])


if __name__ == "__main__":
    raise SystemExit(main())
