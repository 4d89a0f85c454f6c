"""``terrain-rl demo``: the main job on built-in defaults, with figures."""

from __future__ import annotations

import time
from pathlib import Path

from ._common import print_summary


def add_parser(subparsers):
    p = subparsers.add_parser(
        "demo", help="run the whole pipeline on a built-in scene and write figures",
        description="Run the pipeline on built-in defaults and write figures and the map to --out.",
    )
    p.add_argument("--out", default="demo_output", help="output folder (default demo_output)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..costmap import build_costmap
    from ..plotting import paper_panels
    from ..scenes import office_points

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    points = office_points(seed=args.seed)
    cost_map = build_costmap(points, source="built-in office scene")
    cost_map.save(out / "costmap.npz")
    paper_panels(cost_map, out / "costmap_panels.png", title="Built-in office scene")
    print(f"wrote {out / 'costmap.npz'} and {out / 'costmap_panels.png'}")
    print_summary(cost_map, time.perf_counter() - start)
    return 0
