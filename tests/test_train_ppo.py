"""Training and evaluation: smoke training → save → load → predict, resume, configs, bad input."""

import warnings

import numpy as np
import pytest
import yaml

from terrain_rl.cli import main
from terrain_rl.errors import InputError
from terrain_rl.train import (
    config_from_dict,
    evaluate,
    learning_curve_figure,
    load_config,
    load_model,
    markdown_table,
    summarise,
    train,
)

SMOKE = {"TerrainRL/RoverGrid-v0": {
    "n_envs": 4, "n_timesteps": 3072, "policy": "MultiInputPolicy",
    "policy_kwargs": "dict(net_arch=[32], features_extractor_kwargs=dict(features_dim=32))",
    "env_kwargs": {"action_type": "arcs", "sensing": "lidar", "goal_distance": [3.0, 4.0]},
    "n_steps": 128, "batch_size": 128, "n_epochs": 1, "eval_freq": 1024, "eval_episodes": 4, "eval_envs": 2,
    "checkpoint_freq": 1024,
}}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cfg_path = out / "smoke.yaml"
    cfg_path.write_text(yaml.safe_dump(SMOKE))
    summary = train(load_config(cfg_path), out, timesteps=3072, progress_bar=False)
    return out, cfg_path, summary


def test_smoke_training_saves_loads_and_predicts(smoke_run):
    out, _, summary = smoke_run
    assert summary["timesteps"] >= 3072
    for name in ("best_model.zip", "final_model.zip", "evaluations.npz", "config.yaml", "train.json"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("ppo_*_steps.zip"))
    assert list((out / "tb").rglob("events.out.tfevents*"))
    import gymnasium as gym

    env = gym.make("TerrainRL/RoverGrid-v0", action_type="arcs", terrain_seeds="heldout")
    model = load_model(out / "final_model.zip")
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))
    again, _ = load_model(out / "final_model.zip").predict(obs, deterministic=True)
    assert int(again) == int(action)
    learning_curve_figure(out, out / "curve.png")
    assert (out / "curve.png").stat().st_size > 1000


def test_training_resumes_from_a_checkpoint(smoke_run, tmp_path):
    out, cfg_path, _ = smoke_run
    ckpt = sorted((out / "checkpoints").glob("ppo_*_steps.zip"))[-1]
    before = int(ckpt.stem.split("_")[1])
    summary = train(load_config(cfg_path), tmp_path, timesteps=512, resume=ckpt, progress_bar=False)
    assert summary["timesteps"] >= before + 512


def test_a_checkpoint_from_another_observation_space_is_refused(smoke_run, tmp_path):
    out, _, _ = smoke_run
    other = {"TerrainRL/RoverGrid-v0": {**SMOKE["TerrainRL/RoverGrid-v0"],
                                        "env_kwargs": {"action_type": "arcs", "crop_size": 16, "crop_back": 4}}}
    with pytest.raises(InputError, match="different observation space"):
        train(config_from_dict(other), tmp_path, timesteps=256, resume=out / "final_model.zip", progress_bar=False)
    with pytest.raises(InputError, match="different observation space"):
        evaluate(out / "final_model.zip", episodes=1, env_kwargs={"action_type": "arcs", "crop_size": 16,
                                                                  "crop_back": 4})


def test_evaluation_compares_policy_and_planners_on_the_same_episodes(smoke_run):
    out, _, _ = smoke_run
    ev = evaluate(out / "best_model.zip", episodes=3, env_kwargs={"action_type": "arcs"})
    table = summarise(ev)
    assert set(table) == {"policy", "planner (sensed)", "planner (oracle)"}
    seeds = [[r["terrain_seed"] for r in row["results"]] for row in ev["rows"].values()]
    assert seeds[0] == seeds[1] == seeds[2]
    oracle = table["planner (oracle)"]
    assert oracle["success_rate"] > 0 and oracle["cost_vs_oracle"] == pytest.approx(1.0)
    text = markdown_table(table, 3)
    assert text.count("\n") == 5 and "| policy |" in text


def test_evaluating_on_training_seeds_warns(smoke_run):
    out, _, _ = smoke_run
    with pytest.warns(UserWarning, match="training set"):
        evaluate(out / "final_model.zip", episodes=1, seeds=[0, 100_000], env_kwargs={"action_type": "arcs"},
                 agents=("policy",))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        evaluate(out / "final_model.zip", episodes=1, seeds="heldout", env_kwargs={"action_type": "arcs"},
                 agents=("policy",))


@pytest.mark.parametrize("params, message", [
    ({"n_envs": 2, "learning_rat": 1e-3}, "unknown config key.*learning_rat.*learning_rate"),
    ({"policy": "CnnPolicy"}, "MultiInputPolicy"),
    ({"vec_env": "dummy"}, "vec_env"),
    ({"policy_kwargs": "dict(net_arch=__import__('os'))"}, "policy_kwargs"),
    ({"n_envs": 0}, "n_envs"),
])
def test_bad_config_keys_are_clear_errors(params, message):
    with pytest.raises(InputError, match=message):
        config_from_dict({"TerrainRL/RoverGrid-v0": params})


def test_unknown_env_id_in_a_config_is_a_clear_error():
    with pytest.raises(InputError, match="unknown env id"):
        config_from_dict({"TerrainRL/RoverGrid-v7": {}})


def test_policy_kwargs_are_fresh_for_every_model():
    cfg = config_from_dict(SMOKE)
    a, b = cfg.policy_kwargs(), cfg.policy_kwargs()
    assert a == b and a is not b and a["net_arch"] is not b["net_arch"]


def test_the_shipped_config_is_valid():
    cfg = load_config("experiments/configs/ppo_rovergrid.yaml")
    assert cfg.own["policy"] == "MultiInputPolicy" and cfg.ppo["n_steps"] > 0


def test_cli_reports_config_errors_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"TerrainRL/RoverGrid-v0": {"gamma_typo": 0.9}}))
    assert main(["train", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "gamma_typo" in err and err.count("\n") == 1


def test_cli_evaluate_policy_writes_table_and_figure(smoke_run, tmp_path, capsys):
    out, _, _ = smoke_run
    table, figure = tmp_path / "t.md", tmp_path / "f.png"
    assert main(["evaluate-policy", str(out / "final_model.zip"), "--episodes", "2", "--table", str(table),
                 "--figure", str(figure)]) == 0
    assert "planner (oracle)" in table.read_text() and figure.stat().st_size > 1000
    assert main(["evaluate-policy", str(out / "missing.zip")]) == 2


def test_smoke_model_actions_are_valid_over_an_episode(smoke_run):
    out, _, _ = smoke_run
    from terrain_rl.envs import RoverGridEnv

    env = RoverGridEnv(action_type="arcs", terrain_seeds="heldout")
    model = load_model(out / "final_model.zip")
    obs, _ = env.reset(seed=1)
    for _ in range(20):
        action, _ = model.predict(obs)
        obs, reward, term, trunc, _ = env.step(action)
        assert np.isfinite(reward)
        if term or trunc:
            break


def test_zoo_linear_schedules_and_scan_plan_mappings_are_read():
    cfg = config_from_dict({"TerrainRL/RoverGrid-v0": {
        "learning_rate": "lin_1e-3", "env_kwargs": {"scan_plan": {"lines": 12, "tilt_start_deg": -50.0}}}})
    lr = cfg.ppo_kwargs()["learning_rate"]
    assert lr(1.0) == pytest.approx(1e-3) and lr(0.25) == pytest.approx(2.5e-4)
    from terrain_rl.envs import RoverGridEnv

    env = RoverGridEnv(**cfg.env_kwargs())
    assert env.cfg.scan_plan.lines == 12
    with pytest.raises(InputError, match="lin_"):
        config_from_dict({"TerrainRL/RoverGrid-v0": {"learning_rate": "cos_1e-3"}})
    with pytest.raises(InputError, match="ScanPlan fields"):
        RoverGridEnv(scan_plan={"lines": 12, "tilt_deg": 3})
