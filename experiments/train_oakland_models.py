"""Train the shipped Oakland point models on all ten files of CMU Oakland part 2.

    python experiments/train_oakland_models.py [--data ../shared/data/oakland] [--only oakland-5class]

One BoostedTerrainClassifier per grouping (``oakland-3class``, ``oakland-5class``): ``multiscale_features`` of
each file's own points (radii 0.5, 1 and 2 m and the 10, 25 and 50 nearest neighbours: level with the 1/2/4 m
saliency set leave-one-file-out, in a third of the trees) and the recipe ``POINT_MODEL_PARAMS`` (classes
balanced, 20 rounds of 255-leaf trees), fitted on a seeded subsample of at most 300,000 of the ten files' labelled
points (the leave-one-file-out figures of experiments/oakland_classifier.py use the same recipe on nine files and
150,000 points).
Writes terrain_rl/classify/models/oakland-3class.npz and oakland-5class.npz, loadable as
``terrain_rl.classify.load_model("oakland-3class")``, and prints what each was trained on. About 5 minutes on 2
cores.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from terrain_rl.classify.boosted import BoostedTerrainClassifier
from terrain_rl.classify.datasets import MULTISCALE_K, MULTISCALE_RADII, multiscale_features
from terrain_rl.classify.evaluate import POINT_MODEL_PARAMS
from terrain_rl.classify.labels import LabelMapping
from terrain_rl.classify.persistence import MODELS_DIR
from terrain_rl.features.table import FeatureTable
from terrain_rl.io import read_points

ROOT = Path(__file__).resolve().parents[1]
MAX_TRAIN = 300_000
GROUPINGS = ("oakland-3class", "oakland-5class")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "oakland"))
    parser.add_argument("--only", choices=GROUPINGS, help="train this grouping's model only")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    files = sorted(Path(args.data).glob("*.xyz_label_conf"))
    if len(files) != 10:
        raise SystemExit(f"{args.data}: expected the ten part-2 files, found {len(files)}")
    clouds = [read_points(f) for f in files]
    tables = [multiscale_features(c.points, MULTISCALE_RADII, MULTISCALE_K) for c in clouds]
    for grouping in GROUPINGS:
        if args.only and grouping != args.only:
            continue
        mapping = LabelMapping.named(grouping)
        named = [mapping.apply(c.fields["classification"]) for c in clouds]
        x = np.concatenate([t.values[m] for t, (_, m) in zip(tables, named, strict=True)])
        y = np.concatenate([n[m] for n, m in named]).astype(str)
        if len(y) > MAX_TRAIN:
            keep = np.random.default_rng(0).choice(len(y), MAX_TRAIN, replace=False)
            x, y = x[keep], y[keep]
        began = time.perf_counter()
        model = BoostedTerrainClassifier(**POINT_MODEL_PARAMS, random_state=0)
        model.fit(FeatureTable(x, tables[0].names), y)
        path = MODELS_DIR / f"{grouping}.npz"
        model.save(path)
        counts = dict(zip(*np.unique(y, return_counts=True), strict=True))
        print(f"{path.name}: {len(y)} points of {', '.join(f.stem for f in files)}; classes "
              f"{', '.join(f'{k} {v}' for k, v in counts.items())}; {len(tables[0].names)} features; temperature "
              f"{model.temperature_:.3f}; {time.perf_counter() - began:.0f} s; {path.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
