"""``terrain-rl sweep --config sweep.yaml [--address ray://HOST:10001] [--out runs/NAME]``: training sweeps on Ray."""

from __future__ import annotations


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="a sweep of training runs over seeds and hyperparameters on Ray Tune (ASHA)",
        description="Run a sweep file on Ray Tune: every trial is `terrain-rl train` on the base config with the "
                    "trial's values (search spaces written in the YAML: grid, choice, uniform, loguniform, "
                    "randint; seeds as a dimension), stopped early by ASHA on validation success. Writes the "
                    "results table and the best trial's config under --out. Needs pip install "
                    "'terrain-rl[scale]'.",
    )
    p.add_argument("--config", required=True, help="sweep YAML, e.g. experiments/configs/sweep_rovergrid.yaml")
    p.add_argument("--address", default=None,
                   help="a running Ray cluster (ray://HOST:10001 or auto); default a local Ray on this machine")
    p.add_argument("--out", default=None, help="output folder (default runs/<sweep name>)")
    p.add_argument("--verbose", type=int, default=0, help="Ray Tune's verbosity (0 … 3)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from ..scale.sweep import results_table, sweep

    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    result = sweep(args.config, out, address=args.address, verbose=args.verbose)
    print(results_table(result.rows))
    done = sum(r["status"] == "done" for r in result.rows)
    print(f"trials      {len(result.rows)} ({done} done, {len(result.rows) - done} failed); table "
          f"{result.out / 'results.md'}")
    if result.best is not None:
        print(f"best        {result.best['params']}: validation success {result.best['success']:.0%} at "
              f"{result.best['timesteps']} steps; config {result.best_config_path} (terrain-rl train --config …)")
        return 0
    print("best        none: no trial finished an evaluation")
    return 1
