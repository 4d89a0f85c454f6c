"""Helpers shared by the sub-commands."""

from __future__ import annotations

from pathlib import Path


def print_summary(cost_map, seconds: float, *, warm_up: float | None = None, cell_flag: str = "--cells") -> None:
    """The summary lines of a built cost map. ``warm_up``: the seconds the compiled kernels took to get ready
    (compiled on first use, loaded from cache after), reported apart so the cost-map time is the warm one.
    ``cell_flag``: how the command sizes its cells ("--cells" or "--resolution"), for the sparse-cloud hint."""
    s = cost_map.summary()
    meta = cost_map.metadata
    grid = cost_map.grid
    rows, cols = grid.shape
    print(f"grid        {rows} × {cols} cells of {grid.resolution:.4g} m")
    print(f"cells       passable {s['passable']}, impassable {s['impassable']}, unknown {s['unknown']}")
    dropped = meta.get("points_dropped_nonfinite", 0)
    print(f"points      used {meta.get('points_used', 0)}, dropped (NaN/inf) {dropped}, "
          f"outside grid {meta.get('points_outside', 0)}")
    warm = "" if warm_up is None else f" (warm), {warm_up * 1000:.0f} ms compiling and loading the kernels first"
    print(f"time        {seconds * 1000:.1f} ms total, {meta.get('seconds', 0.0) * 1000:.2f} ms cost map{warm}")
    used = meta.get("points_used", 0)
    per_cell = used / max(rows * cols, 1)
    if per_cell < 5:
        # The paper: PCA wants about 20 points per bin; a 1° scan suits a 20 × 20 grid.
        suggestion = int((used / 20) ** 0.5)
        if 1 <= suggestion < max(rows, cols):
            if cell_flag == "--cells":
                advice = f"try --cells {suggestion}"
            else:  # the same grid's side in that many cells, as a cell size
                advice = f"try --resolution {float(f'{max(rows, cols) * grid.resolution / suggestion:.2g}'):g}"
        else:
            advice = "the cloud is too sparse for this grid at any cell count; scan denser or merge scans"
        print(f"hint        {per_cell:.1f} points per cell on average, too few for PCA in most cells (the paper "
              f"wants about 20); {advice}")


def add_cloud_arguments(p, *, formats: bool = True) -> None:
    """``--units`` (and with ``formats``, ``--format``) for the commands that read point clouds."""
    from ..crs import UNIT_CHOICES
    from ..io import FORMATS

    p.add_argument("--units", choices=tuple(UNIT_CHOICES), default=None,
                   help="the cloud's linear units, overriding its CRS (default: a LAS/LAZ file's CRS, else metres)")
    if formats:
        p.add_argument("--format", choices=FORMATS, default=None,
                       help="read the input as this format whatever its extension (default: by extension)")


def check_output(path, suffixes: tuple[str, ...] | None = None, *, what: str = "output", inputs=()):
    """Refuse a bad output path before any work starts: a folder, a path under a file, an unwritable folder,
    (with ``suffixes``) a name whose extension is not one of them, or one of the command's ``inputs`` (the
    output would replace the file it is made from). Returns the path."""
    from .._atomic import check_writable
    from ..errors import InputError

    path = check_writable(path, what=what)
    if suffixes and path.suffix.lower() not in suffixes:
        wanted = " or ".join(suffixes)
        raise InputError(f"{what} {path}: the file is written as {wanted}; name it …/{path.stem or 'out'}{suffixes[0]}")
    for source in inputs:
        if same_file(path, source):
            raise InputError(f"{what} {path} is the input {source}: writing it would replace the data it is made "
                             f"from; give -o another path")
    return path


def file_identity(path):
    """What makes two paths one file: an existing file's (device, inode), whatever name or link reaches it; else
    the resolved path (a file not written yet)."""
    import os

    try:
        stat = os.stat(path)
    except OSError:
        return str(Path(path).resolve())
    return stat.st_dev, stat.st_ino


def same_file(a, b) -> bool:
    """Are the paths ``a`` and ``b`` one file (the same path, or links to one file)?"""
    return file_identity(a) == file_identity(b)


#: What ``--figure`` may be called: the formats matplotlib's Agg, PDF, PS and SVG backends write.
FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".tif", ".tiff", ".webp", ".eps", ".ps")


def check_figure(path):
    """``check_output`` for a figure: a writable path whose extension matplotlib can write."""
    return check_output(path, FIGURE_SUFFIXES, what="figure")


def save_map_and_figure(cost_map, output, figure=None, draw=None) -> None:
    """Write the cost map to ``output`` and, with ``figure``, ``draw(path)``'s figure, so that a failure in
    either leaves neither: the figure is drawn into a staged file first and renamed only after the map is in
    place."""
    if figure is None:
        cost_map.save(output)
        return
    from .._atomic import atomic_path

    with atomic_path(figure) as staged:
        draw(staged)
        cost_map.save(output)


def seed_value(text: str) -> int:
    """argparse type of a ``--seed``: a whole number ≥ 0, as numpy's generators take (its own error for -1 is
    'expected non-negative integer')."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed is a whole number ≥ 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed is a whole number ≥ 0, got {value}")
    return value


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


def print_missing(failed) -> None:
    """The summary lines of the tiles ``--allow-missing`` left out."""
    if not failed:
        return
    from ..scale.tiles import describe_failure

    print(f"missing     {len(failed)} tile(s) left out (--allow-missing):")
    for path, reason in failed:
        print(f"            {describe_failure(path, reason)}")
