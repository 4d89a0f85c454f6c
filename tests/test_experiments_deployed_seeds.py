"""experiments/deployed_seeds.py: the seeds' table over a run folder, and a missing seed named."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from conftest import load_script

from terrain_rl.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "experiments" / "policies" / "ppo_rovergrid_v1_route.npz"
SCRIPT = "experiments/deployed_seeds.py"


def test_two_seeds_of_one_policy_give_equal_rows_and_no_spread(tmp_path, capsys):
    for seed in (0, 1):
        (tmp_path / f"seed_{seed}").mkdir()
        shutil.copyfile(POLICY, tmp_path / f"seed_{seed}" / "best_policy.npz")
    code = load_script(SCRIPT).main(["--run", str(tmp_path), "--seeds", "0", "1", "--episodes", "2", "--workers", "1"])
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| 0 |") or line.startswith("| 1 |")]
    assert len(rows) == 2 and rows[0][4:] == rows[1][4:]  # the same policy on the same episodes
    mean = next(line for line in out.splitlines() if line.startswith("| **mean ± sd**"))
    assert mean.count("± 0.0%") == 9  # success, crash and timeout of three agents, none spread
    assert code in (0, 1)


def test_a_seed_without_a_policy_is_named(tmp_path):
    (tmp_path / "seed_0").mkdir()
    shutil.copyfile(POLICY, tmp_path / "seed_0" / "best_policy.npz")
    with pytest.raises(InputError, match="seed_1.*does not exist"):
        load_script(SCRIPT).main(["--run", str(tmp_path), "--seeds", "0", "1", "--episodes", "1", "--workers", "1"])
