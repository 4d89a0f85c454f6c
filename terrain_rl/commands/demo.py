"""``terrain-rl demo``: the main job on built-in defaults, with figures.

The paper's sequence end to end, with no hardware: the simulator's ``office`` scene (floor, walls, a door with
rumpled dark cloth in front of it, a person, a box) is scanned through the real LMS200 and tilt-unit drivers
talking to their byte-exact emulators on pseudo-terminals, in the paper's main configuration (two interlaced
180-line images at 0.5°). The range image becomes points, the points the paper's cost map, then terrain
classes (the saliency classifier) and a plan to the door, exported for Nav2.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from ._common import seed_value

#: m²; normalised roughness 0.5 (the paper's hazard threshold) is then λmin = 4e-4 m², a 2 cm rms surface.
ROUGHNESS_SCALE = 8e-4
#: The demo's world map reaches this far (m) to either side of the rover and ahead of it.
WORLD_HALF_M = 8.0
#: Where the demo plans to (m, in the rover's frame): the office's door; on open ground a point ahead, reached
#: as near as the scan allows.
OFFICE_GOAL = (3.5, 0.4)
OPEN_GROUND_GOAL = (3.5, 0.0)
OPEN_GROUND_TOLERANCE_M = 1.0


def add_parser(subparsers):
    p = subparsers.add_parser(
        "demo", help="emulated scan → cost map → classes → plan, with figures (built-in defaults)",
        description=__doc__.split("\n\n", 1)[1], formatter_class=__import__("argparse").RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default="demo_output", help="output folder (default demo_output)")
    p.add_argument("--seed", type=seed_value, default=0, help="scene and sensor-noise seed (default 0)")
    p.add_argument("--preset", default="office", choices=("office", "lunar", "field"),
                   help="simulated scene (default office, the paper's test scene)")
    p.add_argument("--lines", type=int, default=180, help="tilt lines per interlaced image (default 180)")
    p.add_argument("--goal", default=None,
                   help="plan goal X,Y in metres (default: 3.5,0.4, at the door, in the office scene; on lunar and "
                        f"field ground, {OPEN_GROUND_GOAL[0]:g},{OPEN_GROUND_GOAL[1]:g} straight ahead, the plan "
                        f"ending at the nearest cell it reaches within {OPEN_GROUND_TOLERANCE_M:g} m of it)")
    p.add_argument("--resolution", type=float, default=0.1,
                   help="cost-map cell size in metres (default 0.1: about the paper's 20 points per bin at 4 m)")
    p.set_defaults(func=run)


def _step(name: str, start: float) -> float:
    now = time.perf_counter()
    print(f"  {name:<44s} {now - start:6.2f} s")
    return now


def run(args) -> int:
    import numpy as np

    from .._atomic import write_text_atomic
    from ..classify import DEFAULT_MODEL_RESOLUTION, default_model
    from ..decision import ThresholdBaseline, build_costmap
    from ..drivers.emulate import emulated_scan
    from ..errors import InputError
    from ..grid import GridSpec
    from ..mapping import TerrainMap
    from ..mapping.stream import LineFuser
    from ..planning.export import export_costmap
    from ..planning.inflation import Inflation
    from ..planning.planner import plan_path
    from ..plotting import class_map_figure, paper_panels, path_figure
    from ..rangeimage import Mount, Pose, ScanPlan, to_points
    from ..sim.lidar import SimulatedLidar
    from ..sim.presets import generate_terrain
    from ._common import parse_xy, print_summary

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the output folder ({exc.strerror or exc}); choose a folder "
                         "you can write to") from None
    # the door is the office's goal; open ground has none, so the default there is a point ahead, reached as near
    # as the scan allows (a fixed point may fall on a rock or in a shadow)
    if args.goal is not None:
        goal, tolerance = parse_xy(args.goal, "goal"), 0.0
    elif args.preset == "office":
        goal, tolerance = OFFICE_GOAL, 0.0
    else:
        goal, tolerance = OPEN_GROUND_GOAL, OPEN_GROUND_TOLERANCE_M
    plan = ScanPlan(lines=args.lines, fov_deg=180.0, resolution_deg=0.5, interlaced=True)
    print(f"terrain-rl demo: {args.preset} scene, seed {args.seed}, {plan.lines} × 2 interlaced lines, "
          f"{plan.fov_deg:g}° at {plan.resolution_deg:g}°")
    t0 = time.perf_counter()
    scene = SimulatedLidar(generate_terrain(args.seed, preset=args.preset), seed=args.seed)
    # each line goes into the world map as the drivers deliver it (the rover stands at the world's origin)
    world = TerrainMap(GridSpec(origin=(-2.0, -WORLD_HALF_M), resolution=args.resolution,
                                shape=(int(round(2 * WORLD_HALF_M / args.resolution)),
                                       int(round((WORLD_HALF_M + 2.0) / args.resolution)))))
    fuser = LineFuser(world, Mount(), np.radians(plan.beam_angles_deg()), Pose())
    # The demo's line record is its own scratch file: a rerun into the same folder replaces it.
    image = emulated_scan(plan, scene, seed=args.seed, out_dir=out / "scan_record", on_line=fuser, overwrite=True)
    image.save(out / "scan.npz")
    t = _step(f"emulated scan through the drivers ({image.shape[0]} × {image.shape[1]})", t0)
    world_map = world.cost_map()
    world_map.save(out / "world.npz")
    paper_panels(world_map, out / "world.png", title=f"World map, fused line by line: emulated {args.preset} scan",
                 visibility=True)
    t = _step("lines → the world map as they came (+ six panels)", t)
    points = to_points(image)
    # The paper's min-max normalisation rates the sensor-noise floor of a flat office floor as "rough" whenever
    # nothing rougher is in view; a fixed scale keeps the 0.5 threshold meaning the same in every scan.
    method = ThresholdBaseline(normalization="fixed", roughness_scale=ROUGHNESS_SCALE)
    cost_map = build_costmap(points, cells=None, resolution=args.resolution, method=method,
                             source=f"emulated {args.preset} scan, seed {args.seed}")
    cost_map.save(out / "costmap.npz")
    paper_panels(cost_map, out / "costmap_panels.png", title=f"Paper's cost map: emulated {args.preset} scan")
    t = _step("points → the paper's cost map (+ four panels)", t)
    outputs = ["scan.npz", "world.npz", "world.png", "costmap.npz", "costmap_panels.png"]
    classes_map = build_costmap(points, cells=None, resolution=DEFAULT_MODEL_RESOLUTION, method=default_model(),
                                source=f"emulated {args.preset} scan, seed {args.seed}, saliency classifier")
    classes_map.save(out / "classes.npz")
    class_map_figure(classes_map, out / "classes.png", title="Terrain classes: saliency EM/Bayes classifier")
    outputs += ["classes.npz", "classes.png"]
    t = _step("points → terrain classes (saliency EM/Bayes)", t)
    inflation = Inflation.from_rover()
    start = (0.6, 0.0)
    # Unseen cells (shadows, dark cloth, sparse far field) cost as much as the roughest passable ground.
    result = plan_path(cost_map, start, goal, unknown=1.0, inflation=inflation, goal_tolerance=tolerance)
    path_figure(cost_map, result, out / "plan.png", start=start, goal=goal, title="Plan on the paper's cost map")
    export_costmap(cost_map, out / "nav2", "nav2")
    write_text_atomic(out / "plan.json", json.dumps(result.to_dict(), indent=1))
    outputs += ["plan.png", "plan.json", "nav2/"]
    t = _step("plan (Nav2 inflation, K10) + Nav2 map export", t)
    print()
    print_summary(cost_map, t - t0, cell_flag="--resolution")
    if result.success:
        end = cost_map.grid.cell_to_world(*(int(v) for v in result.cells[-1]))
        short = math.hypot(end[0] - goal[0], end[1] - goal[1])
        ended = f", ended {short:.2f} m from the goal {goal[0]:g},{goal[1]:g}" if tolerance > 0 else ""
        print(f"plan        {result.length:.2f} m, cost {result.cost:.2f}, {result.seconds * 1000:.1f} ms{ended}")
    else:
        print(f"plan        failed: {result.message}")
    visibility = world_map["visibility"]
    print(f"world map   {fuser.lines} lines fused as they arrived: ready {fuser.last_seconds * 1000:.2f} ms after "
          f"the last line; {int((visibility == 2).sum())} cells seen, {int((visibility == 1).sum())} swept, "
          f"{int((visibility == 0).sum())} unseen")
    print(f"wrote       {', '.join(str(out / name) for name in outputs)}")
    return 0

