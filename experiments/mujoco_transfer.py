"""Physics transfer: the shipped grid-trained policy and the planners on held-out terrains in RoverMujoco-v0.

    python experiments/mujoco_transfer.py [--episodes 50] [--workers 2] [--fine-tuned POLICY.npz]

The same held-out terrains, starts and goals as RoverGrid-v0's evaluation (terrain seeds 100000 …,
``reset(seed=k)``), driven by MuJoCo's rover: four steered velocity-servo wheels under the policy's (v, ω) arcs,
re-steered at 10 Hz, the scanner nodding one line per tick from the chassis' true pose. Each agent decides as often
as the policy learned to (``dt`` 0.5 s, RoverGrid-v0's: ``TrainConfig.env_kwargs_for``), each command held for five
control ticks. Agents: the shipped policy
(experiments/policies/ppo_rovergrid.npz, trained on the grid env only), the planner on the sensed map, and the
planner on the ground truth (what the physics allows a good driver); then the policy and the sensed planner again
with the env's stops on demand (``scan_policy="on_demand"``: a full scan whenever the ground ahead is undecided,
besides the nodding lines); with ``--fine-tuned``, also that policy (the
grid policy fine-tuned in MuJoCo: ``terrain-rl train --config experiments/configs/ppo_mujoco_finetune.yaml
--init-weights experiments/policies/ppo_rovergrid.npz``) on the same episodes. Replaces the generated block
``mujoco-transfer`` of docs/results/transfer.md and of the README. Exits 1 if the policy's success in MuJoCo is
below 85 % (issue 16's target for RoverMujoco-v0, transferred or fine-tuned: the better of the two, in the env's
default sensing; the rows with stops on demand are reported, not counted).

    python experiments/mujoco_transfer.py --route [--episodes 50] [--workers 2]

The shipped route-guided RoverGrid-v1 policy (experiments/policies/ppo_rovergrid_v1_route.npz, grid-trained, not
fine-tuned) instead, in the sensing it learned with (stops on demand, its route hint planned on the sensed map):
alone, shielded, and with the shield and the recovery, beside the planners under the same stops. Replaces the
generated block ``mujoco-transfer-route``; exits 1 if the policy alone succeeds in fewer than 85 %.
"""

from __future__ import annotations

import argparse
import shlex
import time
from pathlib import Path

from terrain_rl.results import Target, check_targets, parse_results_args, write_generated

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "transfer.md"
README = ROOT / "README.md"
BLOCK = "mujoco-transfer"
ENV_ID = "TerrainRL/RoverMujoco-v0"
POLICY = ROOT / "experiments" / "policies" / "ppo_rovergrid.npz"
ROUTE_POLICY = ROOT / "experiments" / "policies" / "ppo_rovergrid_v1_route.npz"
ROUTE_BLOCK = "mujoco-transfer-route"
ROUTE_AGENTS = ("policy", "policy (shielded)", "policy (shield + recovery)", "planner (sensed)", "planner (oracle)")
AGENTS = ("policy", "planner (sensed)", "planner (oracle)")
TUNED = "policy, fine-tuned in MuJoCo"
#: The agents measured again with the env's stops on demand, and the suffix of their rows.
ON_DEMAND_AGENTS = ("policy", "planner (sensed)")
ON_DEMAND = ", stops on demand"


def main(argv=None) -> int:
    from terrain_rl.rl.evaluate import evaluate, summarise
    from terrain_rl.rl.policy import read_policy_config

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50, help="held-out episodes (default 50)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--fine-tuned", default=None, help="a policy fine-tuned in MuJoCo, evaluated beside")
    parser.add_argument("--route", action="store_true",
                        help="the shipped route-guided v1 policy instead, with its stops on demand")
    args, argv = parse_results_args(parser, argv, (RESULTS, README),
                                    lambda options: ROUTE_BLOCK if options.route else BLOCK)
    route = args.route
    if route and args.fine_tuned:
        parser.error("--fine-tuned compares with the v0 policy; leave it out with --route")
    began = time.perf_counter()

    def held_out(policy: Path, agents, **env_kwargs):
        return evaluate(policy, episodes=args.episodes, seeds="heldout",
                        env_kwargs={**read_policy_config(policy).env_kwargs_for(ENV_ID), **env_kwargs},
                        agents=agents, workers=args.workers, env_id=ENV_ID)

    if route:
        evaluation = held_out(ROUTE_POLICY, ROUTE_AGENTS, scan_policy="on_demand")
        return _report(args, argv, began, evaluation, summarise(evaluation), ROUTE_BLOCK,
                       f"the shipped route-guided RoverGrid-v1 policy ({ROUTE_POLICY.relative_to(ROOT)}, trained "
                       "on the grid only, not fine-tuned) in the sensing it learned with (stops on demand, its "
                       "route hint planned on the sensed map), alone, shielded and with the shield and the "
                       "recovery; the planners under the same stops")
    evaluation = held_out(POLICY, AGENTS)
    table = summarise(evaluation)
    if args.fine_tuned:
        # with the planner on the ground truth again (deterministic: the same episodes), for its cost / oracle
        tuned = summarise(held_out(Path(args.fine_tuned), ("policy", "planner (oracle)")))
        table = {"policy": table["policy"], TUNED: tuned["policy"],
                 **{k: v for k, v in table.items() if k != "policy"}}
    # with the planner on the ground truth again, for the cost / oracle of the rows
    on_demand = summarise(held_out(POLICY, ON_DEMAND_AGENTS + ("planner (oracle)",), scan_policy="on_demand"))
    table.update({agent + ON_DEMAND: on_demand[agent] for agent in ON_DEMAND_AGENTS})
    return _report(args, argv, began, evaluation, table, BLOCK, "the grid-trained policy with no fine-tuning"
                   + (f" and {TUNED} ({args.fine_tuned})" if args.fine_tuned else ""))


def _report(args, argv, began, evaluation, table, block, what) -> int:
    """Print the table, write it into ``block`` with ``--write``, and check the policy's success."""
    from terrain_rl.rl.report import markdown_table

    statuses = {}
    for result in evaluation["rows"]["policy"]["results"]:
        statuses[result["status"]] = statuses.get(result["status"], 0) + 1
    command = shlex.join(["python", "experiments/mujoco_transfer.py", *argv])
    text = (f"`{command}` ({time.perf_counter() - began:.0f} s): {args.episodes} held-out terrains in "
            f"TerrainRL/RoverMujoco-v0, {what}.\n\n"
            + markdown_table(table, evaluation["episodes"])
            + "\nHow the policy's episodes ended: "
            + ", ".join(f"{name} {count}" for name, count in sorted(statuses.items())) + ".\n")
    print(text)
    if args.write:
        for path in (RESULTS, README):
            write_generated(path, block, text)
    best = max(table[k]["success_rate"] for k in ("policy", TUNED) if k in table)
    return check_targets([Target("the policy's success in MuJoCo (transferred or fine-tuned)", best * 100,
                                 ">=", 85.0, " %")])


if __name__ == "__main__":
    raise SystemExit(main())
