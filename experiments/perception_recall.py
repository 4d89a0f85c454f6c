"""The world map in the rover's loop: the sensed planner on the 100 held-out RoverGrid-v0 episodes, with its map's
hazard recall at decision time and false-lethal rate, for the paper's stop schedule and for scan-on-demand.

    python experiments/perception_recall.py [--episodes 100]

Runs ``terrain_rl.rl.evaluate.evaluate`` with the two planners (the sensed one replanning on the env's fused
TerrainMap, and the oracle on the ground truth) under ``scan_policy="schedule"`` (a stop every 8 steps or 2 m,
the v0 default) and ``scan_policy="on_demand"`` (a stop whenever undecided ground lies in the next
``lookahead`` metres ahead of the bumper). The perception columns are defined in
:mod:`terrain_rl.envs.perception`. Replaces the generated block ``perception`` of docs/results/perception.md and
of the README (text outside the markers is kept). Exits 1 if a target is missed (on-demand sensed planner:
crashes ≤ 2 %, success ≥ 97 %, path cost ≤ 1.15 × the oracle's, hazard recall ≥ 0.98, false-lethal ≤ 2 %).
About a minute on 2 cores.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from terrain_rl.results import Target, check_targets, require_markers, write_generated

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "perception.md"
README = ROOT / "README.md"
BLOCK = "perception"
AGENTS = ("planner (sensed)", "planner (oracle)")
POLICIES = ("schedule", "on_demand")


def main(argv=None) -> int:
    from terrain_rl.envs.oracle import ORACLE_RULE
    from terrain_rl.rl.evaluate import evaluate, summarise
    from terrain_rl.rl.report import markdown_table

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes (default 100)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    command = shlex.join(["python", "experiments/perception_recall.py", *argv])
    for path in (RESULTS, README):
        require_markers(path, BLOCK)
    sections, tables = [], {}
    for policy in POLICIES:
        began = time.perf_counter()
        evaluation = evaluate(None, episodes=args.episodes, seeds="heldout", env_kwargs={"scan_policy": policy},
                              agents=AGENTS)
        tables[policy] = summarise(evaluation)
        sections.append(f"**scan_policy=\"{policy}\"** ({time.perf_counter() - began:.0f} s)\n\n"
                        + markdown_table(tables[policy], evaluation["episodes"]))
    sensed = tables["on_demand"]["planner (sensed)"]
    body = (f"`{command}`: the planners on the {args.episodes} held-out RoverGrid-v0 episodes (terrain seeds "
            "100000 …), the same start and goal for both. The sensed planner plans on the env's fused TerrainMap "
            f"(unknown free beyond its sensor) and never drives into undecided ground; {ORACLE_RULE}. Hazard "
            "recall at decision time: of the ground-truth lethal map cells that came within 1.5 m of the "
            "footprint, the share the map marked lethal while the rover was still ≥ 1.0 m away; the cells an "
            "episode starts within 1.5 m of are counted apart, since the rover did not drive up to them and no map "
            f"can mark those within 1.0 m in time (on demand: {sensed['hazards_met']:,} cells met on the way, "
            f"{sensed['hazards_at_start']:,} at the starts). "
            "False-lethal: of the seen cells free in the ground truth, the share marked lethal.\n\n"
            + "\n".join(sections))
    for path in (RESULTS, README):
        write_generated(path, BLOCK, body)
    print(body)
    return check_targets([
        Target("sensed planner crashes (on demand)", sensed["crash_rate"] * 100, "<=", 2.0, " %"),
        Target("sensed planner success (on demand)", sensed["success_rate"] * 100, ">=", 97.0, " %"),
        Target("sensed planner path cost / oracle", sensed["cost_vs_oracle"], "<=", 1.15, "×"),
        Target("hazard recall at decision time", sensed["hazard_recall"], ">=", 0.98),
        Target("false-lethal rate", sensed["false_lethal_rate"] * 100, "<=", 2.0, " %"),
    ])


if __name__ == "__main__":
    raise SystemExit(main())
