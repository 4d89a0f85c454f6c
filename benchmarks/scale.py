"""Survey tiles on Dask: 2 workers against 1 in the same run, and the merged map against one process's.

Clusters are ``terrain_rl.scale.tiles.local_cluster`` (what ``--workers N`` starts).

Tiles: 8 LAS files of 500,000 points each (a rolling synthetic surface with rocks, 25 m × 25 m per tile, at
UTM-like offsets of 10^6 m, written once into a temporary folder), mapped at 0.25 m by
``terrain_rl.scale.map_tiles``: one task per tile (read the LAS, bin it into a TerrainMap on its window), a
tree of merges. Each engine maps the same tiles ``--repeats`` times on a warm cluster, the 1-worker and the
2-worker runs interleaved so that the machine's drift falls on both (the clusters' start is left out: a team
starts one once for a survey); the figure is the median wall time of a whole run.

Reported: seconds per run in one process (no Dask), on a LocalCluster of 1 worker process and of 2; the ratio 1
worker / 2 workers (target ≥ 1.7×); tiles/s per worker; the merge's share; each worker's peak resident memory
against the size of one tile's points; and the largest difference between the 2-worker map and the
one-process map (target ≤ 1e-9).

Run: ``python benchmarks/scale.py [--repeats 3] [--write]``; with ``--write`` the table also goes into the
generated block ``scale-benchmark`` of docs/results/scale_benchmark.md and the README. Exits 1 if a target is
missed. About two minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "scale_benchmark.md"
README = ROOT / "README.md"
BLOCK = "scale-benchmark"
TILES, POINTS, SIDE, RESOLUTION = 8, 500_000, 25.0, 0.25
OFFSET = np.array([4.5e5, 4.2e6, 0.0])
TARGET_SPEEDUP = 1.7
TARGET_EQUAL = 1e-9


def write_tiles(folder: Path) -> list[str]:
    """8 tiles in a 4 × 2 layout, each a rolling surface with rocks, as LAS."""
    from terrain_rl.io import write_points

    rng = np.random.default_rng(7)
    paths = []
    for k in range(TILES):
        x0, y0 = (k % 4) * SIDE, (k // 4) * SIDE
        xy = rng.uniform([x0, y0], [x0 + SIDE, y0 + SIDE], (POINTS, 2))
        z = 0.4 * np.sin(xy[:, 0] / 7.0) * np.cos(xy[:, 1] / 5.0) + rng.normal(0, 0.01, POINTS)
        rocks = rng.uniform([x0, y0], [x0 + SIDE, y0 + SIDE], (40, 2))
        d = np.min(np.hypot(xy[:, None, 0] - rocks[None, :, 0], xy[:, None, 1] - rocks[None, :, 1]), axis=1)
        z += np.where(d < 0.4, 0.3 * (1 - d / 0.4), 0.0)
        path = folder / f"tile_{k}.las"
        write_points(path, np.column_stack([xy, z]) + OFFSET)
        paths.append(str(path))
    return paths


def peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def rss_mb() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 1e6


def main(argv=None) -> int:
    from dask.distributed import Client

    from terrain_rl.results import Target, check_targets, parse_results_args, write_generated
    from terrain_rl.scale import map_tiles
    from terrain_rl.scale.tiles import local_cluster

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per engine (default 3)")
    args, argv = parse_results_args(parser, argv, (RESULTS, README), BLOCK)
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_tiles(Path(tmp))
        tile_mb = POINTS * 3 * 8 / 1e6
        one_times = []
        for _ in range(args.repeats):
            began = time.perf_counter()
            single = map_tiles(paths, resolution=RESOLUTION)
            one_times.append(time.perf_counter() - began)
        runs, memory, maps, idle, warm_peak = {}, {}, {}, {}, {}
        # both clusters up at once and their runs interleaved, so that the machine's drift (a shared VM's
        # neighbours) falls on both alike; an idle cluster costs its heartbeats only
        with local_cluster(1) as one_cluster, Client(one_cluster) as one_client, \
                local_cluster(2) as two_cluster, Client(two_cluster) as two_client:
            clients = {1: one_client, 2: two_client}
            times = {1: [], 2: []}
            for workers, client in clients.items():
                map_tiles(paths[:workers], resolution=RESOLUTION, client=client)  # imports and kernels warm
                idle[workers] = max(client.run(rss_mb).values())
                warm_peak[workers] = max(client.run(peak_rss_mb).values())
            for _ in range(args.repeats):
                for workers, client in clients.items():
                    began = time.perf_counter()
                    maps[workers] = map_tiles(paths, resolution=RESOLUTION, client=client)
                    times[workers].append(time.perf_counter() - began)
            for workers, client in clients.items():
                runs[workers] = statistics.median(times[workers])
                memory[workers] = max(client.run(peak_rss_mb).values())
        # the merges alone, in one process, on the tile maps of one run
        from terrain_rl.scale.tiles import _tree, combine, map_tile

        results = [map_tile(p, single.map.grid) for p in paths]
        began = time.perf_counter()
        _tree(results, combine)
        merge_s = time.perf_counter() - began
    a, b = single.map.stats(), maps[2].map.stats()
    difference = max(float(np.nanmax(np.abs(a.mean - b.mean))), float(np.nanmax(np.abs(a.covariance - b.covariance))),
                     float(np.nanmax(np.abs(a.z_max - b.z_max))), float(np.abs(a.count - b.count).max()))
    one = statistics.median(one_times)
    speedup = runs[1] / runs[2]
    grid = single.map.grid
    command = shlex.join(["python", "benchmarks/scale.py", *argv])
    text = (f"`{command}` on {platform.machine()}, {os.cpu_count()} cores: {TILES} LAS tiles of {POINTS:,} points "
            f"({SIDE:g} m × {SIDE:g} m each, 10^6 m offsets) mapped at {RESOLUTION:g} m onto {grid.rows} × "
            f"{grid.cols} cells; median of {args.repeats} runs on warm clusters (their start left out), the 1- and "
            "2-worker runs interleaved.\n\n"
            "| engine | s per run | tiles/s per worker | worker memory, warm and idle (MB) | worker peak before the "
            "runs (MB) | worker peak after them (MB) |\n|---|---|---|---|---|---|\n"
            f"| one process (no Dask) | {one:.2f} | {TILES / one:.1f} | – | – | – |\n"
            f"| Dask LocalCluster, 1 worker | {runs[1]:.2f} | {TILES / runs[1]:.1f} | {idle[1]:.0f} | "
            f"{warm_peak[1]:.0f} | {memory[1]:.0f} |\n"
            f"| Dask LocalCluster, 2 workers | {runs[2]:.2f} | {TILES / runs[2] / 2:.1f} | {idle[2]:.0f} | "
            f"{warm_peak[2]:.0f} | {memory[2]:.0f} |\n\n"
            f"2 workers vs 1: **{speedup:.2f}×** (target ≥ {TARGET_SPEEDUP}×). The {TILES - 1} merges of one run "
            f"take {merge_s:.3f} s in one process ({100 * merge_s / one:.1f} % of it). One tile's points are "
            f"{tile_mb:.0f} MB as float64 (laspy reads the records and scales them: a few copies of "
            "that); the peak before the runs is the warm-up's (imports, kernels, "
            "the first tiles); what the runs add to it is what a worker's tiles and merges cost. Largest "
            f"difference between the 2-worker map and the one-process map: {difference:.1e} "
            f"(target ≤ {TARGET_EQUAL:g}).\n")
    print(text)
    if args.write:
        for path in (RESULTS, README):
            write_generated(path, BLOCK, text)
    return check_targets([
        Target("2 workers vs 1", speedup, ">=", TARGET_SPEEDUP, "×"),
        Target("Dask merged map vs one process", difference, "<=", TARGET_EQUAL),
    ])


if __name__ == "__main__":
    raise SystemExit(main())
