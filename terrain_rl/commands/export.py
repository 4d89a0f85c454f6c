"""``terrain-rl export map.npz --format nav2|occupancy|costmap|geotiff -o DIR``: cost map → files planners and GIS
load."""

from __future__ import annotations

from .plan import add_inflation_arguments, inflation_from_args


def add_parser(subparsers):
    p = subparsers.add_parser(
        "export", help="export a cost map for Nav2 (map_server YAML + image, OccupancyGrid, costmap_2d)",
        description="Export a cost map .npz as a Nav2 map_server YAML + PGM/PNG (nav2), a nav_msgs/OccupancyGrid "
        "int8 array + metadata (occupancy) or a Nav2 costmap_2d uint8 array (costmap). No inflation unless an "
        "inflation option is given (Nav2 inflates on its own). --format geotiff writes every layer as a band of a "
        "GeoTIFF (rasterio; -o may name the .tif) in the CRS of the map's LAS/LAZ input. --format mcap (-o map.mcap) "
        "and rosbag2 (-o a new bag folder) write nav_msgs/OccupancyGrid on /map, grid_map_msgs/GridMap with "
        "every layer on /grid_map and, with --start and --goal, the planned nav_msgs/Path on /plan: Foxglove opens "
        "the MCAP file, and `ros2 bag play` replays either to RViz and Nav2.",
    )
    p.add_argument("map", help="cost map .npz")
    p.add_argument("--format", required=True, choices=("nav2", "occupancy", "costmap", "geotiff", "mcap", "rosbag2"),
                   help="what to write")
    p.add_argument("-o", "--output", required=True, help="output folder (for nav2, also the map's .yaml, the "
                   "image written beside it; for geotiff, also a .tif file)")
    p.add_argument("--name", default="map", help="file name stem (default map)")
    p.add_argument("--mode", default=None, choices=("trinary", "scale", "raw"),
                   help="map_server mode for --format nav2 (default trinary)")
    p.add_argument("--image-format", choices=("pgm", "png"), help="image for --format nav2 (default pgm; png "
                   "in scale mode)")
    p.add_argument("--occupied-thresh", type=float, default=None,
                   help="--format nav2: map_server occupied_thresh (default 0.65)")
    p.add_argument("--free-thresh", type=float, default=None,
                   help="--format nav2: map_server free_thresh (default 0.196)")
    p.add_argument("--cog", action="store_true", help="--format geotiff: a Cloud-Optimized GeoTIFF")
    p.add_argument("--layers", metavar="L1,L2,...",
                   help="--format geotiff, mcap, rosbag2: these layers only (default all)")
    p.add_argument("--start", help="--format mcap, rosbag2: plan from X,Y (m) and add the path on /plan")
    p.add_argument("--goal", help="--format mcap, rosbag2: the plan's goal X,Y (m)")
    p.add_argument("--smooth", action="store_true",
                   help="with --start and --goal: the plan shortcut into straight legs (as `terrain-rl plan --smooth`)")
    p.add_argument("--frame-id", default=None,
                   help="--format occupancy, mcap, rosbag2: the grid's and messages' frame (default map)")
    add_inflation_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..costmap import CostMap
    from ..errors import InputError
    from ..planning.export import export_costmap

    ros = args.format in ("mcap", "rosbag2")
    if args.cog and args.format != "geotiff":
        raise InputError("--cog applies to --format geotiff")
    # map_server's options, and the frame of a ROS message, only where given: the library holds their defaults,
    # and given for another format they would go unread
    nav2_options = {key: value for key, value in (("mode", args.mode), ("image_format", args.image_format),
                                                  ("occupied_thresh", args.occupied_thresh),
                                                  ("free_thresh", args.free_thresh)) if value is not None}
    if nav2_options and args.format != "nav2":
        raise InputError(f"{', '.join('--' + key.replace('_', '-') for key in nav2_options)} apply to --format "
                         f"nav2 (map_server's YAML and image), not {args.format}")
    if args.frame_id is not None and args.format not in ("occupancy", "mcap", "rosbag2"):
        raise InputError(f"--frame-id applies to --format occupancy, mcap and rosbag2, not {args.format}")
    frame = {} if args.frame_id is None else {"frame_id": args.frame_id}
    if args.layers and args.format not in ("geotiff", "mcap", "rosbag2"):
        raise InputError("--layers applies to --format geotiff, mcap and rosbag2")
    if (args.start or args.goal) and not ros:
        raise InputError("--start and --goal add a path to --format mcap and rosbag2")
    if bool(args.start) != bool(args.goal):
        raise InputError("give both --start and --goal to add a planned path")
    if args.smooth and not args.start:
        raise InputError("--smooth shapes the planned path: give --start and --goal with it")
    output, name = nav2_target(args)
    cost_map = CostMap.load(args.map)
    path_xy = planned_path(cost_map, args) if args.start else None
    inflation = inflation_from_args(args, default_on=False)
    files = export_costmap(cost_map, output, args.format, name=name, inflation=inflation, cog=args.cog,
                           layers=[v.strip() for v in args.layers.split(",") if v.strip()] if args.layers else None,
                           path_xy=path_xy, **nav2_options, **frame)
    for path in files:
        print(f"wrote {path}")
    if args.format == "geotiff":
        crs = cost_map.metadata.get("crs")
        crs = cost_map.metadata.get("crs")
        if not crs:
            print("crs         none: the map's input named no CRS (give a georeferenced LAS/LAZ input)")
        else:
            print(f"crs         {'the WKT of the input' if crs.get('wkt') else 'EPSG:' + str(crs.get('epsg'))}, "
                  f"in its own units ({crs.get('horizontal_m', 1.0):g} m each)")
    return 0


def nav2_target(args) -> tuple[str, str]:
    """The folder and file stem to export to. Nav2 users name the map by its YAML (map_server's
    ``yaml_filename``, map_saver's ``-f``): ``--format nav2 -o site.yaml`` writes site.yaml with its image beside
    it, where a folder called site.yaml would be a surprise. A path that is already a folder stays one."""
    from pathlib import Path

    from ..errors import InputError

    output = Path(args.output)
    if args.format != "nav2" or output.suffix.lower() not in (".yaml", ".yml") or output.is_dir():
        return args.output, args.name
    if args.name not in ("map", output.stem):
        raise InputError(f"-o {args.output} names the map's YAML, so its name is {output.stem!r}; --name "
                         f"{args.name!r} says otherwise: give one of them")
    if output.suffix != ".yaml":
        raise InputError(f"-o {args.output}: the map's YAML is written as {output.stem}.yaml; name it so")
    return str(output.parent), output.stem


def planned_path(cost_map, args):
    """The (N, 2) path of ``terrain-rl plan`` from --start to --goal (its default inflation, unknown lethal)."""
    from ..errors import InputError
    from ..planning import Planner
    from .plan import parse_xy

    start, goal = parse_xy(args.start, "start"), parse_xy(args.goal, "goal")
    result = Planner(cost_map, inflation=inflation_from_args(args, default_on=True)).plan(start, goal,
                                                                                          smooth=args.smooth)
    if not result.success:
        raise InputError(f"no plan from {args.start} to {args.goal} ({result.status.value}): {result.message}")
    return result.path
