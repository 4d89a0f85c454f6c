"""Which tree shape the boosted point models use: leave-one-file-out accuracy and prediction speed, side by side.

    python experiments/oakland_tree_shapes.py [--data ../shared/data/oakland]

The shipped point models' features (``multiscale_features``: radii 0.5/1/2 m and the 10/25/50 nearest
neighbours) on CMU Oakland part 2, Vandapel's three classes, leave one file out exactly as
experiments/oakland_classifier.py does it (each file the test file once, the boosted trees fitted on a seeded
subsample of at most 150,000 of the other nine files' points, two subsample draws, the same draws for every
shape, so the shapes are compared pair by pair). For each shape (rounds × leaves per tree, learning rate) it
reports the macro-F1 and linear-class F1 of each draw, and the prediction speed of the same shape fitted on a
150,000-point subsample of all ten files, on 200,000 rows of real Oakland features (the test crop's, as
benchmarks/features.py measures the shipped model), on one thread and on two. Replaces the generated block
``oakland-tree-shapes`` of docs/results/oakland.md. About 30 minutes on an idle 2-core machine.
"""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path

import numpy as np

from terrain_rl.classify.boosted import BoostedTerrainClassifier
from terrain_rl.classify.datasets import MULTISCALE_K, MULTISCALE_RADII, multiscale_features
from terrain_rl.classify.evaluate import POINT_MODEL_PARAMS
from terrain_rl.classify.labels import LabelMapping
from terrain_rl.features.table import FeatureTable
from terrain_rl.io import read_points
from terrain_rl.results import write_generated

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oakland_classifier import RESULTS, leave_one_file_out, oakland_files  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BLOCK = "oakland-tree-shapes"
CROP = ROOT / "tests" / "data" / "oakland" / "oakland_part2_ai_crop.xyz_label_conf"
#: (rounds, leaves per tree, learning rate): the earlier recipe, and fewer rounds of larger trees.
SHAPES = ((60, 63, 0.15), (20, 255, 0.3), (12, 511, 0.4))
MAX_TRAIN = 150_000
DRAWS = (0, 1)
PREDICT_ROWS = 200_000


def _learner(rounds, leaves, rate):
    return BoostedTerrainClassifier(max_iter=rounds, max_leaf_nodes=leaves, learning_rate=rate,
                                    class_weight=POINT_MODEL_PARAMS["class_weight"], random_state=0)


def _rows_per_second(model, rows, threads):
    model.set_params(n_jobs=threads)
    model.predict(rows[:1000])  # the kernels loaded
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        model.predict(rows)
        best = min(best, time.perf_counter() - start)
    return len(rows) / best


def main(argv=None) -> int:
    argv, files = oakland_files(argv, __doc__.splitlines()[0], BLOCK)
    mapping = LabelMapping.named("oakland-3class")
    clouds = [read_points(f) for f in files]
    tables = [multiscale_features(c.points, MULTISCALE_RADII, MULTISCALE_K) for c in clouds]
    named = [mapping.apply(c.fields["classification"]) for c in clouds]
    x_of = [t.values[m] for t, (_, m) in zip(tables, named, strict=True)]
    y_of = [n[m].astype(str) for n, m in named]
    columns = tables[0].names
    crop = multiscale_features(read_points(CROP).points, MULTISCALE_RADII, MULTISCALE_K).values
    rows = np.ascontiguousarray(np.resize(crop, (PREDICT_ROWS, crop.shape[1])))
    x_all, y_all = np.concatenate(x_of), np.concatenate(y_of)
    keep_all = np.random.default_rng(0).choice(len(y_all), min(MAX_TRAIN, len(y_all)), replace=False)
    labels = list(mapping.names) + ["unknown"]
    results = []
    for rounds, leaves, rate in SHAPES:
        began = time.perf_counter()
        draws = []
        for draw in DRAWS:
            metrics = leave_one_file_out(lambda shape=(rounds, leaves, rate): _learner(*shape), x_of, y_of, columns,
                                         labels, MAX_TRAIN, draw)
            draws.append((metrics["macro_f1"], metrics["f1"][labels.index("linear")]))
        model = _learner(rounds, leaves, rate).fit(FeatureTable(x_all[keep_all], columns), y_all[keep_all])
        speed = {threads: _rows_per_second(model, rows, threads) for threads in (1, 2)}
        results.append({"shape": (rounds, leaves, rate), "draws": draws, "trees": int(model.forest_["tree_class"].size),
                        "speed": speed})
        print(f"{rounds} rounds × {leaves} leaves (rate {rate}): macro-F1 "
              f"{', '.join(f'{m:.3f}' for m, _ in draws)}, linear {', '.join(f'{v:.2f}' for _, v in draws)}; "
              f"{speed[1] / 1e6:.2f} / {speed[2] / 1e6:.2f} M rows/s; {time.perf_counter() - began:.0f} s",
              flush=True)
    lines = [f"`{shlex.join(['python', 'experiments/oakland_tree_shapes.py', *argv])}`: boosted trees on "
             "multiscale_features, three classes, leave one file out over the "
             f"{len(files)} part-2 files with {len(DRAWS)} training subsample draws of at most {MAX_TRAIN:,} points "
             "(the same draws for every shape); speed: each shape fitted on a subsample of all ten files, "
             f"predicting {PREDICT_ROWS:,} rows of real Oakland features (best of 3).", "",
             "| rounds × leaves (learning rate) | trees | macro-F1 per draw | mean | linear F1 per draw | "
             "M rows/s, 1 thread | M rows/s, 2 threads |", "|---|---|---|---|---|---|---|"]
    for r in results:
        rounds, leaves, rate = r["shape"]
        lines.append(f"| {rounds} × {leaves} ({rate:g}) | {r['trees']} | "
                     f"{', '.join(f'{m:.3f}' for m, _ in r['draws'])} | {np.mean([m for m, _ in r['draws']]):.3f} | "
                     f"{', '.join(f'{v:.2f}' for _, v in r['draws'])} | {r['speed'][1] / 1e6:.2f} | "
                     f"{r['speed'][2] / 1e6:.2f} |")
    text = "\n".join(lines) + "\n"
    write_generated(RESULTS, BLOCK, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
