"""``terrain-rl map INPUT [INPUT ...] -o world.npz``: several scans fused into one world map, or a survey's tiles
mapped in parallel (``--workers N`` / ``--scheduler ADDRESS``, on Dask: :mod:`terrain_rl.scale`)."""

from __future__ import annotations

import math
import time

from ._common import add_cloud_arguments, check_figure, check_output, file_identity, print_missing, save_map_and_figure


def add_parser(subparsers):
    p = subparsers.add_parser(
        "map", help="fuse several range images or point clouds into one world map (TerrainMap)",
        description="Fuse range images (.npz from `terrain-rl simulate` or `terrain-rl scan`, placed by their own "
                    "pose) and point clouds (any format `terrain-rl costmap` reads, in the base frame, each placed "
                    "by a --pose) into one world-frame TerrainMap: every scan's points into per-cell statistics, "
                    "its rays walked through the grid (unseen, swept, seen). Point clouds given no --pose are "
                    "tiles of a survey already in one world frame (e.g. LAS/LAZ tiles): each tile is read and "
                    "binned on its own, on Dask workers with --workers or --scheduler, and the tile maps are "
                    "merged exactly. Writes the world map's cost map.",
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="range images and point clouds")
    p.add_argument("-o", "--output", required=True, help="cost map to write (.npz)")
    p.add_argument("--pose", action="append", default=[], metavar="X,Y,Z,YAW",
                   help="where a scan was taken (m, m, m, degrees), once per INPUT in order; needed for point "
                        "clouds, and overrides a range image's own pose")
    p.add_argument("--resolution", type=float, default=0.1, help="cell size in metres (default 0.1)")
    p.add_argument("--bounds", metavar="XMIN,YMIN,XMAX,YMAX",
                   help="the map's window in world metres (default: around all the scans' points)")
    add_cloud_arguments(p, formats=False)
    p.add_argument("--max-cells", type=int, default=None,
                   help="refuse maps of more cells than this (default 10 M, about 8 GiB to build)")
    p.add_argument("--step", choices=("plane", "paper"), default="plane",
                   help="the step test (default plane: the local plane removed, the rover's slope limit)")
    p.add_argument("--figure", help="write the paper's four panels plus visibility and decision to this PNG")
    from ._bags import add_bag_arguments

    add_bag_arguments(p)
    tiles = p.add_argument_group("survey tiles (point clouds without --pose)")
    engine = tiles.add_mutually_exclusive_group()
    engine.add_argument("--workers", type=int, metavar="N",
                        help="map the tiles on a local Dask cluster of N worker processes (pip install "
                             "'terrain-rl[scale]')")
    engine.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="map the tiles on an existing Dask cluster")
    tiles.add_argument("--allow-missing", action="store_true",
                       help="map the tiles that can be read and list the others (default: a tile that cannot be "
                            "read is an error)")
    tiles.add_argument("--classes", metavar="C1,C2,...", help="keep only these LAS classification codes")
    tiles.add_argument("--no-progress", action="store_true", help="no progress bar of the tile tasks")
    p.set_defaults(func=run)


def parse_pose(text: str):
    from ..errors import InputError
    from ..rangeimage import Pose

    try:
        x, y, z, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--pose must be X,Y,Z,YAW (metres and degrees), got {text!r}") from None
    if not all(map(math.isfinite, (x, y, z, yaw))):
        raise InputError(f"--pose must be finite, got {text!r}")
    return Pose(x=x, y=y, z=z, yaw=math.radians(yaw))


def parse_bounds(text: str):
    from ..errors import InputError

    try:
        x0, y0, x1, y1 = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--bounds must be XMIN,YMIN,XMAX,YMAX in metres, got {text!r}") from None
    if not (all(map(math.isfinite, (x0, y0, x1, y1))) and x1 > x0 and y1 > y0):
        raise InputError(f"--bounds must be finite with XMAX > XMIN and YMAX > YMIN, got {text!r}")
    return x0, y0, x1, y1


def bounds_grid(text: str, resolution: float | None = None, cells: int | None = None):
    """The grid over ``--bounds XMIN,YMIN,XMAX,YMAX``: cells of ``resolution`` metres, or ``cells`` of them along
    the longer side; the last column and row reach past XMAX and YMAX where the size does not divide."""
    from ..grid import GridSpec

    x0, y0, x1, y1 = parse_bounds(text)
    if resolution is None:
        resolution = max(x1 - x0, y1 - y0) / cells
    cols, rows = int(math.ceil((x1 - x0) / resolution)), int(math.ceil((y1 - y0) / resolution))
    return GridSpec(origin=(x0, y0), resolution=resolution, shape=(rows, cols))


def load_scans(inputs, poses, units=None, bag_args=None):
    """[(kind, data, pose)] with kind "image" (a RangeImage placed by its pose) or "points" (base-frame points
    and the pose that places them); with ``bag_args`` (--scan-topic or --cloud-topic), every input is a ROS bag
    (:func:`bag_scans`)."""
    import dataclasses
    from pathlib import Path

    from ..errors import InputError
    from ..io import load_points
    from ..rangeimage import RangeImage

    if poses and len(poses) != len(inputs):
        raise InputError(f"give --pose once per INPUT or not at all: {len(inputs)} inputs, {len(poses)} poses")
    scans = []
    for k, name in enumerate(inputs):
        pose = parse_pose(poses[k]) if poses else None
        if bag_args is not None:
            scans.extend(bag_scans(name, bag_args, pose))
            continue
        path = Path(name)
        image = None
        if path.suffix == ".npz":
            try:
                image = RangeImage.load(path)
            except InputError:
                image = None  # not a range image: a point cloud in .npz
        if image is not None:
            if pose is not None:
                image = dataclasses.replace(image, pose=pose)
            if image.pose is None:
                raise InputError(f"{name} is a range image without a pose; give its --pose X,Y,Z,YAW")
            scans.append(("image", image, image.pose))
            continue
        points, _ = load_points(name, units=units)
        if pose is None:
            raise InputError(f"{name} is a point cloud in its scanner's frame; give its --pose X,Y,Z,YAW to place "
                             "it in the world (once per INPUT, in order)")
        scans.append(("points", points, pose))
    return scans


def is_survey(args) -> bool:
    """Tiles of a survey: point clouds with no --pose (or any inputs mapped on workers)."""
    from ..io import is_range_image
    from ._bags import is_bag_request

    if is_bag_request(args):
        return False
    if args.workers is not None or args.scheduler is not None:
        return True
    return not args.pose and not any(is_range_image(name) for name in args.inputs)


def step_method(step: str):
    """The world map's cost method with ``--step`` (paper: the literal continuity, no slope limit)."""
    import dataclasses

    from ..mapping import map_cost_method

    method = map_cost_method()
    return dataclasses.replace(method, step="paper", slope_threshold=None) if step == "paper" else method


def bag_scans(name, args, pose):
    """A bag's sweeps as placed range images (or its clouds as placed points): all at the input's ``pose`` (the
    rover stood still while it scanned, the paper's stop-scan-go), or each sweep where the bag's transforms put
    it (--tf-frames)."""
    import dataclasses

    from ..errors import InputError
    from ..ros import read_point_clouds
    from ._bags import bag_images

    if args.tf_frames and pose is not None:
        raise InputError("place a bag's sweeps by --tf-frames or by --pose, not both")
    if pose is None and not (args.tf_frames and not args.cloud_topic):
        raise InputError(f"{name} is a ROS bag, whose scans are in the sensor's base frame; give its --pose "
                         "X,Y,Z,YAW (once per INPUT, in order), or --tf-frames WORLD,BASE to place its sweeps by "
                         "the bag's transforms")
    if args.cloud_topic:
        return [("points", points, pose) for _, points, _ in read_point_clouds(name, args.cloud_topic)]
    images, _ = bag_images(name, args)
    if pose is None:
        return [("image", image, image.pose) for image in images]
    return [("image", dataclasses.replace(image, pose=pose), pose) for image in images]


def check_distinct_inputs(inputs) -> None:
    """Refuse a file given twice (by another name, a link, a relative path): fused twice, its points would count
    twice, and the map would claim a certainty it does not have (cells cross the decision's point minimum)."""
    from ..errors import InputError

    seen = {}
    for k, name in enumerate(inputs, start=1):
        key = file_identity(name)  # a missing file is left to the reader to name
        if key in seen:
            first, other = seen[key]
            raise InputError(f"{name} (INPUT {k}) is the same file as {other} (INPUT {first}): a scan fused twice "
                             "counts its points twice, which the map would read as twice the certainty; give each "
                             "scan once")
        seen[key] = (k, name)


def run(args) -> int:
    import numpy as np

    from ..errors import InputError
    from ..grid import MAX_CELLS, GridSpec
    from ..mapping import TerrainMap
    from ..rangeimage import Mount, world_points

    start = time.perf_counter()
    check_output(args.output, (".npz",), what="world map", inputs=args.inputs)
    check_distinct_inputs(args.inputs)
    if args.figure:
        check_figure(args.figure)
    if not math.isfinite(args.resolution) or args.resolution <= 0:
        raise InputError(f"--resolution must be a positive number of metres, got {args.resolution}")
    survey = is_survey(args)
    if args.classes and not survey:
        raise InputError("--classes selects the LAS classes of survey tiles; it applies to point clouds given "
                         "without --pose")
    if survey:
        return run_tiles(args, start)
    from ._bags import is_bag_request

    scans = load_scans(args.inputs, args.pose, units=args.units, bag_args=args if is_bag_request(args) else None)
    world = []
    for kind, data, pose in scans:
        world.append(world_points(data) if kind == "image" else pose.to_world(np.asarray(data, dtype=float)))
    if args.bounds:
        grid = bounds_grid(args.bounds, args.resolution)
    else:
        grid = GridSpec.covering(np.concatenate(world), cells=None, resolution=args.resolution,
                                 max_cells=args.max_cells or MAX_CELLS)
    terrain_map = TerrainMap(grid, max_cells=args.max_cells or MAX_CELLS)
    for (kind, data, pose), points in zip(scans, world, strict=True):
        if kind == "image":
            terrain_map.integrate_image(data)
        else:  # a cloud's rays start at the mount's tilt pivot, placed by the pose
            terrain_map.integrate(points, pose.to_world(Mount().pivot[None, :])[0])
    cost_map = terrain_map.cost_map(step_method(args.step))
    cost_map.metadata["source"] = ", ".join(args.inputs)
    from ..plotting import paper_panels

    save_map_and_figure(cost_map, args.output, args.figure,
                        lambda path: paper_panels(cost_map, path, title=f"World map of {len(scans)} scans",
                                                  visibility=True))
    visibility = cost_map["visibility"]
    print(f"wrote {args.output}: {len(scans)} scans fused on {grid.rows} × {grid.cols} cells of "
          f"{grid.resolution:g} m ({terrain_map.count.sum()} surface points, "
          f"{int(terrain_map.overhang.sum())} overhangs kept out)")
    print(f"visibility  {int((visibility == 2).sum())} seen, {int((visibility == 1).sum())} swept, "
          f"{int((visibility == 0).sum())} unseen cells")
    return print_decision(cost_map, args.figure, start)


def run_tiles(args, start: float) -> int:
    """The survey path: every input a tile in the world frame, mapped by :func:`terrain_rl.scale.map_tiles`."""
    import sys

    from ..errors import InputError
    from ..grid import MAX_CELLS
    from ..io import is_range_image
    from ..scale import map_tiles
    from .costmap import parse_classes

    if args.pose:
        raise InputError("--pose places scans; survey tiles (--workers, --scheduler) are already in the world "
                         "frame: drop the --pose options, or map the scans without --workers")
    images = [name for name in args.inputs if is_range_image(name)]
    if images:
        raise InputError(f"{images[0]} is a range image, not a survey tile; fuse range images without --workers")
    grid = bounds_grid(args.bounds, args.resolution) if args.bounds else None

    def dashboard(link):
        print(f"dask        dashboard {link}", flush=True)

    result = map_tiles(args.inputs, grid, resolution=args.resolution, workers=args.workers,
                       scheduler=args.scheduler, units=args.units,
                       classes=parse_classes(args.classes) if args.classes else None,
                       allow_missing=args.allow_missing, progress=not args.no_progress and sys.stdout.isatty(),
                       max_cells=args.max_cells or MAX_CELLS, on_dashboard=dashboard)
    cost_map = result.map.cost_map(step_method(args.step))
    cost_map.metadata["source"] = f"{result.tiles} survey tiles"
    if result.crs:
        cost_map.metadata["crs"] = result.crs
    from ..plotting import paper_panels

    save_map_and_figure(cost_map, args.output, args.figure,
                        lambda path: paper_panels(cost_map, path, title=f"Survey map of {result.tiles} tiles",
                                                  visibility=True))
    grid = result.map.grid
    print(f"wrote {args.output}: {result.tiles} tiles mapped on {grid.rows} × {grid.cols} cells of "
          f"{grid.resolution:g} m ({result.engine})")
    print(f"points      {result.points} read, {result.fused} fused, {result.outside} outside the grid, "
          f"{result.dropped_nonfinite} NaN/inf dropped" + (f", {result.filtered} left out by --classes"
                                                            if args.classes else ""))
    print_missing(result.failed)
    return print_decision(cost_map, args.figure, start)


def print_decision(cost_map, figure, start: float) -> int:
    """The summary's last lines, shared by scans and tiles: the decision's counts (the lethal cells no point fell
    in told apart: guesses from the rays, not sightings), the figure, the time."""
    import numpy as np

    passable = cost_map.passable
    lethal = passable == 0
    unseen = int((lethal & (cost_map["visibility"] < 2)).sum())
    guessed = (f" ({unseen} of them unseen ground: the hidden side of an obstacle, or a shadow deeper than a "
               "step)") if unseen else ""
    print(f"decision    {int((passable == 1).sum())} passable, {int(lethal.sum())} lethal{guessed}, "
          f"{int(np.isnan(passable).sum())} unknown")
    if figure:
        print(f"wrote {figure}")
    print(f"time        {time.perf_counter() - start:.2f} s")
    return 0
