"""The contextual point classifier against its first stage alone on CMU Oakland part 2, leave one file out.

    python experiments/oakland_autocontext.py [--data ../shared/data/oakland] [--grouping oakland-3class]
        [--draws 0,1] [--subsample uniform|balanced] [--context-max rarest|all]

Each of the ten part-2 files is the test file once, the other nine the training set (split by file, never by
point). For each training draw (``random_state``: which 150,000 points each stage is fitted on, and the trees'
seeds) a ``ContextualPointClassifier`` is fitted on the nine files' ``multiscale_features`` — stage 1 the boosted
point recipe ``POINT_MODEL_PARAMS``, stage 2 the same recipe on those features plus stage 1's probabilities, their
means over every point's 10 and 25 nearest points and the largest among them of the rarest class's (or, with
``--context-max all``, of every class's), learned from out-of-fold answers (the nine files in three groups) —
exactly as ``evaluate --model contextual`` fits it. Both stages are scored on the test file: stage 1 alone is the
single boosted model of the same draw. F1 over all test points together. Replaces the generated block
``oakland-contextual-<grouping>-<subsample>-<context-max>`` of docs/results/oakland.md. About 17 minutes a draw for
three classes on 2 cores.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from terrain_rl.classify.contextual import ContextualPointClassifier
from terrain_rl.classify.datasets import MULTISCALE_K, MULTISCALE_RADII, multiscale_features
from terrain_rl.classify.labels import LabelMapping
from terrain_rl.classify.metrics import class_metrics
from terrain_rl.io import read_points
from terrain_rl.results import require_markers, write_generated

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "oakland.md"


def _row(name, draws, scores) -> str:
    macro = [s["macro_f1"] for s in scores]
    per_class = {label: np.mean([s["f1"][i] for s in scores]) for i, label in enumerate(scores[0]["labels"])
                 if label != "unknown"}
    spread = f" ({min(macro):.3f}–{max(macro):.3f})" if len(macro) > 1 else ""
    return (f"| {name} | {', '.join(map(str, draws))} | {np.mean(macro):.3f}{spread} | "
            + ", ".join(f"{label} {f1:.2f}" for label, f1 in per_class.items()) + " |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "oakland"))
    parser.add_argument("--grouping", default="oakland-3class", choices=("oakland-3class", "oakland-5class"))
    parser.add_argument("--draws", default="0,1", help="training draws (random_state), comma-separated")
    parser.add_argument("--subsample", default="uniform", choices=("uniform", "balanced"),
                        help="how each stage's 150,000 training points are drawn (default uniform, the "
                             "classifier's default)")
    parser.add_argument("--context-max", default="rarest", choices=("rarest", "all"),
                        help="whose largest neighbour probability stage 2 reads (default the rarest class's, the "
                             "classifier's default)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    draws = [int(v) for v in args.draws.split(",")]
    block = f"oakland-contextual-{args.grouping}-{args.subsample}-{args.context_max}"
    require_markers(RESULTS, block)
    files = sorted(Path(args.data).glob("*.xyz_label_conf"))
    if len(files) < 3:
        raise SystemExit(f"need the Oakland part-2 files (.xyz_label_conf), found {len(files)}; give --data")
    began = time.perf_counter()
    mapping = LabelMapping.named(args.grouping)
    clouds = []
    for path in files:
        cloud = read_points(path)
        named, labelled = mapping.apply(cloud.fields["classification"])
        clouds.append((cloud.points, multiscale_features(cloud.points, MULTISCALE_RADII, MULTISCALE_K),
                       named.astype(str), labelled))
    print(f"features of {len(files)} files ({time.perf_counter() - began:.0f} s)", flush=True)
    labels = list(mapping.names)
    first_scores, second_scores = [], []
    for draw in draws:
        truth, first, second = [], [], []
        for test in range(len(files)):
            train = [c for i, c in enumerate(clouds) if i != test]
            model = ContextualPointClassifier(subsample=args.subsample, context_max=args.context_max,
                                              random_state=draw)
            model.fit(*zip(*train, strict=True))
            points, features, named, labelled = clouds[test]
            truth.append(named[labelled])
            first.append(np.asarray(model.first_.predict(features)).astype(str)[labelled])
            second.append(model.predict(points, features)[labelled])
            print(f"draw {draw}: {files[test].name} tested ({time.perf_counter() - began:.0f} s)", flush=True)
        for store, predicted in ((first_scores, first), (second_scores, second)):
            store.append(class_metrics(np.concatenate(truth), np.concatenate(predicted), labels + ["unknown"]))
            store[-1]["macro_f1"] = float(np.mean(store[-1]["f1"][:len(labels)]))
        print(f"draw {draw}: stage 1 macro-F1 {first_scores[-1]['macro_f1']:.3f}, stage 2 "
              f"{second_scores[-1]['macro_f1']:.3f}", flush=True)
    command = "python experiments/oakland_autocontext.py " + shlex.join(
        a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith(str(ROOT.parent)))
    maximum = "every class" if args.context_max == "all" else "the rarest class"
    lines = [f"`{command.strip()}` ({args.grouping}): leave one file out over the {len(files)} part-2 files, "
             f"{time.perf_counter() - began:.0f} s on this machine; each stage's training points a {args.subsample} "
             f"subsample, stage 2 reading the neighbourhood maximum of {maximum}. The contextual model of each "
             "draw, and its stage 1 alone (the single boosted recipe, "
             "fitted on the same draw's points); macro-F1 over the draws' means (range in brackets), per-class F1 "
             "their means.", "",
             "| model | draws | macro-F1 | per-class F1 |", "|---|---|---|---|",
             _row("stage 1 alone (BoostedTerrainClassifier)", draws, first_scores),
             _row("ContextualPointClassifier (both stages)", draws, second_scores)]
    write_generated(RESULTS, block, "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
