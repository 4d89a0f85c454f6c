"""Regenerate the classifier-vs-threshold table and figures of the README.

    python experiments/classifier_vs_threshold.py [--data ../shared/data/las] [--quick]

Replaces the generated block ``classifier_vs_threshold`` of docs/results/classifier_vs_threshold.md (the tables
and the command line as it was run; text outside the markers is kept), rewrites the .json beside it with every
number, docs/figures/confusion_*.png and the trained per-cell classifier shipped with the package
(terrain_rl/classify/models/saliency_cells.npz). The synthetic seeds are fixed in terrain_rl.classify.datasets
(CLASSIFIER_TRAIN_SEEDS, CLASSIFIER_HELDOUT_SEEDS); everything else is seeded, so a rerun gives the same numbers
(timings aside). About 2–3 minutes on 2 cores. Exits 1 if a target is missed: on the synthetic held-out seeds
hazard F1 ≥ 0.95, macro-F1 ≥ 0.85 and a higher F1 than ThresholdBaseline on every hazard class; on each LAS pair
overall accuracy ≥ 0.90 for the boosted trees on the multiscale features (the shipped point models' recipe; the
saliency GMM on the LAS features is reported beside it).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
import time
from pathlib import Path

from terrain_rl.classes import CLASS_NAMES
from terrain_rl.classify.datasets import HAZARD_CLASSES
from terrain_rl.classify.evaluate import run_evaluation
from terrain_rl.classify.report import write_report
from terrain_rl.results import Target, check_targets, require_markers, write_atomic, write_generated

ROOT = Path(__file__).resolve().parents[1]
BLOCK = "classifier_vs_threshold"
TARGET_HAZARD_F1, TARGET_MACRO_F1, TARGET_LAS_ACCURACY = 0.95, 0.85, 0.90
#: Train → test pairs among the shared labelled samples: the two files with all three classes, both ways,
#: and each of them against a ground/vegetation-only file.
PAIRS = (
    ("laspy-ground-veg-building.las", "pdal-sample-c.las"),
    ("pdal-sample-c.las", "laspy-ground-veg-building.las"),
    ("laspy-ground-veg-building.las", "pdal-warsaw-small.las"),
    ("pdal-sample-c.las", "pdal-warsaw-small.las"),
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "las"),
                        help="folder with the labelled LAS samples")
    parser.add_argument("--quick", action="store_true", help="fewer seeds (smoke test)")
    parser.add_argument("--out", default=str(ROOT / "docs" / "results" / "classifier_vs_threshold.md"))
    parser.add_argument("--figures", default=str(ROOT / "docs" / "figures"))
    parser.add_argument("--model", default=str(ROOT / "terrain_rl" / "classify" / "models" / "saliency_cells.npz"),
                        help="where to save the synthetic benchmark's classifier (shipped; the demo uses it)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    out = Path(args.out)
    require_markers(out, BLOCK)
    data = Path(args.data)
    pairs = [(data / a, data / b) for a, b in PAIRS if (data / a).is_file() and (data / b).is_file()]
    if not pairs:
        print(f"no labelled LAS samples under {data}; running the synthetic benchmark only")
    start = time.perf_counter()
    result = run_evaluation(las_pairs=pairs, quick=args.quick, model_path=None if args.quick else args.model)
    command = shlex.join(["python", "experiments/classifier_vs_threshold.py", *argv])
    publish(result, out, Path(args.figures), command)
    print(f"done in {time.perf_counter() - start:.0f} s")
    return check_targets(targets(result, data))


def publish(result: dict, out: Path, figures: Path, command: str) -> None:
    """The report as ``write_report`` makes it: figures in ``figures``, the Markdown (headed by ``command``) into
    the generated block of ``out`` and the JSON beside it, each written atomically."""
    with tempfile.TemporaryDirectory() as tmp:
        staged = Path(tmp) / out.name
        for path in write_report(result["synthetic"], result["las"], staged, figures):
            if path.parent == figures:
                print(f"wrote {path}")
        body, numbers = staged.read_text(), staged.with_suffix(".json").read_text()
    for path in (write_generated(out, BLOCK, f"`{command}`\n\n{body}"), write_atomic(out.with_suffix(".json"),
                                                                                       numbers)):
        print(f"wrote {path}")


def targets(result: dict, data: Path) -> list[Target]:
    """The targets of issue 6, measured on ``result`` (from ``run_evaluation``); a LAS pair not run is missed."""
    found = []
    synthetic = result["synthetic"]
    if synthetic is not None:
        gmm = synthetic["methods"]["SaliencyGMMClassifier"]
        base = synthetic["methods"]["ThresholdBaseline"]
        found += [Target("synthetic hazard F1", gmm["hazard"]["f1"], ">=", TARGET_HAZARD_F1),
                  Target("synthetic macro-F1 over terrain types", gmm["macro_f1"], ">=", TARGET_MACRO_F1)]
        for c in HAZARD_CLASSES:
            i = synthetic["class_names"].index(CLASS_NAMES[c])
            found.append(Target(f"{CLASS_NAMES[c]}: classifier F1 − ThresholdBaseline F1",
                                gmm["classes"]["f1"][i] - base["classes"]["f1"][i], ">", 0.0))
    # the learned classifier of the LAS pairs is the shipped point models' recipe (boosted trees, multiscale
    # features); the GMM's rows are the paper-faithful comparison
    accuracy = {(r["train"], r["test"]): r["accuracy"] for r in result["las"]
                if r.get("learner") == "BoostedTerrainClassifier"}
    for train, test in PAIRS:
        found.append(Target(f"LAS {train} → {test}, overall accuracy (boosted, multiscale)",
                            accuracy.get((train, test)), ">=", TARGET_LAS_ACCURACY,
                            note=f"not both files under {data}"))
    return found


if __name__ == "__main__":
    raise SystemExit(main())
