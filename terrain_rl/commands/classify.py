"""``terrain-rl classify INPUT -o labels.npz --model MODEL``: every point of a cloud labelled by a point model."""

from __future__ import annotations

import time

from ._common import add_cloud_arguments, check_output, print_missing


def add_parser(subparsers):
    p = subparsers.add_parser(
        "classify", help="label every point of a cloud with a trained point classifier",
        description="Label the points of a cloud (any format terrain-rl reads, or a range image's points in the "
                    "scanner's base frame) with a point model: a shipped one "
                    "by name (oakland-3class, oakland-5class) or a .npz written by save_model. The model's own "
                    "feature names say which features at which radii it needs; they are computed from the "
                    "cloud's points. Writes an .npz of points, label (class name), probability (one column per "
                    "class) and classes.",
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="point cloud or range image file; several tiles write one labels file each into the -o "
                        "folder")
    p.add_argument("-o", "--output", required=True, help="labels to write (.npz), or a folder for several tiles")
    p.add_argument("--model", required=True, help="a shipped model name or a model .npz")
    add_cloud_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    engine = p.add_mutually_exclusive_group()
    engine.add_argument("--workers", type=int, metavar="N", help="classify the tiles on a local Dask cluster")
    engine.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="classify the tiles on an existing Dask "
                        "cluster")
    p.add_argument("--allow-missing", action="store_true",
                   help="label the tiles that can be read and list the others")
    p.set_defaults(func=run)


def feature_maker(model):
    """:func:`terrain_rl.classify.labelling.feature_maker` (kept here for callers of the command module)."""
    from ..classify.labelling import feature_maker as make

    return make(model)


def run(args) -> int:
    import sys

    from tqdm import tqdm

    from ..classify.labelling import class_counts, label_points, save_labels
    from ..classify.persistence import load_model
    from ..io import load_cloud

    start = time.perf_counter()
    if len(args.inputs) > 1 or args.workers is not None or args.scheduler is not None:
        return run_tiles(args, start)
    output = check_output(args.output, (".npz",), what="labels", inputs=args.inputs)
    model = load_model(args.model)
    cloud, _ = load_cloud(args.inputs[0], units=args.units, format=args.format)
    n = len(cloud)
    show = not args.no_progress and sys.stderr.isatty()
    with tqdm(total=n, unit="pt", unit_scale=True, disable=not show, desc="classify", file=sys.stderr) as bar:
        labels, proba = label_points(model, cloud.points, on_chunk=bar.update)
    save_labels(output, model, cloud.points, labels, proba)
    counts = class_counts(labels)
    print(f"wrote {output}: {n} points labelled by {args.model} in {time.perf_counter() - start:.1f} s")
    print("classes     " + ", ".join(f"{name} {count}" for name, count in counts.items()))
    return 0


def run_tiles(args, start: float) -> int:
    """Several tiles: one labels file each in the -o folder, one task per tile (on Dask with --workers or
    --scheduler: :func:`terrain_rl.scale.classify_tiles`)."""
    from ..scale import classify_tiles

    if args.format is not None:
        from ..errors import InputError

        raise InputError("--format applies to one input; tiles are read by their extensions")
    result = classify_tiles(args.inputs, args.model, args.output, workers=args.workers, scheduler=args.scheduler,
                            units=args.units, allow_missing=args.allow_missing,
                            on_dashboard=lambda link: print(f"dask        dashboard {link}", flush=True))
    print(f"wrote {len(result.written)} labels files into {args.output}: {result.points} points of "
          f"{len(result.written)} tiles labelled by {args.model} ({result.engine}) in "
          f"{time.perf_counter() - start:.1f} s")
    print("classes     " + ", ".join(f"{name} {count}" for name, count in sorted(result.counts.items())))
    print_missing(result.failed)
    return 0
