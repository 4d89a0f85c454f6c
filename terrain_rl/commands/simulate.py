"""``terrain-rl simulate``: scan a procedural terrain with the simulated tilting LMS200, write a RangeImage."""

from __future__ import annotations

import time
from pathlib import Path


def add_parser(subparsers):
    p = subparsers.add_parser(
        "simulate", help="scan a procedural terrain with the simulated LMS200 and write the range image (.npz)",
        description="Generate a terrain (lunar, field or office), stand the rover at its start (map centre, "
                    "facing +x), scan it with the simulated tilting LMS200 and write the RangeImage. Points of "
                    "the image are in the base frame; the pose in the world is in its metadata. "
                    "`terrain-rl costmap OUTPUT` turns it into a cost map.",
    )
    p.add_argument("--preset", default="lunar", help="terrain preset: lunar, field or office (default lunar)")
    p.add_argument("--seed", type=int, default=0, help="terrain and noise seed (default 0)")
    p.add_argument("--size", type=float, default=20.0, help="terrain side, m (default 20)")
    p.add_argument("--terrain-resolution", type=float, default=0.05, help="terrain cell, m (default 0.05)")
    p.add_argument("--lines", type=int, default=90, help="tilt lines (default 90)")
    p.add_argument("--tilt-start", type=float, default=-75.0, help="first tilt angle, degrees, -75 … 15")
    p.add_argument("--tilt-end", type=float, default=15.0, help="last tilt angle, degrees, -75 … 15")
    p.add_argument("--fov", type=float, default=100.0, help="field of view, 100 or 180 degrees (default 100)")
    p.add_argument("--resolution", type=float, default=1.0, help="beam resolution 1, 0.5 or 0.25° (default 1)")
    p.add_argument("--interlaced", action="store_true", help="a second pass offset by half a tilt step")
    p.add_argument("--paper", action="store_true",
                   help="the paper's main configuration: two interlaced 180-line images, 180° at 0.5°")
    p.add_argument("--units", choices=("mm", "cm"), default="cm",
                   help="LMS200 range unit: mm (8.2 m max) or cm (80 m max; default)")
    p.add_argument("--noise", type=float, default=None, help="range noise σ, m (default 0.005, the datasheet)")
    p.add_argument("--exact", action="store_true", help="no noise, quantisation or dropouts")
    p.add_argument("-o", "--output", required=True, help="range image to write (.npz)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..rangeimage import Reason, ScanPlan
    from ..sim.lidar import LidarErrorModel, SimulatedLidar
    from ..sim.terrain import generate_terrain

    if args.paper:
        plan = ScanPlan(lines=180, tilt_start_deg=args.tilt_start, tilt_end_deg=args.tilt_end, fov_deg=180.0,
                        resolution_deg=0.5, interlaced=True, units=args.units)
    else:
        plan = ScanPlan(lines=args.lines, tilt_start_deg=args.tilt_start, tilt_end_deg=args.tilt_end,
                        fov_deg=args.fov, resolution_deg=args.resolution, interlaced=args.interlaced,
                        units=args.units)
    if args.exact:
        errors = LidarErrorModel.exact()
    elif args.noise is not None:
        errors = LidarErrorModel(noise_sigma=args.noise)
    else:
        errors = LidarErrorModel()
    start = time.perf_counter()
    terrain = generate_terrain(args.seed, size_m=args.size, resolution=args.terrain_resolution,
                               preset=args.preset)
    generated = time.perf_counter()
    image = SimulatedLidar(terrain, errors=errors, seed=args.seed).scan(plan)
    scanned = time.perf_counter()
    output = Path(args.output)
    output.parent.mkdir(parents=True, exist_ok=True)
    image.save(output)
    valid = int(image.valid.sum())
    no_echo = int((image.reasons == Reason.NO_ECHO).sum())
    out_of_range = int((image.reasons == Reason.OUT_OF_RANGE).sum())
    print(f"terrain     {args.preset}, seed {args.seed}, {terrain.grid.shape[0]} × {terrain.grid.shape[1]} cells "
          f"of {terrain.grid.resolution:g} m, {len(terrain.primitives)} obstacle primitives")
    print(f"scan        {image.shape[0]} lines × {image.shape[1]} beams: {valid} echoes, {no_echo} no echo, "
          f"{out_of_range} out of range; {image.timestamps[-1] + plan.line_period_s:.2f} s of scanner time")
    print(f"time        terrain {1000 * (generated - start):.0f} ms, scan {1000 * (scanned - generated):.0f} ms")
    print(f"wrote       {output}")
    return 0
