"""Train the shipped PPO config on RoverGrid-v0, evaluate it on 100 held-out terrains, regenerate the results.

    python experiments/train_rovergrid.py                 # train (≈ 30 min on 2 cores), evaluate, write results
    python experiments/train_rovergrid.py --skip-training # evaluate runs/ppo_rovergrid/best_policy.npz again
    python experiments/train_rovergrid.py --model experiments/policies/ppo_rovergrid.npz --skip-training

Writes docs/figures/rovergrid_learning_curve.png, docs/figures/rovergrid_trajectories.png, copies the best
policy to experiments/policies/ppo_rovergrid.npz (weights only, with its config), and replaces the generated
block ``rovergrid`` (the text between ``<!-- BEGIN GENERATED: rovergrid -->`` and
``<!-- END GENERATED: rovergrid -->``) in docs/results/rovergrid.md and in the README; the text around the
markers is hand-written and kept. The block quotes this script's command line as it was run. Exits 1 if a
target is missed (success ≥ 90 %, path cost ≤ 1.3 × the oracle's, training ≤ 30 min).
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

from terrain_rl.results import Target, check_targets, require_markers, write_generated

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "experiments" / "configs" / "ppo_rovergrid.yaml"
RUN = ROOT / "runs" / "ppo_rovergrid"
POLICY = ROOT / "experiments" / "policies" / "ppo_rovergrid.npz"
RESULTS = ROOT / "docs" / "results" / "rovergrid.md"
README = ROOT / "README.md"
CURVE = ROOT / "docs" / "figures" / "rovergrid_learning_curve.png"
TRAJ = ROOT / "docs" / "figures" / "rovergrid_trajectories.png"
BLOCK = "rovergrid"
TARGET_SUCCESS, TARGET_COST_VS_ORACLE, TARGET_TRAINING_MIN = 0.90, 1.3, 30.0


def _shown(path: Path) -> str:
    """``path`` relative to the repository where it lies inside it (what a reader can find), else as given."""
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        return str(path)


def main(argv=None) -> int:
    from terrain_rl.envs.oracle import ORACLE_RULE
    from terrain_rl.planning import PATH_COST_WEIGHT
    from terrain_rl.rl.config import load_config
    from terrain_rl.rl.evaluate import evaluate, summarise
    from terrain_rl.rl.report import learning_curve_figure, markdown_table, trajectory_figure
    from terrain_rl.rl.train import train

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-training", action="store_true", help="evaluate the run's best model only")
    parser.add_argument("--timesteps", type=int, default=None, help="override the config's n_timesteps")
    parser.add_argument("--model", default=None, help="model to evaluate (default the run's best model)")
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes (default 100)")
    parser.add_argument("--config", default=str(CONFIG), help="training config (default the shipped one)")
    parser.add_argument("--run", default=str(RUN), help="run folder (default runs/ppo_rovergrid)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    command = shlex.join(["python", "experiments/train_rovergrid.py", *argv])
    for path in (RESULTS, README):
        require_markers(path, BLOCK)  # refuse now, not after 30 minutes of training
    config_path, run = Path(args.config).resolve(), Path(args.run).resolve()
    config = load_config(config_path)
    if not args.skip_training:
        summary = train(config, run, timesteps=args.timesteps, progress_bar=True)
    else:
        summary = json.loads((run / "train.json").read_text()) if (run / "train.json").is_file() else {}
    model = Path(args.model) if args.model else run / "best_policy.npz"
    began = time.perf_counter()
    evaluation = evaluate(model, episodes=args.episodes, seeds="heldout", env_kwargs=config.env_kwargs())
    seconds = time.perf_counter() - began
    table = summarise(evaluation)
    text = markdown_table(table, evaluation["episodes"])
    CURVE.parent.mkdir(parents=True, exist_ok=True)
    if (run / "evaluations.npz").is_file():
        learning_curve_figure(run, CURVE)
    trajectory_figure(evaluation, TRAJ, config.env_kwargs())
    policy, oracle = table["policy"], table["planner (oracle)"]
    train_line = (f"Training: {summary.get('timesteps', '?')} steps in {summary.get('seconds', 0) / 60:.1f} min "
                  f"({summary.get('steps_per_second', 0):.0f} steps/s) on this 2-core machine."
                  if summary else f"Training: not recorded ({_shown(run / 'train.json')} is absent: the model "
                  "was trained in another run folder).")
    verdict = (f"Targets: success ≥ {TARGET_SUCCESS * 100:g} % → {policy['success_rate']:.0%}; path cost ≤ "
               f"{TARGET_COST_VS_ORACLE:g} × oracle → {policy['cost_vs_oracle']:.2f} × (on the episodes it "
               f"reached); ground-truth planner success {oracle['success_rate']:.0%}.")

    def body(folder: Path) -> str:
        """The generated block, with figure links relative to ``folder`` (where the file lives)."""
        return "\n".join([
            f"`{command}` ({config_path.relative_to(ROOT)}); "
            f"{evaluation['episodes']} episodes on the held-out terrain seeds "
            f"{evaluation['seeds'][0]} … {evaluation['seeds'][-1]}, the same start and goal for every agent "
            f"(`reset(seed=k)`). Path cost is ∫ (1 + {PATH_COST_WEIGHT:g} · cost) ds on the ground truth, means "
            "over the successful "
            f"episodes, and cost / oracle over each agent's successful episodes: {ORACLE_RULE}. The sensed planner "
            "replans on the fused LIDAR map after every stop (unknown = free).",
            "",
            text.rstrip(),
            "",
            train_line,
            verdict,
            f"Evaluation took {seconds:.0f} s.",
            "",
            *figure_links(folder),
        ])

    if model.resolve() != POLICY.resolve() and model.is_file() and model.stat().st_size < 5 * 2**20:
        POLICY.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(model, POLICY)
        shutil.copyfile(config_path, POLICY.with_suffix(".yaml"))
    publish(body)
    print(body(ROOT))
    minutes = summary["seconds"] / 60 if "seconds" in summary else None
    return check_targets([
        Target(f"policy success, {evaluation['episodes']} held-out episodes", policy["success_rate"], ">=",
               TARGET_SUCCESS),
        Target("policy path cost / oracle's (episodes it reached)", policy["cost_vs_oracle"], "<=",
               TARGET_COST_VS_ORACLE, "×"),
        Target("training time", minutes, "<=", TARGET_TRAINING_MIN, " min", note=f"no train.json in {run}"),
    ])


def figure_links(folder: Path) -> list[str]:
    """The Markdown images of the two figures, with paths relative to ``folder`` (where the file lives)."""
    return [f"![learning curve]({os.path.relpath(CURVE, folder)})",
            f"![trajectories]({os.path.relpath(TRAJ, folder)})"]


def publish(body, results: Path = RESULTS, readme: Path = README) -> None:
    """Replace the generated block of docs/results/rovergrid.md and of the README by ``body(folder)``.

    Only the text between the block's markers changes; a file without them is refused, not overwritten.
    """
    for path in (results, readme):
        write_generated(path, BLOCK, body(path.parent))


if __name__ == "__main__":
    raise SystemExit(main())
