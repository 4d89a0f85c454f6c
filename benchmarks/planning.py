"""Planner speed: terrain_rl's two planner backends against a plain heapq A* written here, same process.

``astar`` (the default, compiled A*) and ``mcp`` (skimage's MCP_Geometric, Dijkstra) and the reference all search
the same 8-connected graph with the same edge cost ``ℓ · (c_a + c_b) / 2`` (per-metre cost
``c = 1 + w · cost``, ``inf`` impassable), so their optimal path costs must agree to 1e-6 relative. The reference uses
the admissible, consistent heuristic ``euclidean distance × min(c)``; terrain_rl's A* the (tighter, also
consistent) ``octile distance × min(c)``.

    python benchmarks/planning.py [--sizes 200 1000] [--repeats 3] [--seed 0]

Prints a Markdown table per backend: absolute times, the speed-up ratio (best and slowest run) and the
relative cost difference, then the targets: each backend's slowest plan ≥ 10× faster than the reference at
1000 × 1000, and equal cost (1e-6 relative) on every map. Exits 1 if a target is missed (a run without the
1000 × 1000 map misses the speed targets: they are not measured). Results of a run:
docs/results/planning_benchmark.md.
"""

from __future__ import annotations

import argparse
import heapq
import math
import sys
import time

import numpy as np

from terrain_rl import CostMap, GridSpec
from terrain_rl.planning import PATH_COST_WEIGHT, Planner
from terrain_rl.results import Target, check_targets


def synthetic_map(size: int, seed: int) -> CostMap:
    """Smooth random cost with ~8 % lethal blobs and a few unknown patches."""
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    cost = ndimage.gaussian_filter(rng.random((size, size)), sigma=size / 100 + 1)
    cost = (cost - cost.min()) / (np.ptp(cost) or 1.0)
    blobs = ndimage.gaussian_filter(rng.random((size, size)), sigma=size / 200 + 1)
    passable = np.ones((size, size))
    passable[blobs > np.quantile(blobs, 0.92)] = 0.0
    holes = ndimage.gaussian_filter(rng.random((size, size)), sigma=size / 200 + 1)
    passable[holes > np.quantile(holes, 0.97)] = np.nan
    corner = max(2, size // 50)
    passable[:corner, :corner] = 1.0
    passable[-corner:, -corner:] = 1.0
    layers = {"cost": cost, "passable": passable}
    return CostMap(GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(size, size)), layers)


def astar(costs: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Plain heapq A* on the 8-connected grid; returns the path cost in cell units (inf if none)."""
    rows, cols = costs.shape
    flat = costs.ravel().tolist()
    finite = costs[np.isfinite(costs)]
    h_scale = float(finite.min()) if finite.size else 1.0
    goal_r, goal_c = goal
    moves = [(-1, -1, math.sqrt(2)), (-1, 0, 1.0), (-1, 1, math.sqrt(2)), (0, -1, 1.0), (0, 1, 1.0),
             (1, -1, math.sqrt(2)), (1, 0, 1.0), (1, 1, math.sqrt(2))]
    best = {start[0] * cols + start[1]: 0.0}
    done = set()
    heap = [(math.hypot(start[0] - goal_r, start[1] - goal_c) * h_scale, 0.0, start[0], start[1])]
    inf = math.inf
    while heap:
        _, g, r, c = heapq.heappop(heap)
        index = r * cols + c
        if index in done:
            continue
        if r == goal_r and c == goal_c:
            return g
        done.add(index)
        here = flat[index]
        for dr, dc, step in moves:
            nr, nc = r + dr, c + dc
            if nr < 0 or nr >= rows or nc < 0 or nc >= cols:
                continue
            nindex = nr * cols + nc
            there = flat[nindex]
            if there == inf or nindex in done:
                continue
            ng = g + step * (here + there) / 2.0
            if ng < best.get(nindex, inf):
                best[nindex] = ng
                heapq.heappush(heap, (ng + math.hypot(nr - goal_r, nc - goal_c) * h_scale, ng, nr, nc))
    return inf


BACKENDS = ("astar", "mcp")
TARGET_SIZE, TARGET_SPEEDUP, COST_TOLERANCE = 1000, 10.0, 1e-6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[200, 1000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    # Compile (or load from numba's on-disk cache) before timing anything.
    Planner(synthetic_map(20, args.seed)).plan((0.05, 0.05), (1.95, 1.95))
    print("| map | cells | backend | prepare (ms) | plan (ms) | heapq A* (ms) | speed-up (plan) | "
          "speed-up (worst plan) | speed-up (prepare + plan) | path cost | relative cost difference |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    worst = 0.0
    speedups = {}
    for size in args.sizes:
        cost_map = synthetic_map(size, args.seed)
        res = cost_map.grid.resolution
        start_xy = (0.5 * res, 0.5 * res)
        goal_xy = ((size - 0.5) * res, (size - 0.5) * res)
        timings = {backend: ([], []) for backend in BACKENDS}
        results = {}
        # Interleave the backends so a busy machine slows both alike.
        for _ in range(args.repeats):
            for backend in BACKENDS:
                t0 = time.perf_counter()
                planner = Planner(cost_map, weight=PATH_COST_WEIGHT, unknown="lethal", backend=backend)
                t1 = time.perf_counter()
                result = planner.plan(start_xy, goal_xy)
                t2 = time.perf_counter()
                timings[backend][0].append(t1 - t0)
                timings[backend][1].append(t2 - t1)
                results[backend] = (planner, result)
        for backend, (_, result) in results.items():
            if not result.success:
                print(f"planner ({backend}) failed on {size} × {size}: {result.message}", file=sys.stderr)
                return 1
        costs = results["astar"][0].costs
        ref = []
        for _ in range(max(1, args.repeats if size <= 400 else min(args.repeats, 2))):
            t0 = time.perf_counter()
            reference = astar(costs, (0, 0), (size - 1, size - 1)) * res
            ref.append(time.perf_counter() - t0)
        p_ref = min(ref)
        for backend in BACKENDS:
            prepare, plan = timings[backend]
            result = results[backend][1]
            p_prep, p_plan = min(prepare), min(plan)
            diff = abs(result.cost - reference) / reference
            worst = max(worst, diff)
            speedups[(size, backend)] = (p_ref / p_plan, p_ref / max(plan))
            print(f"| {size} × {size} | {size * size} | {backend} | {p_prep * 1e3:.1f} | {p_plan * 1e3:.1f} | "
                  f"{p_ref * 1e3:.0f} | {p_ref / p_plan:.1f}× | {p_ref / max(plan):.1f}× | "
                  f"{p_ref / (p_prep + p_plan):.1f}× | {result.cost:.4f} | {diff:.1e} |")
    print(f"\nbest of {args.repeats} runs per backend, interleaved (A*: best of {args.repeats} at ≤ 400 cells a "
          f"side, else of at most 2); 'worst plan' is the slowest of the runs against the best reference. Seed "
          f"{args.seed}; weight {PATH_COST_WEIGHT:g}, unknown lethal, no inflation; start and goal at opposite "
          "corners.")
    targets = []
    for backend in BACKENDS:
        best, slowest = speedups.get((TARGET_SIZE, backend), (None, None))
        name = f"{backend} plan vs heapq A*, {TARGET_SIZE} × {TARGET_SIZE}, slowest of {args.repeats} runs"
        if best is not None:
            name += f" (best {best:.1f}×)"
        targets.append(Target(name, slowest, ">=", TARGET_SPEEDUP, "×",
                              note=f"no {TARGET_SIZE} × {TARGET_SIZE} map in --sizes"))
    targets.append(Target("relative path-cost difference, all runs", worst, "<=", COST_TOLERANCE))
    return check_targets(targets)


if __name__ == "__main__":
    sys.exit(main())
