"""``terrain-rl simulate``: scan a procedural terrain with the simulated tilting LMS200, write a RangeImage."""

from __future__ import annotations

import time

from ._common import add_scan_plan_arguments, check_output, scan_plan_from_args, seed_value


def add_parser(subparsers):
    p = subparsers.add_parser(
        "simulate", help="scan a procedural terrain with the simulated LMS200 and write the range image (.npz)",
        description="Generate a terrain (lunar, field or office), stand the rover at its start (map centre, "
                    "facing +x), scan it with the simulated tilting LMS200 and write the RangeImage. Points of "
                    "the image are in the base frame; its pose in the world is the image's pose field. "
                    "`terrain-rl costmap OUTPUT` turns it into a cost map.",
    )
    p.add_argument("--preset", default="lunar", help="terrain preset: lunar, field or office (default lunar)")
    p.add_argument("--seed", type=seed_value, default=0, help="terrain and noise seed (default 0)")
    p.add_argument("--size", type=float, default=20.0, help="terrain side, m (default 20)")
    p.add_argument("--terrain-resolution", type=float, default=0.05, help="terrain cell, m (default 0.05)")
    add_scan_plan_arguments(p, units_default="cm")
    p.add_argument("--noise", type=float, default=None, help="range noise σ, m (default 0.005, the datasheet)")
    p.add_argument("--exact", action="store_true", help="no noise, quantisation or dropouts")
    p.add_argument("-o", "--output", required=True, help="range image to write (.npz)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..rangeimage import Reason
    from ..sim.lidar import LidarErrorModel, SimulatedLidar
    from ..sim.presets import generate_terrain

    plan = scan_plan_from_args(args)
    output = check_output(args.output, (".npz",), what="range image")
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
