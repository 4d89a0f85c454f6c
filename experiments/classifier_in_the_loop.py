"""Does the learned classifier make the rover safer than the paper's thresholds? The sensed planner, in the loop.

    python experiments/classifier_in_the_loop.py [--episodes 100]

The planner replanning on the env's fused TerrainMap (``scan_policy="on_demand"``), on the 100 held-out
RoverGrid-v0 terrains of the ``lunar`` preset (its default) and 100 of the ``field`` preset, once with the map's
default decision (``mapping.map_cost_method()``: the paper's thresholds with the plane-removed step and the slope
limit), once with the shipped saliency classifier's cost method (``classify.default_model()``, the synthetic
cell model) and once with gradient-boosted cell trees (``evaluate.boosted_cell_classifier()``, trained in the run
on the same synthetic training seeds and cell features as the shipped model) deciding the same fused cells. The
classifiers keep the thresholds' geometric limits (plane-removed steps, the highest point over the ground, the
slope limit) lethal whatever they say (``ClassifierCostMethod(geometry=map_cost_method())``, as the envs'
``cost_method="saliency"`` does), and the world map's own rules (shadows, hidden far sides, depressions,
overhead points) apply to all three. Replaces
the generated block ``classifier-in-the-loop`` of docs/results/classifier_in_the_loop.md and the README; exits 1
if the shipped classifier's crash rate is not at most half the thresholds' with a success rate no lower, on each
preset. About 6 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from terrain_rl.results import Target, check_targets, require_markers, write_generated

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "classifier_in_the_loop.md"
README = ROOT / "README.md"
BLOCK = "classifier-in-the-loop"
PRESETS = ("lunar", "field")


def boosted_cost_method():
    """Boosted cell trees fitted on the synthetic benchmark's training cells, as a cost method."""
    import warnings

    from terrain_rl.classify import datasets
    from terrain_rl.classify.costs import ClassifierCostMethod
    from terrain_rl.classify.evaluate import boosted_cell_classifier
    from terrain_rl.mapping import map_cost_method
    from terrain_rl.sim.presets import PRESETS as SCAN_PRESETS

    X, y, _ = datasets.stack_scans(datasets.synthetic_scans(datasets.CLASSIFIER_TRAIN_SEEDS, SCAN_PRESETS))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ClassifierCostMethod(boosted_cell_classifier().fit(X, y), geometry=map_cost_method())


def main(argv=None) -> int:
    from terrain_rl.classify import default_model
    from terrain_rl.mapping import map_cost_method
    from terrain_rl.rl.evaluate import evaluate, summarise

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes per preset (default 100)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    for path in (RESULTS, README):
        require_markers(path, BLOCK)
    lines = [f"`{shlex.join(['python', 'experiments/classifier_in_the_loop.py', *argv])}`: the sensed planner "
             f"(scan on demand) on {args.episodes} held-out terrains per preset, the same start and goal for both "
             "decisions; path cost over each decision's successful episodes against the oracle's, the episode's "
             "lowest-cost crash-free path on the ground truth (terrain_rl/envs/oracle.py: ≥ 1 by construction).",
             "",
             "| preset | decision | success | crash | timeout | cost / oracle | hazard recall at decision time | "
             "false-lethal |", "|---|---|---|---|---|---|---|---|"]
    rows, targets = {}, []
    decisions = (("thresholds (map_cost_method)", None),
                 ("saliency classifier", default_model(geometry=map_cost_method())),
                 ("boosted cell trees", boosted_cost_method()))
    for preset in PRESETS:
        for decision, method in decisions:
            kwargs = {"scan_policy": "on_demand", "preset": preset}
            if method is not None:
                kwargs["cost_method"] = method
            evaluation = evaluate(None, episodes=args.episodes, seeds="heldout", env_kwargs=kwargs,
                                  agents=("planner (sensed)", "planner (oracle)"))
            row = summarise(evaluation)["planner (sensed)"]
            rows[preset, decision] = row
            lines.append(f"| {preset} | {decision} | {row['success_rate']:.0%} | {row['crash_rate']:.0%} | "
                         f"{row['timeout_rate']:.0%} | {row['cost_vs_oracle']:.2f} | {row['hazard_recall']:.1%} | "
                         f"{row['false_lethal_rate']:.1%} |")
            print(lines[-1], flush=True)
        baseline, learned = rows[preset, "thresholds (map_cost_method)"], rows[preset, "saliency classifier"]
        targets += [
            Target(f"{preset}: classifier crash rate ≤ half the thresholds' ({baseline['crash_rate']:.0%})",
                   learned["crash_rate"] * 100, "<=", baseline["crash_rate"] * 50, " %"),
            Target(f"{preset}: classifier success ≥ the thresholds'", learned["success_rate"] * 100, ">=",
                   baseline["success_rate"] * 100, " %"),
        ]
    body = "\n".join(lines) + "\n"
    for path in (RESULTS, README):
        write_generated(path, BLOCK, body)
    return check_targets(targets)


if __name__ == "__main__":
    raise SystemExit(main())
