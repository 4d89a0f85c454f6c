"""``terrain-rl plan map.npz --start X,Y --goal X,Y [--figure path.png]``: a minimum-cost path on a cost map."""

from __future__ import annotations

from ..errors import InputError


def parse_xy(text: str, name: str) -> tuple[float, float]:
    """'X,Y' in metres → (x, y)."""
    parts = str(text).split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise InputError(f"--{name} must be X,Y in metres (e.g. 1.5,-0.25), got {text!r}") from None
    return x, y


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
    p.add_argument("--weight", type=float, default=5.0, help="cost weight w (default 5)")
    p.add_argument("--unknown", default="lethal", help="unknown cells: lethal (default), free or a cost in [0, 1]")
    add_inflation_arguments(p)
    p.add_argument("--no-inflation", action="store_true", help="plan for a point robot")
    p.add_argument("--figure", help="draw the path on the cost map into this PNG")
    p.set_defaults(func=run)


def run(args) -> int:
    import time

    from ..costmap import CostMap
    from ..planning import Planner

    start = parse_xy(args.start, "start")
    goal = parse_xy(args.goal, "goal")
    cost_map = CostMap.load(args.map)
    inflation = inflation_from_args(args, default_on=True)
    began = time.perf_counter()
    planner = Planner(cost_map, weight=args.weight, unknown=parse_unknown(args.unknown), inflation=inflation)
    prepared = time.perf_counter() - began
    result = planner.plan(start, goal)
    if args.figure:
        draw_plan(cost_map, result, start, goal, args.figure)
        print(f"wrote {args.figure}")
    if not result.success:
        print(f"no plan ({result.status.value}): {result.message}")
        return 1
    print(f"length      {result.length:.3f} m ({len(result.path)} cells)")
    print(f"cost        {result.cost:.3f} (weighted metres, w = {args.weight:g})")
    print(f"time        {result.seconds * 1000:.2f} ms planning, {prepared * 1000:.2f} ms cost field")
    return 0


def draw_plan(cost_map, result, start, goal, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cost = np.where(cost_map.lethal, np.nan, cost_map.cost)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.set_facecolor("0.6")
    shown = ax.imshow(cost, origin="lower", extent=cost_map.grid.extent, cmap="viridis", vmin=0, vmax=1,
                      interpolation="nearest")
    lethal = np.where(cost_map.lethal, 1.0, np.nan)
    ax.imshow(lethal, origin="lower", extent=cost_map.grid.extent, cmap="Reds", vmin=0, vmax=1.2,
              interpolation="nearest")
    if result.success:
        ax.plot(result.path[:, 0], result.path[:, 1], color="white", lw=2, label=f"path {result.length:.2f} m")
    ax.plot(*start, "o", color="cyan", label="start")
    ax.plot(*goal, "*", color="magenta", ms=12, label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    title = "plan" if result.success else f"no plan: {result.status.value}"
    ax.set_title(f"{title} (red lethal, grey unknown)")
    fig.colorbar(shown, ax=ax, label="cost", shrink=0.8)
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
