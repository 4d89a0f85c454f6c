"""Training sweeps on Ray Tune (terrain_rl.scale.sweep, `terrain-rl sweep`): a tiny 4-trial sweep on a local Ray,
a trial that is `terrain-rl train` weight for weight, and bad sweep files refused before Ray starts.

The trainings are tiny (a few thousand steps of the oracle-map env), so the sweep runs within CI time; what is
tested is the plumbing a real sweep relies on, not what the policies learn.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from terrain_rl.errors import InputError
from terrain_rl.rl.config import load_config
from terrain_rl.scale.sweep import load_sweep, param_space, sweep, trial_config

BASE = {"TerrainRL/RoverGrid-v0": {
    "n_envs": 4, "n_timesteps": 1024, "policy": "MultiInputPolicy",
    "policy_kwargs": "dict(net_arch=dict(pi=[32], vf=[32]), features_extractor_kwargs=dict(features_dim=32))",
    "env_kwargs": {"action_type": "arcs", "sensing": "oracle"},
    "n_steps": 128, "batch_size": 256, "n_epochs": 1, "eval_freq": 512, "eval_episodes": 4, "eval_envs": 2,
    "checkpoint_freq": 100000, "seed": 0}}


def write_sweep(folder: Path, **sweep) -> Path:
    (folder / "base.yaml").write_text(yaml.safe_dump(BASE))
    path = folder / "sweep.yaml"
    path.write_text(yaml.safe_dump({"base": "base.yaml", **sweep}))
    return path


def test_a_sweep_file_is_validated_against_the_training_config(tmp_path):
    good = load_sweep(write_sweep(tmp_path, search={"seed": {"grid": [0, 1]}, "learning_rate": {"loguniform":
                                                                                                 [1e-4, 1e-3]},
                                                  "env_kwargs.scan_distance": 1.5}))
    assert good.search["seed"] == ("grid", [0, 1]) and good.timesteps == 1024
    config = trial_config(good, {"seed": 7, "learning_rate": 2e-4, "env_kwargs.scan_distance": 1.5})
    assert config.own["seed"] == 7 and config.ppo["learning_rate"] == 2e-4
    assert config.env_kwargs() == {"action_type": "arcs", "sensing": "oracle", "scan_distance": 1.5}
    assert set(param_space(good)) == {"seed", "learning_rate", "env_kwargs.scan_distance"}
    bad = [({"search": {"learning_rat": {"choice": [1e-4]}}}, "learning_rat"),
           ({"search": {"seed": {"normal": [0, 1]}}}, "grid, choice"),
           ({"search": {"learning_rate": {"loguniform": [0, 1e-3]}}}, "low > 0"),
           ({"search": {"learning_rate": {"uniform": [1e-3, 1e-4]}}}, "low < high"),
           ({"scheduler": {"type": "pbt"}}, "asha, fifo"),
           ({"trials": 4}, "unknown sweep key"),
           ({"timesteps": 0}, "timesteps")]
    for extra, message in bad:
        with pytest.raises(InputError, match=message):
            load_sweep(write_sweep(tmp_path, **extra))
    (tmp_path / "nobase.yaml").write_text("search: {}\n")
    with pytest.raises(InputError, match="base"):
        load_sweep(tmp_path / "nobase.yaml")


def test_a_trial_is_terrain_rl_train_weight_for_weight(tmp_path):
    from terrain_rl.rl.train import train

    path = write_sweep(tmp_path, timesteps=1024, scheduler={"type": "fifo"},
                       search={"seed": {"grid": [3]}, "learning_rate": 0.001})
    result = sweep(path, tmp_path / "out")
    assert [r["status"] for r in result.rows] == ["done"]
    trial_dir = Path(result.rows[0]["trial_dir"])
    direct = tmp_path / "direct"
    train(trial_config(load_sweep(path), {"seed": 3, "learning_rate": 0.001}), direct, timesteps=1024,
          progress_bar=False)
    with np.load(trial_dir / "final_policy.npz") as a, np.load(direct / "final_policy.npz") as b:
        weights = [k for k in a.files if k != "header"]
        assert weights and sorted(a.files) == sorted(b.files)
        for key in weights:
            np.testing.assert_array_equal(a[key], b[key])
    best = load_config(result.best_config_path)
    assert best.own["seed"] == 3 and best.ppo["learning_rate"] == 0.001


def test_a_four_trial_sweep_on_a_local_ray_from_the_command_line(tmp_path):
    path = write_sweep(tmp_path, timesteps=1024, num_samples=2, seed=5,
                       scheduler={"type": "asha", "grace_evaluations": 1, "reduction_factor": 2},
                       search={"seed": {"grid": [0, 1]}, "learning_rate": {"choice": [3e-4, 1e-3]}})
    done = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "sweep", "--config", str(path), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "trials      4 (4 done, 0 failed)" in done.stdout
    import json

    rows = json.loads((tmp_path / "out" / "results.json").read_text())["rows"]
    assert sorted(r["params"]["seed"] for r in rows) == [0, 0, 1, 1]
    assert all(r["params"]["learning_rate"] in (3e-4, 1e-3) for r in rows)
    assert all(0.0 <= r["success"] <= 1.0 and r["timesteps"] in (512, 1024) for r in rows)
    best = max(rows, key=lambda r: (r["success"], r["timesteps"]))
    config = load_config(tmp_path / "out" / "best_config.yaml")
    assert rows[0]["success"] == best["success"]
    assert config.own["seed"] == rows[0]["params"]["seed"]
    assert (tmp_path / "out" / "results.md").read_text().startswith("| learning_rate | seed |")
    for row in rows:
        assert (Path(row["trial_dir"]) / "evaluations.npz").is_file()
