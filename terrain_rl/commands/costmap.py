"""``terrain-rl costmap INPUT -o map.npz``: a point cloud or range image → the paper's cost map."""

from __future__ import annotations

import time

from ._common import add_cloud_arguments, check_figure, check_output, print_summary, save_map_and_figure

#: Inputs larger than this (bytes) get a progress bar on a terminal.
PROGRESS_BYTES = 2_000_000
#: The default extent leaves out this share of the points at each end of x and of y (0.1 % … 99.9 %).
EXTENT_TRIM = 0.001


def add_parser(subparsers):
    p = subparsers.add_parser(
        "costmap", help="build the paper's cost map from a point cloud or range image",
        description="Build the paper's cost map (ThresholdBaseline: 10 cm step, 0.5 normalised roughness) "
        "from a point cloud (.npy/.npz/.xyz/.csv/.txt/.ply/.las/.laz) or a range image (.npz from "
        "`terrain-rl simulate` or `terrain-rl scan`). The grid covers the 0.1–99.9 % quantiles of the points' "
        "x and y widened by a tenth of their span (a few outliers do not stretch it; --full-extent for all of "
        "them) unless --bounds is given.",
    )
    p.add_argument("input", help="point cloud or range image file, or a ROS bag with --scan-topic/--cloud-topic")
    p.add_argument("-o", "--output", default="map.npz", help="cost map to write (.npz; default map.npz)")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--cells", type=int, default=100, help="cells per side of the grid (default 100, the paper's)")
    size.add_argument("--resolution", type=float, help="cell size in metres instead of --cells")
    p.add_argument("--bounds", metavar="XMIN,YMIN,XMAX,YMAX", help="the grid's window in metres")
    p.add_argument("--full-extent", action="store_true",
                   help="size the grid to every point, outliers included (default: the 0.1–99.9 %% quantiles)")
    p.add_argument("--max-range", type=float, metavar="R",
                   help="drop points farther than R metres from the sensor origin (the cloud's frame origin; "
                        "the scanner's base for a range image)")
    p.add_argument("--classes", metavar="C1,C2,...",
                   help="keep only points of these classification codes (e.g. 2,3 for LAS ground and low "
                        "vegetation)")
    add_cloud_arguments(p)
    p.add_argument("--max-cells", type=int, default=None,
                   help="refuse grids of more cells than this (default 10 M, about 4 GiB to build)")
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar (shown for inputs over 2 MB)")
    from ._bags import add_bag_arguments

    add_bag_arguments(p)
    p.set_defaults(func=run)


def parse_classes(text: str) -> list[int]:
    from ..errors import InputError

    try:
        classes = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        classes = []
    if not classes or not all(0 <= c <= 255 for c in classes):
        raise InputError(f"--classes must be classification codes 0 … 255 separated by commas (e.g. 2,3), "
                         f"got {text!r}")
    return classes


def select_points(args, cloud):
    """The points of ``cloud`` that --classes and --max-range keep, and a line saying what they dropped (None if
    nothing)."""
    import numpy as np

    from ..errors import InputError

    points, fields = cloud.points, cloud.fields
    keep = np.ones(len(points), dtype=bool)
    notes = []
    if args.classes:
        classes = parse_classes(args.classes)
        if "classification" not in fields:
            raise InputError(f"{args.input} has no per-point classes; --classes needs a LAS/LAZ file or a cloud "
                             "with a 'classification' field")
        kept = np.isin(fields["classification"], classes)
        present = ",".join(str(int(c)) for c in np.unique(fields["classification"]))
        notes.append(f"{int((~kept).sum())} not of classes {','.join(map(str, classes))}"
                     + ("" if kept.any() else f"; the file's classes are {present}"))
        keep &= kept
    if args.max_range is not None:
        if not np.isfinite(args.max_range) or args.max_range <= 0:
            raise InputError(f"--max-range must be a positive number of metres, got {args.max_range}")
        with np.errstate(invalid="ignore"):
            near = ~(np.linalg.norm(points, axis=1) > args.max_range)  # NaN rows stay for the binning to count
        notes.append(f"{int((~near & keep).sum())} beyond {args.max_range:g} m")
        keep &= near
    if not keep.any():
        raise InputError(f"no point of {args.input} is left after the filters ({'; '.join(notes)})")
    return points[keep], ("; ".join(notes) if notes else None)


def grid_for(args, points):
    """The grid the options describe: --bounds, or the cloud's trimmed (or --full-extent) x-y extent."""
    from ..grid import MAX_CELLS, GridSpec, check_grid_size
    from .map import bounds_grid

    max_cells = args.max_cells or MAX_CELLS
    if args.bounds:
        grid = bounds_grid(args.bounds, args.resolution, args.cells)
        check_grid_size(grid.shape, max_cells=max_cells)  # a GridSpec allocates nothing: the maps come after
        return grid
    trim = 0.0 if args.full_extent else EXTENT_TRIM
    return GridSpec.covering(points, cells=args.cells if args.resolution is None else None,
                             resolution=args.resolution, trim=trim, max_cells=max_cells)


def run(args) -> int:
    import sys
    from pathlib import Path

    import numpy as np
    from tqdm import tqdm

    from ..decision import ThresholdBaseline, build_costmap
    from ..io import load_cloud
    from ..plotting import paper_panels
    from ..rover import K10

    start = time.perf_counter()
    check_output(args.output, (".npz",), what="cost map", inputs=(args.input,))
    if args.figure:
        check_figure(args.figure)
    large = Path(args.input).is_file() and Path(args.input).stat().st_size > PROGRESS_BYTES
    bar = tqdm(total=3, desc="costmap", unit="stage", file=sys.stderr, leave=False,
               disable=args.no_progress or not large or not sys.stderr.isatty())
    bar.set_postfix_str("reading")
    from ._bags import bag_points, is_bag_request

    if is_bag_request(args):
        from ..io import PointCloud

        bag_cloud, source = bag_points(args.input, args)
        cloud = PointCloud(bag_cloud)
    else:
        cloud, source = load_cloud(args.input, units=args.units, format=args.format)
    points, filtered = select_points(args, cloud)
    method = ThresholdBaseline(continuity_threshold=args.continuity, roughness_threshold=args.roughness,
                               normalization=args.normalization, min_points=args.min_points, step=args.step,
                               slope_threshold=K10.max_slope if args.step == "plane" else None)
    grid = grid_for(args, points)
    # The compiled kernels' one-off cost (compiling on first use, loading from numba's cache after), paid on a
    # tiny cloud so that the cost-map time below is the warm one.
    warm_started = time.perf_counter()
    rng = np.random.default_rng(0)
    build_costmap(rng.uniform(0.0, 1.0, (64, 3)), method=method, cells=4)
    warm_up = time.perf_counter() - warm_started
    bar.update(1)
    bar.set_postfix_str("building")
    cost_map = build_costmap(points, grid=grid, method=method, source=source, max_cells=None)
    crs = cloud.units.crs_metadata()
    if crs:
        cost_map.metadata["crs"] = crs
    bar.update(1)
    bar.set_postfix_str("writing")
    save_map_and_figure(cost_map, args.output, args.figure,
                        lambda path: paper_panels(cost_map, path, title=str(args.input)))
    bar.update(1)
    bar.close()
    print(f"wrote {args.output}")
    if args.figure:
        print(f"wrote {args.figure}")
    print(f"input       {source}")
    if filtered:
        print(f"filtered    {filtered}")
    outside = cost_map.metadata.get("points_outside", 0)
    if not args.bounds and not args.full_extent and outside:
        print(f"extent      around the 0.1–99.9 % quantiles of x and y: {outside} outlying points "
              f"({outside / len(points):.2%}) lie outside the grid; --full-extent keeps them")
    print_summary(cost_map, time.perf_counter() - start, warm_up=warm_up)
    return 0
