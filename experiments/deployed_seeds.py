"""Each training seed's policy as a rover would deploy it: alone, behind the arc shield, and with the shield and the
progress check's recovery, on the same held-out episodes, reported over seeds.

    python experiments/deployed_seeds.py --run trainrun_route [--seeds 0 1 2] [--episodes 100] [--workers 2] \
        [--write]

``RUN/seed_s/best_policy.npz`` of each seed (what ``experiments/train_seeds.py`` trains) is driven in the env of
the config it was trained with (the policy file's header) by ``evaluate``'s ``policy``, ``policy (shielded)`` and
``policy (shield + recovery)`` agents (:mod:`terrain_rl.envs.shield`, :mod:`terrain_rl.envs.recovery`). Reported
per seed and as mean ± standard deviation over seeds: success, crash and timeout of each, the recovering row's
cost / oracle, and the share of its steps the planner agent drove. ``--write`` fills the generated block
``deployed-seeds`` of the README and of ``docs/results/ppo_rovergrid_v1_route.md``. Exits 1 if the recovering
row misses issue 16's targets (success ≥ 95 %, crashes ≤ 2 %, cost ≤ 1.2 × oracle, means over seeds).
"""

from __future__ import annotations

import argparse
import shlex
import time
from pathlib import Path

import numpy as np

from terrain_rl.results import Target, check_targets, parse_results_args, write_generated

ROOT = Path(__file__).resolve().parent.parent
BLOCK = "deployed-seeds"
PATHS = (ROOT / "README.md", ROOT / "docs" / "results" / "ppo_rovergrid_v1_route.md")
TARGET_SUCCESS, TARGET_CRASH, TARGET_COST = 0.95, 0.02, 1.2


def main(argv=None) -> int:
    from terrain_rl.errors import InputError
    from terrain_rl.rl.config import config_for_model
    from terrain_rl.rl.evaluate import RECOVERING, SHIELDED, evaluate, summarise
    from terrain_rl.rl.seeds import spread

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, help="the seeds' run folder (RUN/seed_s/best_policy.npz)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes per seed (default 100)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    args, argv = parse_results_args(parser, argv, PATHS, BLOCK)
    if len(set(args.seeds)) != len(args.seeds) or len(args.seeds) < 2:
        parser.error("--seeds takes at least two different seeds")
    began = time.perf_counter()
    agents = ("policy", SHIELDED, RECOVERING)
    tables, shares, counts = [], [], []
    policies = [Path(args.run) / f"seed_{seed}" / "best_policy.npz" for seed in args.seeds]
    for policy in policies:  # all of them now, not after minutes of evaluation
        if not policy.is_file():
            raise InputError(f"{policy} does not exist: train the seed first (experiments/train_seeds.py --run "
                             f"{args.run})")
    for seed, policy in zip(args.seeds, policies, strict=True):
        config = config_for_model(policy, None)
        evaluation = evaluate(policy, episodes=args.episodes, seeds="heldout", env_kwargs=config.env_kwargs(),
                              agents=agents, workers=args.workers, env_id=config.env_id)
        tables.append(summarise(evaluation))
        results = evaluation["rows"][RECOVERING]["results"]
        shares.append(sum(r["recovery_steps"] for r in results) / sum(r["steps"] for r in results))
        counts.append(sum(r["recovery_steps"] > 0 for r in results))
        print(f"seed {seed}: " + ", ".join(f"{agent} {tables[-1][agent]['success_rate']:.0%}" for agent in agents),
              flush=True)

    def triple(row: dict) -> str:
        return f"{row['success_rate']:.0%} / {row['crash_rate']:.0%} / {row['timeout_rate']:.0%}"

    rows = ["| seed | policy | shielded | shield + recovery | cost / oracle | steps the planner drove |",
            "|---|---|---|---|---|---|"]
    for seed, table, share, count in zip(args.seeds, tables, shares, counts, strict=True):
        rows.append(f"| {seed} | {triple(table['policy'])} | {triple(table[SHIELDED])} | "
                    f"{triple(table[RECOVERING])} | {table[RECOVERING]['cost_vs_oracle']:.2f} | "
                    f"{share:.1%} (in {count} episodes) |")
    keys = ("success_rate", "crash_rate", "timeout_rate", "cost_vs_oracle")
    over = {agent: spread([t[agent] for t in tables], keys) for agent in agents}

    def pm(agent: str) -> str:
        return " / ".join(f"{over[agent][k][0]:.1%} ± {over[agent][k][1]:.1%}" for k in keys[:3])

    rows.append(f"| **mean ± sd** | {pm('policy')} | {pm(SHIELDED)} | **{pm(RECOVERING)}** | "
                f"{over[RECOVERING]['cost_vs_oracle'][0]:.2f} | {np.mean(shares):.1%} |")
    command = shlex.join(["python", "experiments/deployed_seeds.py", *argv])
    text = "\n".join([
        f"`{command}` ({time.perf_counter() - began:.0f} s): each seed's best model on the same {args.episodes} "
        "held-out episodes, success / crash / timeout: alone, behind the arc shield (0.05 m over the inscribed "
        "radius), and with the shield (0.1 m) after the progress check's recovery (a rover that has not moved "
        "0.5 m in 10 s is driven by the planner agent on its sensed map for 5 s); cost / oracle of the recovering "
        "row, and the share of its steps the planner drove.", "", *rows]) + "\n"
    print(text)
    if args.write:
        for path in PATHS:
            write_generated(path, BLOCK, text)
    return check_targets([
        Target("success with the shield and recovery, mean over seeds", over[RECOVERING]["success_rate"][0], ">=",
               TARGET_SUCCESS),
        Target("crash rate with the shield and recovery, mean over seeds", over[RECOVERING]["crash_rate"][0], "<=",
               TARGET_CRASH),
        Target("cost / oracle with the shield and recovery", over[RECOVERING]["cost_vs_oracle"][0], "<=",
               TARGET_COST, "×"),
    ])


if __name__ == "__main__":
    raise SystemExit(main())
