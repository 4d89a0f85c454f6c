"""One source for the path-cost weight: the planner's default, which every other user reads."""

import ast
import inspect
from pathlib import Path

import numpy as np
from planning_helpers import make_map

from terrain_rl.cli import main
from terrain_rl.envs.baselines import PlannerAgent
from terrain_rl.envs.world import path_cost
from terrain_rl.planning import PATH_COST_WEIGHT, Planner, plan_path, traversal_cost
from terrain_rl.planning.service import CostMapService

PACKAGE = Path(__file__).resolve().parents[1] / "terrain_rl"


def test_it_is_the_default_of_every_weight():
    assert PATH_COST_WEIGHT == 5.0
    for function in (traversal_cost, Planner, plan_path, CostMapService.plan, PlannerAgent, path_cost):
        assert inspect.signature(function).parameters["weight"].default is PATH_COST_WEIGHT, function


def test_it_is_defined_once():
    defined = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                names = [t.id for t in targets if isinstance(t, ast.Name)]
                if "PATH_COST_WEIGHT" in names:
                    defined.append(str(path.relative_to(PACKAGE)))
    assert defined == ["planning/planner.py"]


def test_the_plan_command_defaults_to_it(tmp_path, capsys):
    cost_map = make_map(np.full((3, 20), 0.5), np.ones((3, 20)))
    cost_map.save(tmp_path / "map.npz")
    assert main(["plan", str(tmp_path / "map.npz"), "--start", "0.05,0.15", "--goal", "1.95,0.15",
                 "--no-inflation"]) == 0
    cost = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("cost"))
    assert cost.split()[1] == f"{1.9 * (1 + PATH_COST_WEIGHT * 0.5):.3f}" and "w = 5)" in cost
