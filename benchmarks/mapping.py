"""World-map benchmark: one 72k-point scan fused into a TerrainMap, and the 10th scan fused against a rebuild.

Scans: the simulated LMS200 (``SimulatedLidar``) on the ``lunar`` preset (20 m at 5 cm), 2 × 180 × 201 (two
interlaced images of 180 lines over −75° … +15°, 100° at 0.5°: about 72,000 samples), from ten poses along a
line; the map is 0.1 m over the whole terrain (200 × 200 cells). A scan is fused with
``TerrainMap.integrate_image``: its echoes into the cells' statistics, then every beam walked through the grid
(no-echo beams to the LMS200's 8.183 m), so the visibility walk is included. The kernels are single-threaded.

Figures: milliseconds per 72k-point scan (median over repeats, each into its own copy of a map that already holds
the earlier scans, copied before the clock starts), on the 0.1 m map and on a 0.25 m one (the envs' cell size),
and the first scan into an empty map (where the walk can cross few blocks of cells whole);
the 10th scan fused into the map of the first nine, against the same map rebuilt from all ten scans' rays and
points in one fresh TerrainMap (the same run, the same content, so the ratio is what fusing saves); for scale,
``bin_points`` over all ten scans' points (a rebuild without visibility); and one line of 201 beams fused as
``LineFuser`` gets it from the drivers (its p99 is how long after the last line the map is ready).

Run: ``python benchmarks/mapping.py [--repeats 15] [--write]``. Prints a Markdown table and the targets (with
``--write``, also into the generated block ``mapping-benchmark`` of docs/results/mapping_benchmark.md and the
README); exits 1 if one is missed.
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from terrain_rl.features.grid import bin_points
from terrain_rl.grid import GridSpec
from terrain_rl.mapping import TerrainMap
from terrain_rl.mapping.stream import LineFuser
from terrain_rl.rangeimage import ScanPlan, world_points
from terrain_rl.results import Target, check_targets, require_markers, write_generated
from terrain_rl.sim.lidar import SimulatedLidar
from terrain_rl.sim.presets import generate_terrain

TARGET_SCAN_MS = 10.0
TARGET_FUSE_VS_REBUILD = 10.0
TARGET_LINE_MS = 2.0
PLAN = ScanPlan(lines=180, tilt_start_deg=-75.0, tilt_end_deg=15.0, fov_deg=100.0, resolution_deg=0.5,
                interlaced=True)


def timed(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--write", action="store_true", help="write the table into the docs' generated blocks")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    root = Path(__file__).resolve().parents[1]
    outputs = (root / "docs" / "results" / "mapping_benchmark.md", root / "README.md")
    if args.write:
        for path in outputs:
            require_markers(path, "mapping-benchmark")
    terrain = generate_terrain(7, size_m=20.0, resolution=0.05, preset="lunar")
    grid = GridSpec(origin=terrain.grid.origin, resolution=0.1, shape=(200, 200))
    x0, _, y0, _ = terrain.grid.extent
    poses = [(x0 + 4.0 + 1.2 * k, y0 + 10.0, 0.0) for k in range(10)]
    images = [SimulatedLidar(terrain, pose=pose, seed=k).scan(PLAN) for k, pose in enumerate(poses)]
    samples = int(np.mean([im.ranges.size for im in images]))

    warm = TerrainMap(grid)
    warm.integrate_image(images[0])  # compiles the kernels
    nine = TerrainMap(grid)
    for image in images[:9]:
        nine.integrate_image(image)

    def fused_into_copies(base, image, repeats):
        """Median time of fusing ``image`` into fresh copies of ``base``, the copies made before the clock
        starts (timing copy + fuse and subtracting the copy's time doubles the noise)."""
        copies = [base.copy() for _ in range(repeats)]
        times = []
        for target in copies:
            start = time.perf_counter()
            target.integrate_image(image)
            times.append(time.perf_counter() - start)
        return statistics.median(times)

    def rebuild():
        fresh = TerrainMap(grid)
        for image in images:
            fresh.integrate_image(image)

    points = np.concatenate([world_points(im) for im in images])
    coarse = GridSpec(origin=grid.origin, resolution=0.25, shape=(80, 80))
    coarse_nine = TerrainMap(coarse)
    for image in images[:9]:
        coarse_nine.integrate_image(image)
    coarse_s = fused_into_copies(coarse_nine, images[9], args.repeats)

    # streaming: each line of the 10th scan fused as it would arrive from the drivers
    class Line:
        def __init__(self, image, i):
            self.tilt_rad, self.ranges, self.reasons = image.tilt_angles[i], image.ranges[i], image.reasons[i]

    last = images[9]
    line_times = []
    for _ in range(max(3, args.repeats // 3)):
        fuser = LineFuser(nine.copy(), last.mount, last.beam_angles, last.pose)
        for i in range(last.ranges.shape[0]):
            fuser(Line(last, i))
            line_times.append(fuser.last_seconds)
    line_s = statistics.median(line_times)
    line_max_s = float(np.percentile(line_times, 99))
    scan_s = fused_into_copies(nine, images[9], args.repeats)
    # the first scan into an empty map: every block holds unseen cells, so no ray crosses a block whole
    first_s = fused_into_copies(TerrainMap(grid), images[0], args.repeats)
    rebuild_s = timed(rebuild, max(3, args.repeats // 3))
    bin_s = timed(lambda: bin_points(points, grid), args.repeats)
    result = nine.copy().integrate_image(images[9])

    ratio = rebuild_s / scan_s
    lines = [
        f"`{shlex.join(['python', 'benchmarks/mapping.py', *argv])}` on {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores (kernels single-threaded). Scan: 2 × 180 × 201 = {samples} samples, "
        f"{result.rays} rays walked, {result.cell_visits} cell visits, {result.fused} points fused; map 200 × 200 "
        "at 0.1 m.", "",
        "| what | time (ms) |", "|---|---|",
        f"| fuse one 72k-sample scan (the 10th into the map of 9), walk included | {scan_s * 1e3:.2f} |",
        f"| fuse the first scan into an empty map (its rays cross few blocks whole) | {first_s * 1e3:.2f} |",
        f"| rebuild the map from all 10 scans (a fresh TerrainMap, walk included) | {rebuild_s * 1e3:.1f} |",
        f"| bin_points over all 10 scans' points (no visibility) | {bin_s * 1e3:.1f} |",
        f"| fuse one 72k-sample scan into a 0.25 m map (80 × 80, the envs' cell size) | {coarse_s * 1e3:.2f} |",
        f"| fuse one line of 201 beams as the drivers deliver it (median; p99) | {line_s * 1e3:.3f}; "
        f"{line_max_s * 1e3:.3f} |", "",
        f"Fusing the 10th scan is {ratio:.1f}× cheaper than rebuilding from all 10 scans.",
    ]
    text = "\n".join(lines)
    print(text + "\n")
    if args.write:
        for path in outputs:
            write_generated(path, "mapping-benchmark", text + "\n")
    return check_targets([
        Target("integrate one 72k-point scan, visibility walk included", scan_s * 1e3, "<=", TARGET_SCAN_MS,
               " ms"),
        Target("fusing the 10th scan vs rebuilding from all 10", ratio, ">=", TARGET_FUSE_VS_REBUILD, "×"),
        Target("map ready after the last line (p99 of one line's fusing)", line_max_s * 1e3, "<=", TARGET_LINE_MS,
               " ms"),
    ])


if __name__ == "__main__":
    raise SystemExit(main())
