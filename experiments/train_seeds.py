"""Train one config on several seeds, evaluate every seed on the held-out terrains, report over seeds.

    python experiments/train_seeds.py --config experiments/configs/ppo_rovergrid_v1.yaml --seeds 0 1 2 \
        [--timesteps N] [--episodes 100] [--run runs/ppo_rovergrid_v1] [--skip-training] [--write]

For each seed s the config is trained with ``seed: s`` into ``RUN/seed_s`` and its best model (on the validation
terrains) is driven over the same ``--episodes`` held-out episodes; the planners drive them once. The report
(:mod:`terrain_rl.rl.seeds`): success, crash, timeout and cost / oracle as mean ± standard deviation over seeds;
the interquartile mean of the episodes' cost-weighted success with a stratified bootstrap 95 % interval over
every (seed, episode); the validation learning curves with the seeds' spread shaded; training time and the env's
share of it. The **median** seed's policy (by held-out IQM score) is copied to ``experiments/policies/`` as
``<config name>.npz``, not the best. ``--write`` fills the generated block ``<config name>`` of
``docs/results/<config name>.md`` and of the README. Exits 1 if a target is missed (issue 16: success ≥ 95 %,
crashes ≤ 2 %, cost ≤ 1.2 × oracle, training ≤ 60 min per seed).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from terrain_rl.results import Target, check_targets, require_markers, write_generated

ROOT = Path(__file__).resolve().parent.parent
TARGET_SUCCESS, TARGET_CRASH, TARGET_COST, TARGET_MINUTES = 0.95, 0.02, 1.2, 60.0
KEYS = ("success_rate", "crash_rate", "timeout_rate", "cost_vs_oracle")


def curves_figure(runs: list[Path], seeds: list[int], path: Path, title: str) -> None:
    """Validation success against timesteps: the mean over seeds, the seeds' range shaded, each seed thin."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from terrain_rl._atomic import save_figure

    curves = []
    for run in runs:
        with np.load(run / "evaluations.npz") as data:
            curves.append((data["timesteps"], data["successes"].mean(axis=1)))
    length = min(len(c[0]) for c in curves)
    steps = curves[0][0][:length]
    values = np.stack([c[1][:length] for c in curves])
    fig, ax = plt.subplots(figsize=(6, 3.4))
    for seed, (x, y) in zip(seeds, curves, strict=True):
        ax.plot(x, y, lw=0.7, alpha=0.6, label=f"seed {seed}")
    ax.fill_between(steps, values.min(axis=0), values.max(axis=0), color="tab:blue", alpha=0.2,
                    label="range over seeds")
    ax.plot(steps, values.mean(axis=0), color="tab:blue", lw=2, label="mean over seeds")
    ax.set_xlabel("timesteps")
    ax.set_ylabel("success rate (validation)")
    ax.set_ylim(-0.04, 1.04)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    from terrain_rl.rl.config import config_from_dict, load_config
    from terrain_rl.rl.evaluate import evaluate, summarise
    from terrain_rl.rl.report import markdown_table
    from terrain_rl.rl.seeds import bootstrap_iqm, episode_scores, interquartile_mean, median_seed, spread
    from terrain_rl.rl.train import train

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, help="training config")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    parser.add_argument("--timesteps", type=int, default=None, help="override the config's n_timesteps")
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes per seed (default 100)")
    parser.add_argument("--run", default=None, help="run folder (default runs/<config name>)")
    parser.add_argument("--skip-training", action="store_true", help="evaluate the seeds' runs again")
    parser.add_argument("--write", action="store_true", help="write the report into the docs' generated blocks")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    if len(set(args.seeds)) != len(args.seeds) or len(args.seeds) < 2:
        parser.error("--seeds takes at least two different seeds")
    config_path = Path(args.config).resolve()
    name = config_path.stem
    block = name.replace("_", "-")
    results, readme = ROOT / "docs" / "results" / f"{name}.md", ROOT / "README.md"
    curve = ROOT / "docs" / "figures" / f"{name}_seeds.png"
    if args.write:
        for path in (results, readme):
            require_markers(path, block)  # refuse now, not after hours of training
    run = Path(args.run).resolve() if args.run else ROOT / "runs" / name
    base = load_config(config_path)
    runs, summaries, evaluations, tables = [], [], [], []
    for seed in args.seeds:
        data = base.to_dict()
        (env_id, params), = data.items()
        config = config_from_dict({env_id: {**params, "seed": seed}}, source=f"{config_path} (seed {seed})")
        out = run / f"seed_{seed}"
        runs.append(out)
        if not args.skip_training:
            summaries.append(train(config, out, timesteps=args.timesteps, progress_bar=False))
        else:
            summaries.append(json.loads((out / "train.json").read_text()))
        evaluation = evaluate(out / "best_policy.npz", episodes=args.episodes, seeds="heldout",
                              env_kwargs=config.env_kwargs(), agents=("policy",), env_id=env_id)
        evaluations.append(evaluation)
        tables.append(summarise(evaluation)["policy"])
        print(f"seed {seed}: {tables[-1]['success_rate']:.0%} success, {summaries[-1]['seconds'] / 60:.1f} min",
              flush=True)
    planners = evaluate(runs[0] / "best_policy.npz", episodes=args.episodes, seeds="heldout",
                        env_kwargs=base.env_kwargs(), agents=("planner (sensed)", "planner (oracle)"),
                        env_id=env_id)
    scores = [episode_scores(e) for e in evaluations]
    iqm, low, high = bootstrap_iqm(scores)
    seed_iqms = [interquartile_mean(s) for s in scores]
    median = median_seed(seed_iqms)
    policy_path = ROOT / "experiments" / "policies" / f"{name}.npz"
    policy_path.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(runs[median] / "best_policy.npz", policy_path)
    curves_figure(runs, args.seeds, curve, f"PPO on {env_id}: validation success over {len(args.seeds)} seeds")
    mean_std = spread(tables, KEYS)
    minutes = [s["seconds"] / 60 for s in summaries]
    shares = [float("nan") if s.get("env_share") is None else s["env_share"] for s in summaries]

    def pm(key, percent=True):
        mean, std = mean_std[key]
        return f"{mean:.1%} ± {std:.1%}" if percent else f"{mean:.2f} ± {std:.2f}"

    command = shlex.join(["python", "experiments/train_seeds.py", *argv])
    rows = ["| seed | success | crash | timeout | cost / oracle | IQM score | training (min) | env share |",
            "|---|---|---|---|---|---|---|---|"]
    for seed, table, s_iqm, share, minute in zip(args.seeds, tables, seed_iqms, shares, minutes, strict=True):
        rows.append(f"| {seed}{' (shipped: the median)' if seed == args.seeds[median] else ''} | "
                    f"{table['success_rate']:.0%} | {table['crash_rate']:.0%} | {table['timeout_rate']:.0%} | "
                    f"{table['cost_vs_oracle']:.2f} | {s_iqm:.3f} | {minute:.1f} | "
                    f"{share:.0%} |")
    rows.append(f"| **mean ± sd over {len(args.seeds)} seeds** | {pm('success_rate')} | {pm('crash_rate')} | "
                f"{pm('timeout_rate')} | {pm('cost_vs_oracle', False)} | **{iqm:.3f}** [{low:.3f}, {high:.3f}] | "
                f"{np.mean(minutes):.1f} | {np.nanmean(shares):.0%} |")

    def body(folder: Path) -> str:
        return "\n".join([
            f"`{command}` ({config_path.relative_to(ROOT)}, {summaries[0]['timesteps']:,} steps per seed): each "
            f"seed's best model (validation terrains) on the same {args.episodes} held-out episodes of {env_id}. "
            "IQM score: the interquartile mean of the episodes' cost-weighted success (oracle cost / path cost for "
            "a reached goal, 0 otherwise), with its stratified bootstrap 95 % interval over every (seed, episode) "
            "(2,000 resamples); env share: the env's resets and steps over the training's time.", "",
            *rows, "", "The planners on the same episodes:", "",
            markdown_table(summarise(planners), args.episodes).rstrip(), "",
            f"![learning curves over seeds]({os.path.relpath(curve, folder)})"])

    print(body(ROOT))
    if args.write:
        for path in (results, readme):
            write_generated(path, block, body(path.parent))
    return check_targets([
        Target("policy success, mean over seeds", mean_std["success_rate"][0], ">=", TARGET_SUCCESS),
        Target("policy crash rate, mean over seeds", mean_std["crash_rate"][0], "<=", TARGET_CRASH),
        Target("policy cost / oracle, mean over seeds", mean_std["cost_vs_oracle"][0], "<=", TARGET_COST, "×"),
        Target("training time per seed", max(minutes), "<=", TARGET_MINUTES, " min"),
    ])


if __name__ == "__main__":
    started = time.perf_counter()
    code = main()
    print(f"{(time.perf_counter() - started) / 60:.1f} min in all")
    raise SystemExit(code)
