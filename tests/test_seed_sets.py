"""One seed-set vocabulary: every seed set under terrain_rl is named <what it trains>_<split>_SEEDS, and each
name is defined in one place, so no name means two sets."""

import ast
import re
from pathlib import Path

from terrain_rl.classify import datasets
from terrain_rl.envs import world

PACKAGE = Path(__file__).resolve().parents[1] / "terrain_rl"
NAME = re.compile(r"(QUICK_)?(POLICY|CLASSIFIER)_(TRAIN|VALIDATION|HELDOUT)_SEEDS")


def seed_sets() -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Assign):
                for target in node.targets:
                    if isinstance(target, ast.Name) and target.id.endswith("_SEEDS"):
                        found.setdefault(target.id, []).append(str(path.relative_to(PACKAGE)))
    return found


def test_every_seed_set_has_one_name_of_the_vocabulary():
    found = seed_sets()
    assert set(found) == {"POLICY_TRAIN_SEEDS", "POLICY_VALIDATION_SEEDS", "POLICY_HELDOUT_SEEDS",
                          "CLASSIFIER_TRAIN_SEEDS", "CLASSIFIER_HELDOUT_SEEDS", "QUICK_CLASSIFIER_TRAIN_SEEDS",
                          "QUICK_CLASSIFIER_HELDOUT_SEEDS"}
    assert all(NAME.fullmatch(name) for name in found)
    assert {name: places for name, places in found.items() if len(places) != 1} == {}


def test_the_splits_are_disjoint_and_the_quick_sets_are_subsets():
    assert not set(world.POLICY_TRAIN_SEEDS) & (set(world.POLICY_VALIDATION_SEEDS) | set(world.POLICY_HELDOUT_SEEDS))
    assert not set(datasets.CLASSIFIER_TRAIN_SEEDS) & set(datasets.CLASSIFIER_HELDOUT_SEEDS)
    assert set(datasets.QUICK_CLASSIFIER_TRAIN_SEEDS) <= set(datasets.CLASSIFIER_TRAIN_SEEDS)
    assert set(datasets.QUICK_CLASSIFIER_HELDOUT_SEEDS) <= set(datasets.CLASSIFIER_HELDOUT_SEEDS)
    assert world.SEED_SETS == {"train": world.POLICY_TRAIN_SEEDS, "validation": world.POLICY_VALIDATION_SEEDS,
                               "heldout": world.POLICY_HELDOUT_SEEDS}
