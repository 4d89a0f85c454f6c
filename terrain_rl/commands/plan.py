"""``terrain-rl plan map.npz --start X,Y --goal X,Y [--figure path.png]``: a minimum-cost path on a cost map."""

from __future__ import annotations

import math
import sys

from ..errors import InputError
from ._common import check_figure, parse_xy


def parse_unknown(text: str):
    if text in ("lethal", "free"):
        return text
    try:
        return float(text)
    except ValueError:
        raise InputError(f"--unknown must be lethal, free or a cost in [0, 1], got {text!r}") from None


def add_inflation_arguments(p) -> None:
    """Nav2 inflation-layer options (shared with ``export``)."""
    p.add_argument("--inflation-radius", type=float, default=None,
                   help="Nav2 inflation_radius in m (default: the rover's circumscribed radius)")
    p.add_argument("--cost-scaling-factor", type=float, default=10.0,
                   help="Nav2 cost_scaling_factor in 1/m (default 10)")
    p.add_argument("--inscribed-radius", type=float, default=None,
                   help="footprint inscribed radius in m (default: the K10 rover's, 0.45)")


def inflation_from_args(args, default_on: bool):
    from ..planning import Inflation

    if getattr(args, "no_inflation", False) or (not default_on and args.inflation_radius is None
                                                 and args.inscribed_radius is None):
        return None
    inflation = Inflation.from_rover(inflation_radius=args.inflation_radius,
                                     cost_scaling_factor=args.cost_scaling_factor)
    if args.inscribed_radius is not None:
        inflation = Inflation(inflation.inflation_radius, inflation.cost_scaling_factor, args.inscribed_radius)
    return inflation


def add_parser(subparsers):
    p = subparsers.add_parser(
        "plan", help="plan a minimum-cost path on a cost map",
        description="Plan a minimum-cost path (cost per metre 1 + weight × cost) on a cost map .npz, with the "
        "K10 rover's footprint inflated as Nav2's inflation layer does. Prints the length, the cost and the "
        "planning time.",
    )
    p.add_argument("map", help="cost map .npz (from `terrain-rl costmap`)")
    p.add_argument("--start", required=True, help="start X,Y in metres")
    p.add_argument("--goal", required=True, help="goal X,Y in metres")
    p.add_argument("--weight", type=float, default=None,
                   help="cost weight w (default the planner's, terrain_rl.planning.PATH_COST_WEIGHT)")
    p.add_argument("--unknown", default="lethal", help="unknown cells: lethal (default), free or a cost in [0, 1]")
    add_inflation_arguments(p)
    p.add_argument("--no-inflation", action="store_true", help="plan for a point robot")
    p.add_argument("--smooth", action="store_true",
                   help="shortcut the 8-connected path into straight legs, never dearer than the grid path and "
                        "never nearer an obstacle than its cell centres (what the envs' planner agent drives)")
    p.add_argument("--goal-tolerance", type=float, default=0.0, metavar="M",
                   help="if the goal cell is blocked or out of reach, end at the nearest reachable cell within M "
                        "metres of it (Nav2's planner tolerance; default 0: the goal cell or no plan)")
    p.add_argument("--figure", help="draw the path on the cost map into this PNG")
    p.set_defaults(func=run)


def run(args) -> int:
    import time

    from ..costmap import CostMap
    from ..planning import PATH_COST_WEIGHT, Planner

    weight = PATH_COST_WEIGHT if args.weight is None else args.weight
    start = parse_xy(args.start, "start")
    goal = parse_xy(args.goal, "goal")
    if args.figure:
        check_figure(args.figure)
    cost_map = CostMap.load(args.map)
    inflation = inflation_from_args(args, default_on=True)
    began = time.perf_counter()
    planner = Planner(cost_map, weight=weight, unknown=parse_unknown(args.unknown), inflation=inflation)
    prepared = time.perf_counter() - began
    result = planner.plan(start, goal, smooth=args.smooth, goal_tolerance=args.goal_tolerance)
    if not result.success:  # an error like any other: one line on stderr, exit 2, nothing written
        print(f"terrain-rl plan: error: no plan ({result.status.value}): {result.message}; "
              f"{remedy(result.status, cost_map, start, goal)}", file=sys.stderr)
        return 2
    if args.figure:
        from ..plotting import path_figure

        path_figure(cost_map, result, args.figure, start=start, goal=goal)
        print(f"wrote {args.figure}")
    shape = f"{len(result.corners) - 1} straight legs" if args.smooth else f"{len(result.path)} cells"
    print(f"length      {result.length:.3f} m ({shape})")
    print(f"cost        {result.cost:.3f} (weighted metres, w = {weight:g})")
    end = tuple(int(v) for v in result.cells[-1])
    if end != cost_map.grid.cell_of(*goal):  # the goal's cell was out of reach: the plan ends within the tolerance
        end_x, end_y = cost_map.grid.cell_to_world(*end)
        print(f"goal        ended {math.hypot(end_x - goal[0], end_y - goal[1]):.2f} m from the goal (within "
              f"the tolerance of {args.goal_tolerance:g} m)")
    print(f"time        {result.seconds * 1000:.2f} ms planning, {prepared * 1000:.2f} ms cost field")
    return 0


def remedy(status, cost_map, start, goal) -> str:
    """What the user can do about a failed plan, in this command's flags."""
    from ..planning import PlanStatus

    if status in (PlanStatus.START_OFF_MAP, PlanStatus.GOAL_OFF_MAP):
        return "pass a point inside the map's extent (or build the map over a larger area: costmap --bounds)"
    if status is PlanStatus.NO_PATH:
        return ("lethal or unknown cells wall the goal off from the start: --unknown free (or a cost in [0, 1]) "
                "plans through unseen ground, --goal-tolerance M ends near a goal that is walled in, and a smaller "
                "--inscribed-radius (or --no-inflation) fits narrower gaps")
    which, xy = ("start", start) if status is PlanStatus.START_BLOCKED else ("goal", goal)
    cell = cost_map.grid.cell_of(*xy)
    passable, cost = float(cost_map.passable[cell]), float(cost_map.cost[cell])
    beside = " or --goal-tolerance M to end at the nearest reachable cell within M metres" if which == "goal" else ""
    if not (math.isfinite(passable) and math.isfinite(cost)):
        return (f"no point fell in the {which}'s cell (a scan never sees the ground under its own rover): "
                f"--unknown free (or a cost in [0, 1]) lets the plan cross unseen cells, or pick a seen {which}"
                f"{beside}")
    if passable == 0:
        return f"pick a passable {which} (`terrain-rl costmap --figure` draws which cells are){beside}"
    return (f"the {which} lies within the rover's inscribed radius of a lethal cell: a smaller --inscribed-radius "
            f"or --no-inflation{beside}")
