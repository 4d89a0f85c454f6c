"""``terrain-rl evaluate-policy POLICY.npz [--episodes 100]``: the policy and the planner baselines on held-out
terrains, as a Markdown table and a trajectory figure."""

from __future__ import annotations


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("evaluate-policy", help="evaluate a trained policy against planner baselines",
                              description="Run a trained PPO policy, the planner replanning on the sensed map and "
                                          "the planner on the ground truth (oracle) on the same held-out "
                                          "episodes; report success and crash rates, path length and cost, time, "
                                          "LIDAR stops per metre, and the sensed map's hazard recall at decision "
                                          "time and false-lethal rate.")
    p.add_argument("model", help="a policy weights .npz written by terrain-rl train (e.g. runs/NAME/best_policy.npz), "
                                 "or an SB3 model .zip with --trust-pickle")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow an SB3 .zip, which is unpickled on loading and can run code hidden in it: only for "
                        "files you trust")
    p.add_argument("--episodes", type=int, default=100, help="episodes (default 100)")
    p.add_argument("--seeds", default="heldout",
                   help="terrain seed set: heldout (default), validation, train, or comma-separated integers")
    p.add_argument("--allow-training-seeds", action="store_true",
                   help="allow --seeds that include training terrains (refused by default: the figures would not "
                        "measure generalisation)")
    p.add_argument("--config", default=None, help="training config (default: config.yaml beside the model)")
    p.add_argument("--table", default=None, help="write the Markdown table here")
    p.add_argument("--figure", default=None, help="write the trajectory figure (PNG) here")
    p.add_argument("--json", default=None, help="write the per-episode results as JSON here")
    p.add_argument("--scan-policy", choices=("schedule", "on_demand", "learned"), default=None,
                   help="when the rover stops to scan: on a schedule (the config's scan_every / scan_distance), "
                        "on demand, whenever the ground ahead is undecided, or learned, where the policy takes its "
                        "stop action (a policy trained so; the planners stop where on demand would) (default: the "
                        "config's)")
    p.add_argument("--cost-method", default=None, metavar="NAME|MODEL.npz",
                   help="the sensed map's decision: thresholds, saliency (the shipped cell classifier) or a saved "
                        "cell model (default: the config's, else thresholds)")
    p.add_argument("--env", default=None,
                   choices=("TerrainRL/RoverGrid-v0", "TerrainRL/RoverGrid-v1", "TerrainRL/RoverMujoco-v0"),
                   help="the env to drive in (default: the one the model's config trained in, else RoverGrid-v0; "
                        "RoverMujoco-v0: the same terrains and goals with the physics rover, the policy's transfer); "
                        "in another env than its own the policy still acts every dt of its training (0.5 s for a "
                        "grid policy)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="split the episodes over N processes (the same table as one process, but the decision "
                        "times)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--stochastic", action="store_true",
                   help="also run the policy sampling its actions (a 'policy (stochastic)' row)")
    p.add_argument("--shield", action="store_true",
                   help="also run the policy with its arcs through the safety shield (a 'policy (shielded)' row: "
                        "no arc that brings the rover within its inscribed radius + 0.05 m of a lethal cell of its "
                        "sensed map)")
    p.add_argument("--recovery", action="store_true",
                   help="also run the shielded policy with a progress check and recovery (a 'policy (shield + "
                        "recovery)' row: when the rover has not moved 0.5 m in 10 s the planner agent on its sensed "
                        "map drives for 5 s, its arcs through the shield too)")
    p.set_defaults(func=run)


def parse_seeds(text: str):
    from ..errors import InputError

    if text in ("heldout", "validation", "train"):
        return text
    try:
        return [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise InputError(f"--seeds must be heldout, validation, train or integers separated by commas, "
                         f"got {text!r}") from None


def run(args) -> int:
    import json
    import sys

    from .._atomic import write_text_atomic
    from ..rl.config import config_for_model
    from ..rl.evaluate import AGENTS, RECOVERING, SHIELDED, evaluate, summarise
    from ..rl.report import markdown_table, trajectory_figure
    from ._common import check_figure, check_output

    # Every output is checked before the evaluation, which takes minutes.
    if args.table:
        check_output(args.table, (".md", ".txt"), what="table")
    if args.figure:
        check_figure(args.figure)
    if args.json:
        check_output(args.json, (".json",), what="JSON")
    config = config_for_model(args.model, args.config)
    env_id = args.env or (config.env_id if config is not None else None)
    env_kwargs = {} if config is None else config.env_kwargs_for(env_id)
    if args.scan_policy is not None:
        env_kwargs = {**env_kwargs, "scan_policy": args.scan_policy}
    if args.cost_method is not None:
        env_kwargs = {**env_kwargs, "cost_method": args.cost_method}
    agents = (AGENTS[:1] + (("policy (stochastic)",) if args.stochastic else ())
              + ((SHIELDED,) if args.shield else ()) + ((RECOVERING,) if args.recovery else ()) + AGENTS[1:])
    evaluation = evaluate(args.model, episodes=args.episodes, seeds=parse_seeds(args.seeds), env_kwargs=env_kwargs,
                          agents=agents, trust_pickle=args.trust_pickle, workers=args.workers,
                          allow_training_seeds=args.allow_training_seeds,
                          **({"env_id": env_id} if env_id else {}),
                          progress=not args.no_progress and sys.stderr.isatty() and not args.workers)
    seed_set = {"heldout": "held-out", "validation": "validation", "train": "training"}.get(args.seeds, "chosen")
    table = markdown_table(summarise(evaluation), evaluation["episodes"], seed_set)
    print(table, end="")
    if args.table:
        write_text_atomic(args.table, table)
    if args.figure:
        trajectory_figure(evaluation, args.figure)
        print(f"trajectories: {args.figure}")
    if args.json:
        write_text_atomic(args.json, json.dumps({k: v for k, v in evaluation.items()}, indent=1, default=str))
    return 0
