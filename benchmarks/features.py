"""Per-point feature and classification benchmark, with pgeof as the in-run reference.

Workload (issue 6): 100,000 points of a noisy rolling surface (30 × 30 m, 1 cm noise) with about 20
neighbours each — a 0.24 m radius, and k = 20 nearest neighbours — end to end (k-d tree, neighbours,
covariances, eigenvalues, features). The reference is pgeof (the fastest per-point eigen-feature library on
PyPI we know of; C++/Eigen with nanoflann), given the same neighbourhoods and including its own neighbour
search. The features run pinned to one CPU (one thread). Then classification, on one thread and on every core
of the machine: fitted SaliencyGMMClassifiers of the sizes used here (the per-point model of the LAS
benchmark, and the 19-feature cell model) predicting 1,000,000 rows, and the shipped Oakland point model
(``oakland-3class``, a BoostedTerrainClassifier) on 200,000 rows of real Oakland features (the
test crop's, repeated).

Run: ``python benchmarks/features.py [--repeats 5]``. Prints a Markdown table. Targets (issue 13): features
≥ 1.5× as fast as pgeof on one thread (both neighbourhoods); per-point classification ≥ 1,000,000 points/s
(GMM and boosted), the cell model ≥ 2,000,000 cells/s, on every core. Exits 1 if one is missed, or if pgeof is
not installed (``pip install -e ".[bench]"``): then the feature target is not measured.
"""

from __future__ import annotations

import os

# One thread everywhere (pgeof's OpenMP, BLAS), set before those libraries load.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from terrain_rl.classify import SaliencyGMMClassifier  # noqa: E402
from terrain_rl.features.cells import CELL_FEATURES  # noqa: E402
from terrain_rl.features.points import point_features  # noqa: E402
from terrain_rl.results import Target, check_targets  # noqa: E402

N_POINTS = 100_000
SIDE = 30.0
RADIUS = float(np.sqrt(20 / (np.pi * N_POINTS / SIDE**2)))  # ≈ 20 neighbours on the surface
K = 20
TARGET_RATIO = 1.5
TARGET_POINTS_PER_S = 1_000_000
TARGET_CELLS_PER_S = 2_000_000
OAKLAND_CROP = Path(__file__).resolve().parents[1] / "tests" / "data" / "oakland" / \
    "oakland_part2_ai_crop.xyz_label_conf"


def surface(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, SIDE, (N_POINTS, 2))
    z = 0.3 * np.sin(xy[:, 0] / 3) + 0.2 * np.cos(xy[:, 1] / 2) + rng.normal(0, 0.01, N_POINTS)
    return np.column_stack([xy, z])


def best_of(fn, repeats):
    fn()  # warm-up: numba's cache load, page faults
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times), statistics.median(times)


def pgeof_runs(points):
    try:
        import pgeof
    except ImportError:
        return None
    xyz = np.ascontiguousarray(points - points.min(axis=0), dtype=np.float32)

    def radius():
        index, _ = pgeof.radius_search(xyz, xyz, RADIUS, 64)
        valid = index >= 0
        nn = index[valid].astype(np.uint32)
        ptr = np.concatenate([[0], np.cumsum(valid.sum(axis=1))]).astype(np.uint32)
        return pgeof.compute_features(xyz, nn, ptr, 5)

    def knn():
        index, _ = pgeof.knn_search(xyz, xyz, K)
        nn = index.ravel().astype(np.uint32)
        ptr = np.arange(0, nn.size + 1, K, dtype=np.uint32)
        return pgeof.compute_features(xyz, nn, ptr, 5)

    return {"radius": radius, "knn": knn, "version": getattr(pgeof, "__version__", "installed")}


def classification_rate(repeats, threads, n_features, n_classes, n_components, covariance_type):
    """Seconds for SaliencyGMMClassifier.predict on 1,000,000 rows of a model of the given size."""
    rng = np.random.default_rng(1)
    centres = rng.normal(0, 3, (n_classes, n_features))
    X = np.vstack([c + rng.normal(0, 1, (1500, n_features)) for c in centres])
    y = np.repeat(np.arange(n_classes), 1500)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = SaliencyGMMClassifier(n_components=n_components, covariance_type=covariance_type,
                                      random_state=0, n_jobs=threads).fit(X, y)
    rows = centres[rng.integers(0, n_classes, 1_000_000)] + rng.normal(0, 1, (1_000_000, n_features))
    best, median = best_of(lambda: model.predict(rows), repeats)
    return rows.shape[0], best, median


def boosted_rate(repeats, threads):
    """Seconds for the shipped oakland-3class model's predict on 200,000 rows of real Oakland features."""
    from terrain_rl.classify import load_model
    from terrain_rl.classify.labelling import feature_maker
    from terrain_rl.io import read_points

    model = load_model("oakland-3class").set_params(n_jobs=threads)
    make, radii, k = feature_maker(model)
    features = np.asarray(make(read_points(OAKLAND_CROP).points, radii, k))
    rows = np.ascontiguousarray(np.resize(features, (200_000, features.shape[1])))
    best, median = best_of(lambda: model.predict(rows), repeats)
    return rows.shape[0], best, median


#: Model sizes: the real-data per-point model (evaluate.las_features: 4 features, 3 classes, diagonal) and
#: the synthetic benchmark's cell model (19 cell features, 7 classes, full covariances).
MODELS = (
    ("per-point GMM: 4 features, 3 classes × 4 diag components", (4, 3, 4, "diag"), TARGET_POINTS_PER_S),
    ("per-point GMM, full covariances: 4 features, 3 classes × 4 components", (4, 3, 4, "full"),
     TARGET_POINTS_PER_S),
    (f"cell GMM: {len(CELL_FEATURES)} features, 7 classes × 4 full components", (len(CELL_FEATURES), 7, 4, "full"),
     TARGET_CELLS_PER_S),
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="per-point features and classification benchmark")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    cpus = os.sched_getaffinity(0)
    cpu = sorted(cpus)[0]
    os.sched_setaffinity(0, {cpu})
    points = surface()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        neighbours = point_features(points, radius=RADIUS).neighbors[:, 0].mean()
        ours_r = best_of(lambda: point_features(points, radius=RADIUS, warn=False), args.repeats)
        ours_k = best_of(lambda: point_features(points, k=K, warn=False), args.repeats)
    ref = pgeof_runs(points)
    rows = []
    for label, ours, key in ((f"radius {RADIUS:.3f} m (mean {neighbours:.1f} neighbours)", ours_r, "radius"),
                             (f"k = {K} nearest", ours_k, "knn")):
        if ref is None:
            rows.append((label, ours, None))
        else:
            rows.append((label, ours, best_of(ref[key], args.repeats)))
    machine = platform.processor() or platform.machine()
    print(f"# Per-point features, {N_POINTS:,} points, one thread (CPU {cpu}; {machine})")
    print()
    print("| neighbourhood | terrain_rl best / median (s) | pgeof best / median (s) | pgeof ÷ terrain_rl | target |")
    print("|---|---:|---:|---:|---|")
    targets = []
    for label, ours, theirs in rows:
        ratio = None if theirs is None else theirs[0] / ours[0]
        targets.append(Target(f"features, {label}: pgeof ÷ terrain_rl (best times)", ratio, ">=", TARGET_RATIO,
                              note="pgeof not installed: pip install -e '.[bench]'"))
        if theirs is None:
            print(f"| {label} | {ours[0]:.3f} / {ours[1]:.3f} | not installed | — | {targets[-1].required} |")
        else:
            print(f"| {label} | {ours[0]:.3f} / {ours[1]:.3f} | {theirs[0]:.3f} / {theirs[1]:.3f} | "
                  f"**{ratio:.2f}** | {targets[-1].required}: {'met' if targets[-1].met else 'missed'} |")
    if ref is not None:
        print(f"\npgeof {ref['version']} (float32 coordinates, its own nanoflann search, compute_features).")
    os.sched_setaffinity(0, cpus)
    cores = len(cpus)
    print()
    print(f"| classification | threads | best / median (s) | rows/s | target (on {cores} threads) |")
    print("|---|---:|---:|---:|---|")
    runs = [(label, target, lambda threads, size=size: classification_rate(args.repeats, threads, *size))
            for label, size, target in MODELS]
    from terrain_rl.classify import load_model

    shipped = load_model("oakland-3class")
    runs.append((f"shipped oakland-3class boosted trees ({shipped.forest_['tree_class'].size}), "
                 f"{shipped.n_features_in_} features, real Oakland rows", TARGET_POINTS_PER_S,
                 lambda threads: boosted_rate(args.repeats, threads)))
    for label, target, measure in runs:
        for threads in sorted({1, cores}):
            n, best, median = measure(threads)
            verdict = "—"
            if threads == cores:
                targets.append(Target(f"classification, {label}, {threads} threads", n / best, ">=", target,
                                      " rows/s"))
                verdict = f"≥ {target:,}: {'met' if targets[-1].met else 'missed'}"
            print(f"| {label} | {threads} | {best:.3f} / {median:.3f} | {n / best:,.0f} | {verdict} |")
    return check_targets(targets)


if __name__ == "__main__":
    raise SystemExit(main())
