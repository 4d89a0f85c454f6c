"""``terrain-rl scan``: a tilting scan from the real LMS200 + tilt unit, or the same code path on emulators."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ._common import add_scan_plan_arguments, check_output, same_file, scan_plan_from_args, seed_value


def add_parser(subparsers):
    p = subparsers.add_parser(
        "scan", help="acquire a range image from the LMS200 on the tilt unit (or from the device emulators)",
        description="Run the paper's acquisition sequence (home, then move / ACK / read scan per line) and write "
                    "the range image. Each line is appended to OUTPUT.lines as it arrives, so an interrupted "
                    "scan can be resumed with --resume.",
    )
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--lms", metavar="PORT", help="LMS200 serial port (device path or pyserial URL)")
    source.add_argument("--emulate", action="store_true",
                        help="run against byte-exact LMS200 and tilt-unit emulators on pseudo-terminals")
    p.add_argument("--tilt", metavar="PORT", help="tilt unit serial port (required with --lms)")
    add_scan_plan_arguments(p, units_default="mm")
    p.add_argument("--baud", type=int, default=38400, help="LMS200 line rate to switch to (default 38400)")
    p.add_argument("--tilt-baud", type=int, default=19200, help="tilt unit line rate (default 19200)")
    p.add_argument("--preset", default="office", help="emulated scene preset (default office)")
    p.add_argument("--seed", type=seed_value, default=0, help="emulated scene seed (default 0)")
    p.add_argument("--realtime", action="store_true", help="emulators keep real device timing")
    record = p.add_mutually_exclusive_group()
    record.add_argument("--resume", action="store_true",
                        help="continue the line record OUTPUT.lines (a torn last record is cut off first)")
    record.add_argument("--overwrite", action="store_true",
                        help="replace an existing line record OUTPUT.lines (refused without this or --resume)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("-o", "--output", required=True, help="range image to write (.npz)")
    p.add_argument("--map", metavar="WORLD.npz",
                   help="also fuse each line into a world map as it arrives and write its cost map here")
    p.add_argument("--pose", default="0,0,0,0", metavar="X,Y,Z,YAW",
                   help="where the rover stands in the world for --map (m, m, m, degrees; default 0,0,0,0)")
    p.add_argument("--map-resolution", type=float, default=0.1, help="cell size of --map in metres (default 0.1)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..drivers.acquisition import check_record_target
    from ..errors import InputError

    plan = scan_plan_from_args(args)
    output = check_output(args.output, (".npz",), what="range image")
    if args.map:
        check_output(args.map, (".npz",), what="world map")
        if same_file(args.map, output):
            raise InputError(f"--map {args.map} is also the range image's output (-o): one would overwrite the "
                             "other; give them different paths")
    record = output.with_name(output.name + ".lines")
    check_record_target(record, resume=args.resume, overwrite=args.overwrite)
    progress = not args.no_progress and sys.stderr.isatty()
    fuser = _line_fuser(args, plan) if args.map else None
    start = time.perf_counter()
    if args.emulate:
        from ..drivers.emulate import emulated_scan
        from ..sim.lidar import SimulatedLidar
        from ..sim.presets import generate_terrain

        record.parent.mkdir(parents=True, exist_ok=True)
        scene = SimulatedLidar(generate_terrain(args.seed, preset=args.preset), seed=args.seed)
        image = emulated_scan(plan, scene, seed=args.seed, realtime=args.realtime, record_path=record,
                              progress=progress, lms_baud=args.baud, resume=args.resume,
                              overwrite=args.overwrite, on_line=fuser)
        source = f"emulators ({args.preset}, seed {args.seed})"
    else:
        if not args.tilt:
            raise InputError("--lms needs --tilt PORT as well (the tilt unit's serial port)")
        from ..drivers.acquisition import TiltingScanner

        with TiltingScanner.open(args.lms, args.tilt, lms_baud=args.baud, tilt_baud=args.tilt_baud,
                                 record_path=record, progress=progress) as scanner:
            image = scanner.scan(plan, resume=args.resume, overwrite=args.overwrite, on_line=fuser)
        source = f"LMS200 {args.lms}, tilt unit {args.tilt}"
    output.parent.mkdir(parents=True, exist_ok=True)
    if fuser is not None:
        image.pose = fuser.pose
    image.save(output)
    timing = image.meta.get("timing", {})
    modelled = timing.get("modelled", {})
    print(f"wrote {output}: {image.shape[0]} lines × {image.shape[1]} beams from {source}")
    print(f"valid       {int(image.valid.sum())} of {image.ranges.size} samples")
    if image.meta.get("record_bytes_dropped"):
        print(f"record      {record}: resumed after dropping {image.meta['record_bytes_dropped']} bytes of a torn "
              "last line (it was scanned again)")
    print(f"time        {time.perf_counter() - start:.2f} s wall, {timing.get('measured_s', 0.0):.2f} s scan; "
          f"modelled on hardware {modelled.get('total_s', 0.0):.2f} s at {modelled.get('baud', 0)} Bd "
          f"(mirror bound {modelled.get('mirror_s', 0.0):.2f} s)")
    if fuser is not None:
        world = fuser.terrain_map.cost_map()
        Path(args.map).parent.mkdir(parents=True, exist_ok=True)
        world.save(args.map)
        visibility = world["visibility"]
        print(f"world map   {args.map}: {fuser.lines} lines fused as they arrived, ready "
              f"{fuser.last_seconds * 1000:.2f} ms after the last line; {int((visibility == 2).sum())} cells seen, "
              f"{int((visibility == 1).sum())} swept")
    return 0


#: The scan command's world map reaches this far (m) from the rover in x and in y.
MAP_REACH_M = 8.0


def _line_fuser(args, plan):
    """A LineFuser into a world map around --pose (in the world frame, the rover's heading ignored for the window)."""
    import math

    import numpy as np

    from ..errors import InputError
    from ..grid import GridSpec
    from ..mapping import TerrainMap
    from ..mapping.stream import LineFuser
    from ..rangeimage import Mount
    from .map import parse_pose

    pose = parse_pose(args.pose)
    resolution = args.map_resolution
    if not math.isfinite(resolution) or resolution <= 0:
        raise InputError(f"--map-resolution must be a positive number of metres, got {resolution}")
    cells = int(math.ceil(2 * MAP_REACH_M / resolution))
    grid = GridSpec(origin=(pose.x - MAP_REACH_M, pose.y - MAP_REACH_M), resolution=resolution,
                    shape=(cells, cells))
    return LineFuser(TerrainMap(grid), Mount(), np.radians(plan.beam_angles_deg()), pose)

