"""Regenerate the classifier-vs-threshold table and figures of the README.

    python experiments/classifier_vs_threshold.py [--data ../shared/data/las] [--quick]

Writes docs/results/classifier_vs_threshold.md (+ .json with every number), docs/figures/confusion_*.png and the
trained per-cell classifier shipped with the package (terrain_rl/classify/models/saliency_cells.npz).
The synthetic seeds are fixed in terrain_rl.classify.evaluate (TRAIN_SEEDS, TEST_SEEDS); everything else is
seeded, so a rerun gives the same numbers (timings aside). About 2–3 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from terrain_rl.classify.evaluate import run_evaluation

ROOT = Path(__file__).resolve().parents[1]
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
    args = parser.parse_args(argv)
    data = Path(args.data)
    pairs = [(data / a, data / b) for a, b in PAIRS if (data / a).is_file() and (data / b).is_file()]
    if not pairs:
        print(f"no labelled LAS samples under {data}; running the synthetic benchmark only")
    start = time.perf_counter()
    run_evaluation(las_pairs=pairs, quick=args.quick, out_md=args.out, figure_dir=args.figures,
                   model_path=None if args.quick else args.model)
    print(f"done in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
