"""README figure: a lunar terrain, its simulated tilting-LMS200 scan, and the cost map of that scan.

Three panels side by side: the terrain's height (with its ground-truth hazards outlined), the scan's points
in the world frame coloured by height, and ThresholdBaseline's cost map (lethal cells dark red, unknown
white). The scan is the paper's main configuration (two interlaced 180-line images, 180° at 0.5°), cm units.

Run: ``python experiments/lunar_scan_figure.py [--seed 3] [--out docs/figures/lunar_scan.png]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from terrain_rl import ThresholdBaseline, build_costmap  # noqa: E402
from terrain_rl.rangeimage import (
    ScanPlan,  # noqa: E402
    world_points,  # noqa: E402
)
from terrain_rl.sim.lidar import SimulatedLidar  # noqa: E402
from terrain_rl.sim.presets import generate_terrain  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", default="docs/figures/lunar_scan.png")
    args = parser.parse_args(argv)

    terrain = generate_terrain(args.seed, preset="lunar")
    plan = ScanPlan(lines=180, fov_deg=180.0, resolution_deg=0.5, interlaced=True, units="cm")
    image = SimulatedLidar(terrain, seed=args.seed).scan(plan)
    points = world_points(image)
    cost = build_costmap(points, method=ThresholdBaseline(), resolution=0.1)
    kind, lethal = terrain.hazards()

    view = (-1.0, 10.0, -6.0, 6.0)
    plt.rcParams["axes.titlesize"] = 10
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.4), constrained_layout=True)
    ax = axes[0]
    im = ax.imshow(terrain.height, origin="lower", extent=terrain.grid.extent, cmap="gist_earth")
    xs, ys = terrain.grid.cell_centers()
    ax.contour(xs, ys, lethal.astype(float), levels=[0.5], colors="crimson", linewidths=0.6)
    ax.plot(0, 0, marker=">", color="k", markersize=9)
    ax.set_title(f"lunar terrain, seed {args.seed} (hazards outlined)")
    fig.colorbar(im, ax=ax, shrink=0.8, label="height, m")
    ax = axes[1]
    order = np.argsort(points[:, 2])
    sc = ax.scatter(points[order, 0], points[order, 1], c=points[order, 2], s=0.15, cmap="gist_earth",
                    rasterized=True)
    ax.set_title(f"simulated LMS200 scan, {image.shape[0]} × {image.shape[1]}, {len(points):,} echoes")
    fig.colorbar(sc, ax=ax, shrink=0.8, label="height, m")
    ax = axes[2]
    shown = np.where(cost.known, np.where(cost.lethal, 1.0, cost.cost * 0.6), np.nan)
    cmap = plt.get_cmap("RdYlGn_r").copy()
    cmap.set_bad("white")
    im = ax.imshow(shown, origin="lower", extent=cost.grid.extent, cmap=cmap, vmin=0, vmax=1)
    ax.set_title("cost map, ThresholdBaseline (unknown white)")
    fig.colorbar(im, ax=ax, shrink=0.8, label="cost")
    for ax in axes:
        ax.set_xlim(view[:2])
        ax.set_ylim(view[2:])
        ax.set_aspect("equal")
        ax.set_xlabel("x, m")
        ax.set_ylabel("y, m")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
