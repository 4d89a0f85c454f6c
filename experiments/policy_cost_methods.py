"""The shipped RoverGrid-v1 policy driving on each cost method's map: the paper's thresholds it trained with,
the saliency classifier and the boosted cell trees (issue 16, item 6).

    python experiments/policy_cost_methods.py [--episodes 100] [--methods thresholds,saliency,boosted] [--write]

The shipped policy is the route-guided one (experiments/policies/ppo_rovergrid_v1_route.npz), alone and with the
arc shield and the progress check's recovery (the deployed stack). The same held-out episodes for every decision
(``reset(seed=k)``); the policy was trained on the thresholds' maps (``mapping.map_cost_method``), so the
classifiers' rows measure how it drives on another decision's map, without retraining. A classifier keeps the
world map's step and slope limits (``ClassifierCostMethod(geometry=)``) and is decided around what each stop
changed, its reach grown by its widest context window (11 × 11 cells); the boosted trees are fitted first, on the
synthetic benchmark's training cells. ``--write`` fills the block
``v1-cost-methods`` of docs/results/ppo_rovergrid_v1_route.md and the README. About 10 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from terrain_rl.results import require_markers, write_generated

ROOT = Path(__file__).resolve().parent.parent
POLICY = ROOT / "experiments" / "policies" / "ppo_rovergrid_v1_route.npz"
RESULTS, README = ROOT / "docs" / "results" / "ppo_rovergrid_v1_route.md", ROOT / "README.md"
AGENTS = ("policy", "policy (shield + recovery)")
BLOCK = "v1-cost-methods"
METHODS = ("thresholds", "saliency", "boosted")


def cost_method(name: str):
    if name == "thresholds":
        return None  # the env's default: mapping.map_cost_method()
    if name == "saliency":
        return "saliency"  # the env's shipped cell classifier, with the world map's step and slope limits
    sys.path.insert(0, str(ROOT / "experiments"))
    from classifier_in_the_loop import boosted_cost_method

    return boosted_cost_method()


def _outcomes(row) -> str:
    return f"{row['success_rate']:.0%} / {row['crash_rate']:.0%} / {row['timeout_rate']:.0%}"


def main(argv=None) -> int:
    from terrain_rl.rl.config import config_for_model
    from terrain_rl.rl.evaluate import evaluate, summarise

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes (default 100)")
    parser.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated, of {', '.join(METHODS)}")
    parser.add_argument("--write", action="store_true", help="write the table into the docs' generated blocks")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        parser.error(f"unknown methods {unknown}; choose from {', '.join(METHODS)}")
    if args.write:
        for path in (RESULTS, README):
            require_markers(path, BLOCK)
    config = config_for_model(POLICY)
    lines = [f"`{shlex.join(['python', 'experiments/policy_cost_methods.py', *argv])}`: the shipped v1 policy "
             f"({POLICY.relative_to(ROOT)}, trained on the thresholds' maps) on {args.episodes} held-out episodes "
             "of TerrainRL/RoverGrid-v1 with each decision, alone and with the shield and the recovery; cost / "
             "oracle over each row's successful episodes; recall and false-lethal are the policy's own maps'.", "",
             "| cost method | policy: success / crash / timeout | cost / oracle | shield + recovery | cost / oracle "
             "| scans / m | hazard recall at decision time | false-lethal | evaluation (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name in methods:
        began = time.perf_counter()
        kwargs = dict(config.env_kwargs())
        method = cost_method(name)
        if method is not None:
            kwargs["cost_method"] = method
        evaluation = evaluate(POLICY, episodes=args.episodes, seeds="heldout", env_kwargs=kwargs, agents=AGENTS,
                              env_id=config.env_id, workers=2)
        rows = summarise(evaluation)
        alone, stack = rows[AGENTS[0]], rows[AGENTS[1]]
        lines.append(f"| {name} | {_outcomes(alone)} | {alone['cost_vs_oracle']:.2f} | {_outcomes(stack)} | "
                     f"{stack['cost_vs_oracle']:.2f} | {alone['scans_per_m']:.2f} | {alone['hazard_recall']:.1%} | "
                     f"{alone['false_lethal_rate']:.1%} | {time.perf_counter() - began:.0f} |")
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    print(text)
    if args.write:
        for path in (RESULTS, README):
            write_generated(path, BLOCK, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
