"""``terrain-rl costmap INPUT -o map.npz``: a point cloud or range image → the paper's cost map."""

from __future__ import annotations

import time

from ._common import print_summary


def add_parser(subparsers):
    p = subparsers.add_parser(
        "costmap", help="build the paper's cost map from a point cloud or range image",
        description="Build the paper's cost map (ThresholdBaseline: 10 cm step, 0.5 normalised roughness) "
        "from a point cloud (.npy/.npz/.xyz/.csv/.txt/.ply/.las/.laz) or a range image (.npz from "
        "`terrain-rl simulate` or `terrain-rl scan`).",
    )
    p.add_argument("input", help="point cloud or range image file")
    p.add_argument("-o", "--output", default="map.npz", help="cost map to write (.npz; default map.npz)")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--cells", type=int, default=100, help="cells per side of the grid (default 100, the paper's)")
    size.add_argument("--resolution", type=float, help="cell size in metres instead of --cells")
    p.add_argument("--continuity", type=float, default=0.10, help="continuity threshold in metres (default 0.10)")
    p.add_argument("--roughness", type=float, default=0.5, help="normalised roughness threshold (default 0.5)")
    p.add_argument("--normalization", choices=("minmax", "rank", "fixed"), default="minmax",
                   help="how roughness is normalised (default minmax)")
    p.add_argument("--min-points", type=int, default=5, help="fewest points per cell for PCA (default 5)")
    p.add_argument("--step", choices=("plane", "paper"), default="plane",
                   help="the step test: with the local plane removed and the rover's 20° slope limit (plane, "
                        "default: a smooth slope passes at any cell size), or the paper's raw neighbour "
                        "difference (paper: any slope steeper than the threshold over one cell is lethal)")
    p.add_argument("--figure", help="write the paper's four panels to this PNG")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..decision import ThresholdBaseline, build_costmap
    from ..io import load_points

    start = time.perf_counter()
    points, source = load_points(args.input)
    from ..rover import K10

    method = ThresholdBaseline(continuity_threshold=args.continuity, roughness_threshold=args.roughness,
                               normalization=args.normalization, min_points=args.min_points, step=args.step,
                               slope_threshold=K10.max_slope if args.step == "plane" else None)
    cost_map = build_costmap(points, method=method, cells=args.cells if args.resolution is None else None,
                             resolution=args.resolution, source=source)
    cost_map.save(args.output)
    print(f"wrote {args.output}")
    if args.figure:
        from ..plotting import paper_panels

        paper_panels(cost_map, args.figure, title=str(args.input))
        print(f"wrote {args.figure}")
    print_summary(cost_map, time.perf_counter() - start)
    return 0
