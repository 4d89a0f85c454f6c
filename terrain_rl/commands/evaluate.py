"""``terrain-rl evaluate``: the saliency classifier against the paper's threshold rule (synthetic and LAS)."""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser(
        "evaluate", help="evaluate the EM/Bayes saliency classifier against the paper's threshold rule",
        description="Synthetic benchmark (simulator presets scanned by the simulated LMS200, fixed disjoint "
        "training and held-out seeds; both methods on the same cells) and, with --las, per-point evaluation on "
        "labelled LAS/LAZ files (train on one, test on another). Writes a Markdown table, a JSON of all numbers "
        "and confusion-matrix figures.",
    )
    p.add_argument("--las", nargs=2, action="append", metavar=("TRAIN", "TEST"), default=[],
                   help="a labelled .las/.laz file to train on and one to test on (repeatable)")
    p.add_argument("--mapping", help="label mapping file (.json/.yaml: ASPRS code → class name; default "
                   "2 ground, 3/4/5 vegetation, 6 building)")
    p.add_argument("--no-synthetic", action="store_true", help="skip the synthetic benchmark")
    p.add_argument("--quick", action="store_true", help="a few seeds only (a smoke test, not the benchmark)")
    p.add_argument("-o", "--output", default="classifier_vs_threshold.md", help="Markdown table to write")
    p.add_argument("--figures", help="folder for the figures (default: beside the table)")
    p.add_argument("--save-model", help="also save the synthetic benchmark's classifier (.npz or .json)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..classify.evaluate import run_evaluation
    from ..classify.labels import LabelMapping
    from ..errors import InputError

    if args.no_synthetic and not args.las:
        raise InputError("nothing to evaluate: give --las TRAIN TEST or drop --no-synthetic")
    mapping = LabelMapping.load(args.mapping) if args.mapping else None
    run_evaluation(las_pairs=[tuple(pair) for pair in args.las], mapping=mapping, synthetic=not args.no_synthetic,
                   quick=args.quick, out_md=args.output, figure_dir=args.figures, model_path=args.save_model)
    return 0
