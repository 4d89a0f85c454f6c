"""Helpers shared by the sub-commands."""

from __future__ import annotations


def print_summary(cost_map, seconds: float) -> None:
    s = cost_map.summary()
    meta = cost_map.metadata
    rows, cols = cost_map.grid.shape
    print(f"grid        {rows} × {cols} cells of {cost_map.grid.resolution:.4g} m")
    print(f"cells       passable {s['passable']}, impassable {s['impassable']}, unknown {s['unknown']}")
    dropped = meta.get("points_dropped_nonfinite", 0)
    print(f"points      used {meta.get('points_used', 0)}, dropped (NaN/inf) {dropped}, "
          f"outside grid {meta.get('points_outside', 0)}")
    print(f"time        {seconds * 1000:.1f} ms total, {meta.get('seconds', 0.0) * 1000:.2f} ms cost map")
    per_cell = meta.get("points_used", 0) / max(rows * cols, 1)
    if per_cell < 5:
        # The paper: PCA wants about 20 points per bin; a 1° scan suits a 20 × 20 grid.
        suggestion = max(int((meta.get("points_used", 0) / 20) ** 0.5), 1)
        print(f"hint        {per_cell:.1f} points per cell on average, too few for PCA in most cells (the paper "
              f"wants about 20); try --cells {suggestion}")



def parse_xy(text: str, name: str) -> tuple[float, float]:
    """'X,Y' in metres → (x, y); ``name`` is the option without dashes, for the error message."""
    from ..errors import InputError

    parts = str(text).split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise InputError(f"--{name} must be X,Y in metres (e.g. 1.5,-0.25), got {text!r}") from None
    return x, y


def add_scan_plan_arguments(p, units_default: str = "mm") -> None:
    """The options of a :class:`~terrain_rl.rangeimage.ScanPlan`, shared by ``scan`` and ``simulate``."""
    p.add_argument("--lines", type=int, default=90, help="tilt lines (default 90)")
    p.add_argument("--tilt-start", type=float, default=-75.0, help="first tilt angle, degrees, -75 … 15 (default -75)")
    p.add_argument("--tilt-end", type=float, default=15.0, help="last tilt angle, degrees, -75 … 15 (default 15)")
    p.add_argument("--fov", type=float, default=100.0, help="field of view, 100 or 180 degrees (default 100)")
    p.add_argument("--resolution", type=float, default=1.0, help="beam resolution 1, 0.5 or 0.25° (default 1)")
    p.add_argument("--interlaced", action="store_true", help="a second pass offset by half a tilt step")
    p.add_argument("--paper", action="store_true",
                   help="the paper's main configuration: two interlaced 180-line images, 180° at 0.5°")
    maximum = {"mm": "8.2 m", "cm": "80 m"}
    p.add_argument("--units", choices=("mm", "cm"), default=units_default,
                   help=f"LMS200 range unit: mm ({maximum['mm']} max) or cm ({maximum['cm']} max; "
                        f"default {units_default})")


def scan_plan_from_args(args):
    """The ScanPlan the options of :func:`add_scan_plan_arguments` describe (``--paper`` overrides lines/FOV)."""
    from ..rangeimage import ScanPlan

    if args.paper:
        return ScanPlan(lines=180, tilt_start_deg=args.tilt_start, tilt_end_deg=args.tilt_end, fov_deg=180.0,
                        resolution_deg=0.5, interlaced=True, units=args.units)
    return ScanPlan(lines=args.lines, tilt_start_deg=args.tilt_start, tilt_end_deg=args.tilt_end, fov_deg=args.fov,
                    resolution_deg=args.resolution, interlaced=args.interlaced, units=args.units)
