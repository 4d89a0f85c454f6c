"""``terrain-rl evaluate``: the saliency classifier against the paper's threshold rule (synthetic and LAS), or a
classifier on any labelled files (``--train FILES --test FILES --labels MAPPING``)."""

from __future__ import annotations

from ._common import check_figure, check_output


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
    p.add_argument("--train", nargs="+", metavar="FILE", default=[],
                   help="labelled files to train on (LAS/LAZ classification, Oakland .xyz_label_conf, .npz or "
                        "text with a classification column); with --test, evaluates on those files only")
    p.add_argument("--test", nargs="+", metavar="FILE", default=[], help="labelled files to test on (with --train)")
    p.add_argument("--labels", default="asprs",
                   help="label mapping for --train/--test: a shipped one (asprs, oakland-3class, "
                        "oakland-5class) or a .json/.yaml file (default asprs)")
    p.add_argument("--model", choices=("gmm", "boosted", "contextual"), default="gmm",
                   help="learner for --train/--test: gmm, the EM/Bayes saliency classifier (default); boosted, "
                        "gradient-boosted trees with calibrated probabilities; or contextual, two boosted stages, "
                        "the second reading the first's answers at each point's neighbours")
    p.add_argument("--scales", help="neighbourhood radii in metres for --train/--test (default 0.5,1,2 for "
                   "multiscale, 1,2,4 otherwise)")
    p.add_argument("--k", help="nearest-neighbour counts for --features saliency or multiscale (default 10,25,50 "
                   "for multiscale, none for saliency)")
    p.add_argument("--features", choices=("las", "saliency", "context", "multiscale"), default="las",
                   help="per-point features for --train/--test: las (log scatter per radius, height above ground; "
                        "default), saliency (linear, surface, scatter, verticality, height spread per radius), "
                        "context (saliency plus the local dimension between radii and the point's x-y column) or "
                        "multiscale (saliency per radius and per nearest-neighbour count, density and dimension: "
                        "the shipped Oakland models' set)")
    p.add_argument("--json", help="with --train/--test: write every number here")
    p.add_argument("--figure", help="with --train/--test: write the confusion matrix here (PNG)")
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

    if args.train or args.test:
        return _evaluate_files(args)
    if args.no_synthetic and not args.las:
        raise InputError("nothing to evaluate: give --las TRAIN TEST or drop --no-synthetic")
    mapping = LabelMapping.load(args.mapping) if args.mapping else None
    run_evaluation(las_pairs=[tuple(pair) for pair in args.las], mapping=mapping, synthetic=not args.no_synthetic,
                   quick=args.quick, out_md=args.output, figure_dir=args.figures, model_path=args.save_model)
    return 0


def _evaluate_files(args) -> int:
    import json
    import math

    from .._atomic import write_text_atomic
    from .._json import json_default
    from ..classify.evaluate import evaluate_files, file_classifier
    from ..classify.labels import LabelMapping
    from ..errors import InputError

    if not args.train or not args.test:
        raise InputError("give both --train FILES and --test FILES")
    scales = k = None
    if args.scales is not None:
        try:
            scales = tuple(float(v) for v in args.scales.split(","))
        except ValueError:
            raise InputError(f"--scales must be radii in metres separated by commas, got {args.scales!r}") from None
        if not scales or not all(math.isfinite(v) and v > 0 for v in scales):
            raise InputError(f"--scales must be positive radii in metres, got {args.scales!r}")
    if args.k is not None:
        try:
            k = tuple(int(v) for v in args.k.split(","))
        except ValueError:
            raise InputError(f"--k must be whole neighbour counts separated by commas, got {args.k!r}") from None
        if not k or min(k) < 2:
            raise InputError(f"--k must be neighbour counts of at least 2, got {args.k!r}")
    if args.json:  # refuse a bad output before the work, not after it
        check_output(args.json, (".json",), what="JSON")
    if args.figure:
        check_figure(args.figure)
    mapping = LabelMapping.load(args.labels)
    result = evaluate_files(args.train, args.test, mapping, classifier=file_classifier(args.model), scales=scales,
                            k=k, features=args.features, log=print)
    metrics = result["classes"]
    print(f"\n{result['classifier']} on {result['test_points']} test points ({', '.join(result['test'])}), "
          f"trained on {result['train_points']} ({', '.join(result['train'])}):\n")
    print("| class | precision | recall | F1 | support |")
    print("|---|---|---|---|---|")
    for label, p, r, f, n in zip(metrics["labels"], metrics["precision"], metrics["recall"], metrics["f1"],
                                 metrics["support"], strict=True):
        if n or label != "unknown":
            print(f"| {label} | {p:.3f} | {r:.3f} | {f:.3f} | {n} |")
    rejected = sum(row[-1] for row in metrics["confusion"])  # the last label is "unknown"
    print(f"\nmacro-F1 {result['macro_f1']:.3f}, accuracy {result['accuracy']:.3f}; {rejected} test points "
          "rejected as unknown (counted as errors)")
    if args.json:
        write_text_atomic(args.json, json.dumps(result, indent=1, default=json_default))
        print(f"wrote {args.json}")
    if args.figure:
        from ..classify.report import plot_confusion

        plot_confusion(metrics, metrics["labels"], f"{result['classifier']}: {', '.join(result['test'])}",
                       args.figure)
        print(f"wrote {args.figure}")
    return 0
