"""Cost-map benchmark: terrain_rl's pipeline against the straightforward per-cell loop, in the same run.

Workload (issue 2): the paper's main configuration, two interlaced range images of 180 lines × 201 beams
(100° at 0.5°) = 72,360 points, into a 100 × 100 map with ThresholdBaseline, end to end; and 1,000,000 points.
The reference is how the paper's Matlab did it: a boolean mask per cell, ``numpy.cov`` and
``numpy.linalg.eigvalsh`` per cell, and a loop over the 8 neighbours for continuity. Both must agree to 1e-9.

Run: ``python benchmarks/costmap.py [--repeats 200] [--skip-million]``. Prints a Markdown table and the targets
(≥ 500× the reference and ≤ 5 ms median at 72k points, ≤ 10× extra peak memory, agreement ≤ 1e-9); exits 1 if
one is missed.
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from terrain_rl import GridSpec, ThresholdBaseline, bin_points, build_costmap
from terrain_rl.features import grid_features
from terrain_rl.rangeimage import Mount, RangeImage, Reason, ScanPlan, interlace, sensor_rays, to_points
from terrain_rl.results import Target, check_targets

# The per-cell loop lives with the tests, which check the library against it too.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from oracles import paper_reference as reference_features  # noqa: E402

TARGET_SPEEDUP = 500.0
TARGET_MEDIAN_S = 5e-3
TARGET_MEMORY = 10.0
TARGET_AGREEMENT = 1e-9


def scan_like_cloud(seed: int = 0) -> np.ndarray:
    """Two interlaced 180 × 201 images of a gently rolling floor with two boxes, cast analytically."""
    rng = np.random.default_rng(seed)
    plan = ScanPlan(lines=180, tilt_start_deg=-60.0, tilt_end_deg=-6.0, fov_deg=100, resolution_deg=0.5)
    beams = np.radians(plan.beam_angles_deg())
    images = []
    for second in (False, True):
        tilt = np.radians(plan.tilt_angles_deg(second_pass=second))
        origins, dirs = sensor_rays(Mount(), beams, tilt)
        # Intersect with z = 0, then add relief; every ray here points down.
        t = -origins[:, 2:3] / dirs[..., 2]
        ranges = t + rng.normal(0, 0.01, t.shape)
        hit = origins[:, None, :] + t[..., None] * dirs
        box = (np.abs(hit[..., 0] - 3.0) < 0.4) & (np.abs(hit[..., 1] - 0.8) < 0.4)
        ranges = np.where(box, ranges * 0.93, ranges)
        reasons = np.full(ranges.shape, Reason.OK, dtype=np.uint8)
        images.append(RangeImage(ranges, reasons, beams, tilt, np.arange(len(tilt)) * plan.line_period_s,
                                 Mount()))
    return to_points(interlace(*images))


def reference_costmap(points, grid):
    features = reference_features(points, grid)
    return features, ThresholdBaseline().decide(features)


def timed(fn, repeats):
    times = []
    for _ in range(repeats):
        gc.disable()
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
        gc.enable()
    return statistics.median(times), times


def agreement(points, grid):
    ours_features = grid_features(bin_points(points, grid))
    ours = {**ours_features, **ThresholdBaseline().decide(ours_features)}
    ref_features, ref_decision = reference_costmap(points, grid)
    ref = {**ref_features, **ref_decision}
    worst = 0.0
    for name in ("measured_elevation", "roughness", "continuity", "roughness_normalized", "cost", "passable"):
        a, b = ours[name], ref[name]
        if not np.array_equal(np.isnan(a), np.isnan(b)):
            raise AssertionError(f"{name}: unknown cells differ")
        scale = max(np.nanmax(np.abs(b)), 1e-300)
        worst = max(worst, float(np.nanmax(np.abs(a - b)) / scale))
    return worst


def peak_extra_memory(n_points: int) -> float:
    """Extra peak resident memory of one build_costmap, as a multiple of the input array, in a fresh process."""
    code = f"""
import numpy as np, sys
from terrain_rl import build_costmap
rng = np.random.default_rng(0)
pts = rng.uniform([0, 0, 0], [20, 20, 0.1], ({n_points}, 3))
build_costmap(pts[:1000])
def rss(field):
    for line in open('/proc/self/status'):
        if line.startswith(field):
            return int(line.split()[1]) * 1024
before = rss('VmRSS:')
open('/proc/self/clear_refs', 'w').write('5')
build_costmap(pts)
print((rss('VmHWM:') - before) / pts.nbytes)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--skip-million", action="store_true")
    args = parser.parse_args()

    points = scan_like_cloud()
    grid = GridSpec.covering(points)
    build_costmap(points, grid)  # compile / load the kernels
    ours_72k, _ = timed(lambda: build_costmap(points, grid), args.repeats)
    start = time.perf_counter()
    reference_costmap(points, grid)
    ref_72k = time.perf_counter() - start
    worst = agreement(points, grid)
    mem_72k = peak_extra_memory(len(points))

    rows = [("72,360 points (2 × 180 × 201, interlaced)", ours_72k, ref_72k, "measured", mem_72k)]
    if not args.skip_million:
        rng = np.random.default_rng(1)
        million = rng.uniform([0, 0, 0], [20, 20, 0.1], (1_000_000, 3))
        grid_m = GridSpec.covering(million)
        ours_m, _ = timed(lambda: build_costmap(million, grid_m), max(5, args.repeats // 20))
        # The reference's mask per cell costs the same for every cell: time 200 cells and scale to 10,000.
        sub_grid = GridSpec(grid_m.origin, grid_m.resolution, (2, 100))
        start = time.perf_counter()
        reference_features(million, sub_grid)
        ref_m = (time.perf_counter() - start) * grid_m.size / sub_grid.size
        rows.append(("1,000,000 points", ours_m, ref_m, "extrapolated from 200 cells", peak_extra_memory(1_000_000)))

    print(f"Cost-map benchmark — {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"numpy {np.__version__}, one thread\n")
    print("| workload | terrain_rl median | per-cell loop reference | speed-up | reference timing | "
          "extra peak memory / input |")
    print("|---|---|---|---|---|---|")
    for name, ours, ref, how, mem in rows:
        print(f"| {name} | {ours * 1e3:.2f} ms | {ref * 1e3:.0f} ms | {ref / ours:,.0f}× | {how} | {mem:.2f}× |")
    print(f"\nmax relative difference to the reference (elevation, roughness, continuity, normalised roughness, "
          f"cost, passable): {worst:.2e}")
    targets = [
        Target("speed-up over the per-cell loop, 72k points", ref_72k / ours_72k, ">=", TARGET_SPEEDUP, "×"),
        Target("median per 72k-point map", ours_72k * 1e3, "<=", TARGET_MEDIAN_S * 1e3, " ms"),
        *(Target(f"extra peak memory / input, {name}", mem, "<=", TARGET_MEMORY, "×") for name, *_, mem in rows),
        Target("max relative difference to the reference", worst, "<=", TARGET_AGREEMENT),
    ]
    return check_targets(targets)


if __name__ == "__main__":
    sys.exit(main())
