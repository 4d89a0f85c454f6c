"""The saliency classifier on real labelled ground-level LIDAR: CMU Oakland part 2, leave one file out.

    python experiments/oakland_classifier.py [--data ../shared/data/oakland]

Each of the ten part-2 files is the test file once, the other nine the training set (split by file, never by
point). Features come from each file's own points: ``saliency_features`` (linear, surface, scatter, verticality
and the neighbourhood's height spread at each radius, and height above ground) at the radii (1, 2, 4) m, the
set the earlier shipped models used, and ``multiscale_features`` (the same at the radii (0.5, 1, 2) m and at the
10, 25 and 50 nearest neighbours, with the density and local dimension per radius), the shipped models' set now.
The learners: ``default_file_classifier()`` (SaliencyGMMClassifier, diagonal covariances, BIC), the
paper-faithful Vandapel method, and BoostedTerrainClassifier (the shipped models' recipe, ``POINT_MODEL_PARAMS``:
classes balanced, 20 rounds of 255-leaf trees, fitted on a seeded subsample of at most 150,000 of the nine
training files' points). Per-class F1 and macro-F1 are over all
ten test files' points together; points with too few neighbours for a feature are predicted unknown by the GMM
and count as errors (the trees route an undefined feature). Both groupings: Vandapel's three classes and Munoz
et al.'s five. Replaces the generated block ``oakland`` of docs/results/oakland.md; exits 1 if the issue's
targets are missed (3-class macro-F1 ≥ 0.88 and linear F1 ≥ 0.70, 5-class macro-F1 ≥ 0.75, for the best
configuration). The boosted rows are means over two seeded training subsamples (the linear class's F1 moves by
±0.15 between draws). About 30 minutes on an idle 2-core machine.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from terrain_rl.classify.boosted import BoostedTerrainClassifier
from terrain_rl.classify.datasets import MULTISCALE_K, MULTISCALE_RADII, multiscale_features, saliency_features
from terrain_rl.classify.evaluate import POINT_MODEL_PARAMS, default_file_classifier, fit_predict
from terrain_rl.classify.labels import LabelMapping
from terrain_rl.classify.metrics import class_metrics
from terrain_rl.features.table import FeatureTable
from terrain_rl.io import read_points
from terrain_rl.results import Target, check_targets, require_markers, write_generated

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "oakland.md"
BLOCK = "oakland"
#: (name, function, radii, nearest-neighbour counts, learners) of each feature set compared. The GMM is not fitted on
#: the 48 multiscale columns, to keep the run's time (not measured: it is the paper-faithful comparison on its
#: own saliency set).
FEATURE_SETS = (("saliency_features", saliency_features, (1.0, 2.0, 4.0), (), ("SaliencyGMM", "Boosted")),
                ("multiscale_features", multiscale_features, MULTISCALE_RADII, MULTISCALE_K, ("Boosted",)))
GROUPINGS = ("oakland-3class", "oakland-5class")
#: Largest training set the boosted trees are fitted on per fold (a seeded subsample), which bounds their time.
BOOSTED_MAX_TRAIN = 150_000
#: Seeds of the boosted trees' training subsamples; each row is their mean.
SUBSAMPLE_SEEDS = (0, 1)


LEARNERS = {"SaliencyGMM": (default_file_classifier, None),
            "Boosted": (lambda: BoostedTerrainClassifier(**POINT_MODEL_PARAMS, random_state=0), BOOSTED_MAX_TRAIN)}


def _spread(row) -> str:
    low, high = row["macro_f1_range"]
    return f" ({low:.3f}–{high:.3f})" if row["runs"] > 1 else ""


def oakland_files(argv, description: str, block: str) -> tuple[list, list[Path]]:
    """(argv, the part-2 files) of an Oakland experiment's command line (``--data``), after checking that the
    results file holds the experiment's generated block."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "oakland"))
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    require_markers(RESULTS, block)
    files = sorted(Path(args.data).glob("*.xyz_label_conf"))
    if len(files) < 2:
        raise SystemExit(f"{args.data}: need at least two .xyz_label_conf files, found {len(files)}")
    return argv, files


def leave_one_file_out(make_learner, x_of, y_of, columns, labels, cap=None, draw=0) -> dict:
    """``class_metrics`` over every file's points, each file predicted by a learner (``make_learner()``) fitted on
    the other files' points (``x_of``, ``y_of``: one array per file), on at most ``cap`` of them drawn with the
    seed ``[draw, test file]``."""
    truth, predicted = [], []
    for test in range(len(x_of)):
        train = [i for i in range(len(x_of)) if i != test]
        x = np.concatenate([x_of[i] for i in train])
        y = np.concatenate([y_of[i] for i in train])
        if cap is not None and len(y) > cap:
            keep = np.random.default_rng([draw, test]).choice(len(y), cap, replace=False)
            x, y = x[keep], y[keep]
        pred, _, _ = fit_predict(make_learner(), FeatureTable(x, columns), y, FeatureTable(x_of[test], columns))
        truth.append(y_of[test].astype(str))
        predicted.append(pred)
    return class_metrics(np.concatenate(truth), np.concatenate(predicted), labels)


def main(argv=None) -> int:
    argv, files = oakland_files(argv, __doc__.splitlines()[0], BLOCK)
    clouds = [read_points(f) for f in files]
    rows, best = [], {}
    for set_name, make, scales, neighbours, learners in FEATURE_SETS:
        began = time.perf_counter()
        tables = [make(c.points, scales, neighbours) for c in clouds]
        seconds = time.perf_counter() - began
        for grouping in GROUPINGS:
            mapping = LabelMapping.named(grouping)
            names = [mapping.apply(c.fields["classification"]) for c in clouds]
            x_of = [t.values[labelled] for t, (_, labelled) in zip(tables, names, strict=True)]
            y_of = [named[labelled] for named, labelled in names]
            for learner in learners:
                make_learner, cap = LEARNERS[learner]
                runs = []
                for seed in (SUBSAMPLE_SEEDS if cap is not None else (0,)):
                    runs.append(leave_one_file_out(make_learner, x_of, y_of, tables[0].names,
                                                   list(mapping.names) + ["unknown"], cap, seed))
                    print(f"  {learner} {set_name} {grouping} seed {seed}: macro-F1 {runs[-1]['macro_f1']:.3f}",
                          flush=True)
                labels = runs[0]["labels"]
                f1 = {label: float(np.mean([r["f1"][j] for r in runs])) for j, label in enumerate(labels)}
                macro = [r["macro_f1"] for r in runs]
                row = {"learner": learner, "features": set_name, "scales": scales, "k": neighbours,
                       "grouping": grouping, "macro_f1": float(np.mean(macro)), "macro_f1_range": (min(macro),
                                                                                                  max(macro)),
                       "accuracy": float(np.mean([r["accuracy"] for r in runs])), "f1": f1, "runs": len(runs),
                       "feature_seconds": seconds}
                rows.append(row)
                if grouping not in best or row["macro_f1"] > best[grouping]["macro_f1"]:
                    best[grouping] = row
                print(f"{learner} {set_name} {scales} {neighbours} {grouping}: macro-F1 {row['macro_f1']:.3f}, "
                      f"accuracy {row['accuracy']:.3f}, F1 "
                      f"{', '.join(f'{k} {v:.2f}' for k, v in f1.items() if k != 'unknown')}", flush=True)
    lines = [f"`{shlex.join(['python', 'experiments/oakland_classifier.py', *argv])}`: leave one file out over "
             f"the {len(files)} part-2 files; F1 over all test points together (points without features count as "
             f"errors). The boosted trees' rows are means over {len(SUBSAMPLE_SEEDS)} seeded training subsamples "
             "(their range in brackets): the rare linear class swings with which of its points are drawn.", "",
             "| learner | features | radii (m) | nearest neighbours | grouping | macro-F1 | accuracy | per-class F1 |",
             "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        per_class = ", ".join(f"{k} {v:.2f}" for k, v in row["f1"].items() if k != "unknown")
        lines.append(f"| {row['learner']} | {row['features']} | {', '.join(f'{s:g}' for s in row['scales'])} | "
                     f"{', '.join(str(v) for v in row['k']) or '–'} | "
                     f"{row['grouping']} | {row['macro_f1']:.3f}{_spread(row)} | {row['accuracy']:.3f} | {per_class} |")
    write_generated(RESULTS, BLOCK, "\n".join(lines) + "\n")
    print("\n".join(lines))
    three, five = best["oakland-3class"], best["oakland-5class"]
    return check_targets([
        Target("Oakland 3-class macro-F1 (best configuration)", three["macro_f1"], ">=", 0.88),
        Target("Oakland 3-class linear-class F1 (same)", three["f1"]["linear"], ">=", 0.70),
        Target("Oakland 5-class macro-F1 (best configuration)", five["macro_f1"], ">=", 0.75),
    ])


if __name__ == "__main__":
    raise SystemExit(main())
