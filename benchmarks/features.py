"""Per-point feature and classification benchmark, with pgeof as the in-run reference.

Workload (issue 6): 100,000 points of a noisy rolling surface (30 × 30 m, 1 cm noise) with about 20
neighbours each — a 0.24 m radius, and k = 20 nearest neighbours — end to end (k-d tree, neighbours,
covariances, eigenvalues, features). The reference is pgeof (the fastest per-point eigen-feature library on
PyPI we know of; C++/Eigen with nanoflann), given the same neighbourhoods and including its own neighbour
search. Everything runs pinned to one CPU (one thread). Then classification: fitted SaliencyGMMClassifiers
of the sizes used here (the per-point model of the LAS benchmark, and the 19-feature cell model) predicting
1,000,000 rows.

Run: ``python benchmarks/features.py [--repeats 5]``. Prints a Markdown table. Targets: features at least as
fast as pgeof on one thread (both neighbourhoods); classification ≥ 1,000,000 points/s (every model size).
Exits 1 if one is missed, or if pgeof is not installed (``pip install -e ".[bench]"``): then the feature
target is not measured.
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

import numpy as np  # noqa: E402

from terrain_rl.classify import SaliencyGMMClassifier  # noqa: E402
from terrain_rl.features.cells import CELL_FEATURES  # noqa: E402
from terrain_rl.features.points import point_features  # noqa: E402
from terrain_rl.results import Target, check_targets  # noqa: E402

N_POINTS = 100_000
SIDE = 30.0
RADIUS = float(np.sqrt(20 / (np.pi * N_POINTS / SIDE**2)))  # ≈ 20 neighbours on the surface
K = 20
TARGET_RATIO = 1.0
TARGET_POINTS_PER_S = 1_000_000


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


def classification_rate(repeats, n_features, n_classes, n_components, covariance_type):
    """Seconds for SaliencyGMMClassifier.predict on 1,000,000 rows of a model of the given size."""
    rng = np.random.default_rng(1)
    centres = rng.normal(0, 3, (n_classes, n_features))
    X = np.vstack([c + rng.normal(0, 1, (1500, n_features)) for c in centres])
    y = np.repeat(np.arange(n_classes), 1500)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = SaliencyGMMClassifier(n_components=n_components, covariance_type=covariance_type,
                                      random_state=0).fit(X, y)
    rows = centres[rng.integers(0, n_classes, 1_000_000)] + rng.normal(0, 1, (1_000_000, n_features))
    best, median = best_of(lambda: model.predict(rows), repeats)
    return rows.shape[0], best, median


#: Model sizes: the real-data per-point model (evaluate.las_features: 4 features, 3 classes, diagonal) and
#: the synthetic benchmark's cell model (19 cell features, 7 classes, full covariances).
MODELS = (
    ("per-point model: 4 features, 3 classes × 4 diag components", (4, 3, 4, "diag")),
    ("per-point model, full covariances: 4 features, 3 classes × 4 components", (4, 3, 4, "full")),
    (f"cell model: {len(CELL_FEATURES)} features, 7 classes × 4 full components", (len(CELL_FEATURES), 7, 4, "full")),
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="per-point features and classification benchmark")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    cpu = sorted(os.sched_getaffinity(0))[0]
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
    print()
    print("| SaliencyGMMClassifier.predict, 1,000,000 rows | best / median (s) | points/s | target ≥ 1,000,000/s |")
    print("|---|---:|---:|---|")
    for label, size in MODELS:
        n, best, median = classification_rate(args.repeats, *size)
        targets.append(Target(f"classification, {label}", n / best, ">=", TARGET_POINTS_PER_S, " points/s"))
        print(f"| {label} | {best:.3f} / {median:.3f} | {n / best:,.0f} | "
              f"{'met' if targets[-1].met else 'missed'} |")
    return check_targets(targets)


if __name__ == "__main__":
    raise SystemExit(main())
