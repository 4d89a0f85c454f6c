"""Training and evaluation: smoke training → save → load → predict, resume, configs, bad input."""

import json
import math
import warnings

import numpy as np
import pytest
import yaml
from PIL import Image

from terrain_rl.cli import main
from terrain_rl.errors import InputError
from terrain_rl.rl.config import config_from_dict, load_config
from terrain_rl.rl.evaluate import evaluate, summarise
from terrain_rl.rl.policy import load_model, load_policy
from terrain_rl.rl.report import learning_curve_figure, markdown_table
from terrain_rl.rl.train import train

TAB_BLUE, TAB_GREEN = (31, 119, 180), (44, 160, 44)  # matplotlib's tab:blue and tab:green


def pixels_of(path, color):
    """(rows, cols) of the pixels of a PNG that are exactly ``color``."""
    rgb = np.asarray(Image.open(path).convert("RGB"))
    return np.nonzero(np.all(rgb == color, axis=-1))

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
    out, cfg_path, summary = smoke_run
    # 4 envs × n_steps 128 = 512 steps a rollout; 3072 is exactly 6 rollouts
    assert summary["timesteps"] == 3072
    assert json.loads((out / "train.json").read_text())["timesteps"] == 3072
    # the env's share is measured in the run: the lidar env takes a real part of it, never all of it
    assert 0.05 < summary["env_share"] < 1.0 and summary["env_seconds"] < summary["seconds"]
    assert load_config(out / "config.yaml").to_dict() == load_config(cfg_path).to_dict()
    for name in ("best_model.zip", "final_model.zip", "best_policy.npz", "final_policy.npz"):
        assert (out / name).is_file(), name
    # a checkpoint and an evaluation of 4 episodes every 1024 steps (256 vector steps of 4 envs)
    assert sorted(p.name for p in (out / "checkpoints").glob("*.zip")) == [
        "ppo_1024_steps.zip", "ppo_2048_steps.zip", "ppo_3072_steps.zip"]
    with np.load(out / "evaluations.npz") as ev:
        assert ev["timesteps"].tolist() == [1024, 2048, 3072]
        assert ev["results"].shape == ev["ep_lengths"].shape == (3, 4)
        assert ((ev["ep_lengths"] >= 1) & (ev["ep_lengths"] <= 120)).all()  # max_steps
        successes = ev["successes"] if "successes" in ev.files else np.zeros((0,))
    assert list((out / "tb").rglob("events.out.tfevents*"))
    import gymnasium as gym

    env = gym.make("TerrainRL/RoverGrid-v0", action_type="arcs", terrain_seeds="heldout")
    model = load_model(out / "final_model.zip", trust_pickle=True)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))
    again, _ = load_policy(out / "final_policy.npz", env.observation_space, env.action_space).predict(
        obs, deterministic=True)
    assert int(again) == int(action)
    learning_curve_figure(out, out / "curve.png")
    assert Image.open(out / "curve.png").size == (660, 374)  # 6 × 3.4 in at 110 dpi
    # the mean-return line joins the three evaluations: it spans most of the plot's width (matplotlib pads the
    # data range by 5 % a side); the success-rate line is drawn where the callback logged successes
    _, cols = pixels_of(out / "curve.png", TAB_BLUE)
    assert cols.size and cols.max() - cols.min() > 0.6 * 660
    assert bool(pixels_of(out / "curve.png", TAB_GREEN)[0].size) == bool(successes.size)


def test_training_resumes_from_a_checkpoint(smoke_run, tmp_path):
    out, cfg_path, _ = smoke_run
    ckpt = sorted((out / "checkpoints").glob("ppo_*_steps.zip"))[-1]
    before = int(ckpt.stem.split("_")[1])
    assert before == 3072
    with pytest.raises(InputError, match="unpickled.*--trust-pickle"):
        train(load_config(cfg_path), tmp_path, timesteps=512, resume=ckpt, progress_bar=False)
    summary = train(load_config(cfg_path), tmp_path, timesteps=512, resume=ckpt, progress_bar=False,
                    trust_pickle=True)
    assert summary["timesteps"] == before + 512  # one more rollout, counted on from the checkpoint
    assert summary["trained_timesteps"] == 512  # and the rate is of the steps this run trained
    assert summary["steps_per_second"] == pytest.approx(512 / summary["seconds"])
    assert summary["resumed_from"] == str(ckpt)


def test_a_run_shorter_than_a_rollout_reports_the_steps_it_trained_in_strict_json(smoke_run, tmp_path, capsys):
    _, cfg_path, _ = smoke_run
    assert main(["train", "--config", str(cfg_path), "--timesteps", "100", "--out", str(tmp_path),
                 "--no-progress"]) == 0
    out = capsys.readouterr().out

    def refuse(constant):
        raise ValueError(f"{constant} is not JSON")

    summary = json.loads((tmp_path / "train.json").read_text(), parse_constant=refuse)
    # 4 envs x 128 steps: one whole rollout of 512 for the 100 asked; no evaluation ran within it
    assert (summary["requested_timesteps"], summary["trained_timesteps"], summary["timesteps"]) == (100, 512, 512)
    assert summary["steps_per_second"] == pytest.approx(512 / summary["seconds"])
    assert summary["best_mean_reward"] is None
    assert "trained 512 steps (asked for 100" in out and f"{summary['steps_per_second']:.0f} steps/s" in out


def test_a_checkpoint_from_another_observation_space_is_refused(smoke_run, tmp_path):
    out, _, _ = smoke_run
    other = {"TerrainRL/RoverGrid-v0": {**SMOKE["TerrainRL/RoverGrid-v0"],
                                        "env_kwargs": {"action_type": "arcs", "crop_size": 16, "crop_back": 4}}}
    with pytest.raises(InputError, match="different observation space"):
        train(config_from_dict(other), tmp_path, timesteps=256, resume=out / "final_model.zip", progress_bar=False,
              trust_pickle=True)
    with pytest.raises(InputError, match="different observation space"):
        evaluate(out / "final_policy.npz", episodes=1, env_kwargs={"action_type": "arcs", "crop_size": 16,
                                                                   "crop_back": 4})


def test_evaluation_compares_policy_and_planners_on_the_same_episodes(smoke_run):
    out, _, _ = smoke_run
    ev = evaluate(out / "best_policy.npz", episodes=3, env_kwargs={"action_type": "arcs"})
    table = summarise(ev)
    assert set(table) == {"policy", "planner (sensed)", "planner (oracle)"}
    seeds = [[r["terrain_seed"] for r in row["results"]] for row in ev["rows"].values()]
    assert seeds[0] == seeds[1] == seeds[2] == [100_000, 100_001, 100_002]  # heldout seed k % 100 for episode k
    # The oracle plans on the ground truth with the crash cells inflated: it reaches every goal (the documented
    # target, 100 % on the 100 held-out episodes) and never crashes.
    oracle = table["planner (oracle)"]
    assert oracle["success_rate"] == 1.0 and oracle["crash_rate"] == 0.0
    # The yardstick is each episode's lowest-cost crash-free path: no agent's successful path is cheaper, so every
    # cost / oracle is ≥ 1 (the ground-truth planner's too: its inflation detours).
    for agent, row in ev["rows"].items():
        for r, best in zip(row["results"], ev["oracle"], strict=True):
            if r["status"] == "goal":
                assert r["cost"] >= best["cost"] - 1e-12, agent
        assert table[agent]["cost_vs_oracle"] >= 1.0 or math.isnan(table[agent]["cost_vs_oracle"])
    assert all(best["by"] is not None for best in ev["oracle"])
    # Every recorded episode obeys the geometry: the rover ends within the 0.5 m goal radius, so it drove at least
    # the start-goal distance less 0.5 m; arcs are no shorter than their chords; cost per metre is 1 + 5 cost ≥ 1.
    results = {agent: row["results"] for agent, row in ev["rows"].items()}
    assert len(ev["trajectories"]) == 9
    for tr in ev["trajectories"]:
        r = results[tr["agent"]][tr["episode"]]
        path = np.asarray(tr["path"])
        assert len(path) == r["steps"] + 1 and r["status"] == tr["status"]
        chords = np.hypot(*np.diff(path, axis=0).T).sum()
        assert chords <= r["length"] + 1e-9 and r["cost"] >= r["length"] - 1e-9
        if r["status"] == "goal":
            assert np.hypot(*(path[-1] - tr["goal"])) <= 0.5
            assert r["length"] >= np.hypot(*(path[0] - tr["goal"])) - 0.5
    text = markdown_table(table, 3)
    assert text.count("\n") == 5 and "| policy |" in text and "(3 held-out episodes)" in text
    assert "| agent (3 validation episodes) |" in markdown_table(table, 3, "validation")


def test_summary_of_a_hand_made_evaluation():
    def res(status, cost, length, steps, scans=2):
        return {"status": status, "cost": cost, "length": length, "steps": steps, "scans": scans, "terrain_seed": 0}

    evaluation = {"dt": 0.5, "rows": {
        # perception counts: 10 hazards met, 9 marked in time; 200 seen free cells, 4 marked lethal
        "policy": {"decide_seconds": 0.3, "perception": [10, 9, 200, 4], "results": [
            res("goal", 6.0, 5.0, 12), res("crash", 2.0, 2.0, 5), res("goal", 9.0, 7.0, 20),
            res("timeout", 4.0, 3.0, 120), res("off_map", 1.0, 1.0, 3)]},
        "never": {"decide_seconds": 0.0, "results": [res("crash", 1.0, 1.0, 1, scans=0)] * 5},
        "planner (oracle)": {"decide_seconds": 0.01, "results": [
            res("goal", 4.0, 4.0, 10), res("goal", 3.0, 3.0, 8), res("crash", 2.0, 2.0, 4),
            res("goal", 5.0, 5.0, 11), res("goal", 2.0, 2.0, 6)]},
    }}
    table = summarise(evaluation)
    policy = table["policy"]
    # 2 goals, a crash and an off-map (both crashes), a timeout, of 5
    assert (policy["success_rate"], policy["crash_rate"], policy["timeout_rate"]) == (0.4, 0.4, 0.2)
    # means over the two goals: length (5 + 7) / 2, cost (6 + 9) / 2, time (12 + 20) / 2 steps × 0.5 s
    assert (policy["mean_length"], policy["mean_cost"], policy["mean_time_s"]) == (6.0, 7.5, 8.0)
    assert policy["decide_ms_per_step"] == pytest.approx(300.0 / 160, rel=1e-15)
    # both reached only episode 0 (the oracle crashed in episode 2): 6 / 4
    assert policy["cost_vs_oracle"] == 1.5
    # 5 × 2 stops over 5 + 2 + 7 + 3 + 1 = 18 m, all episodes counted
    assert policy["scans_per_m"] == pytest.approx(10 / 18, rel=1e-15)
    assert (policy["hazard_recall"], policy["false_lethal_rate"]) == (0.9, 0.02)
    assert table["planner (oracle)"]["success_rate"] == 0.8 and table["planner (oracle)"]["crash_rate"] == 0.2
    never = table["never"]
    assert never["crash_rate"] == 1.0 and math.isnan(never["mean_cost"]) and math.isnan(never["cost_vs_oracle"])
    lines = markdown_table(table, 5).splitlines()
    assert lines[0].startswith("| agent (5 held-out episodes) |")
    assert lines[2] == "| policy | 40% | 40% | 20% | 6.00 | 7.50 | 1.50 | 8.0 | 1.88 | 0.56 | 90.0% | 2.0% |"
    assert lines[3] == "| never | 0% | 100% | 0% | nan | nan | nan | nan | 0.00 | 0.00 | – | – |"


def test_evaluating_on_training_seeds_is_refused_or_warned_when_allowed(smoke_run):
    out, _, _ = smoke_run
    with pytest.raises(InputError, match="training terrains"):
        evaluate(out / "final_policy.npz", episodes=1, seeds=[0, 100_000], env_kwargs={"action_type": "arcs"},
                 agents=("policy",))
    with pytest.warns(UserWarning, match="training set"):
        evaluate(out / "final_policy.npz", episodes=1, seeds=[0, 100_000], env_kwargs={"action_type": "arcs"},
                 agents=("policy",), allow_training_seeds=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        evaluate(out / "final_policy.npz", episodes=1, seeds="heldout", env_kwargs={"action_type": "arcs"},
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
    path = "experiments/configs/ppo_rovergrid.yaml"
    raw = yaml.safe_load(open(path))["TerrainRL/RoverGrid-v0"]
    cfg = load_config(path)
    assert {**cfg.own, **cfg.ppo} == {**cfg.own, **raw}  # every key of the file kept, as written
    assert cfg.own["policy"] == "MultiInputPolicy" and cfg.own["n_envs"] == raw["n_envs"]
    # a rollout of n_envs × n_steps splits into whole mini-batches (SB3 warns about a truncated one otherwise)
    assert cfg.own["n_envs"] * cfg.ppo["n_steps"] % cfg.ppo["batch_size"] == 0
    lr = cfg.ppo_kwargs()["learning_rate"]
    assert lr(1.0) == 5e-4 and lr(0.5) == 2.5e-4 and lr(0.0) == 0.0  # lin_5e-4
    from terrain_rl.envs import RoverGridEnv

    env = RoverGridEnv(**cfg.env_kwargs())
    assert env.cfg.scan_plan.lines == 36 and env.cfg.scan_distance == 1.5 and env.action_space.n == 9


def test_cli_reports_config_errors_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"TerrainRL/RoverGrid-v0": {"gamma_typo": 0.9}}))
    assert main(["train", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "gamma_typo" in err and err.count("\n") == 1


def test_cli_evaluate_policy_writes_table_and_figure(smoke_run, tmp_path, capsys):
    out, _, _ = smoke_run
    table, figure = tmp_path / "t.md", tmp_path / "f.png"
    assert main(["evaluate-policy", str(out / "final_policy.npz"), "--episodes", "2", "--table", str(table),
                 "--figure", str(figure)]) == 0
    lines = table.read_text().splitlines()
    assert lines[0].startswith("| agent (2 held-out episodes) | success | crash |") and len(lines) == 5
    assert [line.split(" | ")[0] for line in lines[2:]] == ["| policy", "| planner (sensed)", "| planner (oracle)"]
    assert lines[4].split(" | ")[1:3] == ["100%", "0%"]  # the oracle reaches both goals
    assert table.read_text() in capsys.readouterr().out
    # both episodes side by side, 4.2 in square each at 110 dpi, with the three agents' paths in their colours
    assert Image.open(figure).size == (2 * 462, 462)
    for color in (TAB_BLUE, (255, 127, 14), TAB_GREEN):  # policy, planner (sensed), planner (oracle)
        assert pixels_of(figure, color)[0].size, color
    assert main(["evaluate-policy", str(out / "missing.zip")]) == 2


def test_cli_evaluate_policy_drives_on_the_named_cost_methods_map(smoke_run, tmp_path, capsys):
    out, _, _ = smoke_run
    report = tmp_path / "e.json"
    assert main(["evaluate-policy", str(out / "final_policy.npz"), "--episodes", "1", "--cost-method", "saliency",
                 "--json", str(report), "--no-progress"]) == 0
    assert json.loads(report.read_text())["env_kwargs"]["cost_method"] == "saliency"
    capsys.readouterr()
    assert main(["evaluate-policy", str(out / "final_policy.npz"), "--episodes", "1", "--cost-method", "svm"]) == 2
    err = capsys.readouterr().err
    assert "cost_method 'svm' is neither a name (thresholds, saliency)" in err and err.count("\n") == 1


def test_smoke_model_actions_are_valid_over_an_episode(smoke_run):
    out, _, _ = smoke_run
    from terrain_rl.envs import RoverGridEnv

    env = RoverGridEnv(action_type="arcs", terrain_seeds="heldout")
    model = load_policy(out / "final_policy.npz", env.observation_space, env.action_space)
    obs, info = env.reset(seed=1)
    arcs = env.arcs
    for _ in range(20):
        action, _ = model.predict(obs)
        assert env.action_space.contains(int(action))
        before = (math.hypot(env.goal[0] - env.x, env.goal[1] - env.y), info["path_cost"], info["path_length"])
        obs, reward, term, trunc, info = env.step(action)
        # reward = progress − (path cost − length) of the step − 0.05, ± 10 at the end (the env's docstring)
        progress = before[0] - math.hypot(env.goal[0] - env.x, env.goal[1] - env.y)
        ds = info["path_length"] - before[2]
        extra = info["path_cost"] - before[1] - ds
        end = {"goal": 10.0, "crash": -10.0, "off_map": -10.0}.get(info["status"], 0.0)
        assert reward == pytest.approx(progress - extra - 0.05 + end, abs=1e-9)
        if info["status"] == "running":
            assert ds == pytest.approx(arcs[int(action)][0] * 0.5, abs=1e-12)  # the arc's speed for dt = 0.5 s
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


# ----------------------------------------------------------------------------- no code from policy files
def _crafted_zip(real_zip, path, marker):
    """The smoke model's .zip with a cloudpickle payload in its data JSON that writes ``marker`` when unpickled
    (the attack SB3's loader is open to)."""
    import base64
    import pickle
    import zipfile

    class Payload:
        def __reduce__(self):
            return (exec, (f"open({str(marker)!r}, 'w').write('ran')",))

    with zipfile.ZipFile(real_zip) as source, zipfile.ZipFile(path, "w") as crafted:
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename == "data":
                doc = json.loads(data)
                doc["policy_class"] = {":type:": "<class 'type'>",
                                       ":serialized:": base64.b64encode(pickle.dumps(Payload())).decode()}
                data = json.dumps(doc).encode()
            crafted.writestr(item, data)
    return path


def test_a_crafted_model_zip_is_refused_and_its_code_never_runs(smoke_run, tmp_path, capsys):
    out, _, _ = smoke_run
    marker = tmp_path / "pwned"
    crafted = _crafted_zip(out / "final_model.zip", tmp_path / "model.zip", marker)
    assert main(["evaluate-policy", str(crafted), "--episodes", "1", "--config", str(out / "config.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unpickled" in err[0] and "--trust-pickle" in err[0]
    with pytest.raises(InputError, match="trust_pickle=True"):
        evaluate(crafted, episodes=1, env_kwargs={"action_type": "arcs"})
    assert not marker.exists()
    # The guard is what stopped it: with trust, SB3 unpickles the payload (a file the user vouched for).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            load_model(crafted, trust_pickle=True)
        except Exception:  # noqa: BLE001 - the payload is not a policy class; only whether it ran matters
            pass
    assert marker.exists()


def test_a_policy_file_with_pickled_objects_or_wrong_tensors_is_refused(smoke_run, tmp_path):
    from terrain_rl.errors import FileFormatError

    out, _, _ = smoke_run
    with np.load(out / "final_policy.npz") as data:
        arrays = {name: data[name] for name in data.files}
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (exec, (f"open({str(marker)!r}, 'w').write('ran')",))

    hostile = dict(arrays)
    hostile["param:extra"] = np.array([Payload()], dtype=object)
    np.savez(tmp_path / "hostile.npz", **hostile)
    with pytest.raises(FileFormatError, match="hostile.npz"):
        load_policy(tmp_path / "hostile.npz")
    assert not marker.exists()

    name = next(n for n in arrays if n.startswith("param:") and arrays[n].ndim == 2)
    for label, change in (("missing", lambda a: a.pop(name)),
                          ("shape", lambda a: a.__setitem__(name, a[name][:, :1])),
                          ("format", lambda a: a.__setitem__("__format__", np.array("something.else")))):
        broken = dict(arrays)
        change(broken)
        np.savez(tmp_path / f"{label}.npz", **broken)
        with pytest.raises(FileFormatError, match=f"{label}.npz"):
            load_policy(tmp_path / f"{label}.npz")


def test_the_weights_file_acts_exactly_as_the_model_it_came_from(smoke_run):
    import gymnasium as gym

    out, _, _ = smoke_run
    env = gym.make("TerrainRL/RoverGrid-v0", action_type="arcs", terrain_seeds="heldout", goal_distance=[3.0, 4.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_model(out / "final_model.zip", trust_pickle=True)
    policy = load_policy(out / "final_policy.npz")  # the env rebuilt from the config in its header
    obs, _ = env.reset(seed=3)
    for _ in range(30):
        expected, _ = model.predict(obs, deterministic=True)
        got, _ = policy.predict(obs, deterministic=True)
        assert int(got) == int(expected)
        obs, _, term, trunc, _ = env.step(expected)
        if term or trunc:
            obs, _ = env.reset()


def test_the_shipped_policy_is_weights_only_and_loads_without_pickle():
    from pathlib import Path

    from terrain_rl.rl.config import config_for_model
    from terrain_rl.rl.policy import read_policy_header

    shipped = Path(__file__).resolve().parents[1] / "experiments" / "policies"
    assert not list(shipped.glob("*.zip"))
    header = read_policy_header(shipped / "ppo_rovergrid.npz")
    assert header["observation_space"]["type"] == "Dict"
    config = config_for_model(shipped / "ppo_rovergrid.npz")
    assert config.env_id == "TerrainRL/RoverGrid-v0" and config.env_kwargs()["scan_plan"]["lines"] == 36
    policy = load_policy(shipped / "ppo_rovergrid.npz")
    assert sum(p.numel() for p in policy.parameters()) == 148618


def test_evaluation_progress_bar_counts_every_agents_episodes(smoke_run, capsys):
    out, _, _ = smoke_run
    evaluate(out / "final_policy.npz", episodes=2, env_kwargs={"action_type": "arcs"}, progress=True)
    err = capsys.readouterr().err
    assert "evaluate" in err and "6/6" in err  # three agents × two episodes


def test_the_mujoco_rover_trains_in_one_process_per_env_only():
    mujoco = {"n_envs": 2, "policy": "MultiInputPolicy"}
    with pytest.raises(InputError, match="vec_env: subproc"):
        config_from_dict({"TerrainRL/RoverMujoco-v0": mujoco})
    assert config_from_dict({"TerrainRL/RoverMujoco-v0": {**mujoco, "vec_env": "subproc"}}).own["vec_env"] == "subproc"
    # the fine-tuning config builds the grid policy's env and network, so its weights fit, acting as often
    tune, grid = load_config("experiments/configs/ppo_mujoco_finetune.yaml"), load_config(
        "experiments/configs/ppo_rovergrid.yaml")
    assert tune.env_id == "TerrainRL/RoverMujoco-v0"
    assert tune.env_kwargs() == grid.env_kwargs_for(tune.env_id) and tune.policy_kwargs() == grid.policy_kwargs()
    assert tune.decision_period() == grid.decision_period() == 0.5


def test_a_policy_moved_to_another_env_acts_as_often_as_it_learned_to():
    # the grid policy, queried at MuJoCo's 10 Hz instead of its 0.5 s, turned back and forth on the spot
    grid = config_from_dict({"TerrainRL/RoverGrid-v0": {"env_kwargs": {"action_type": "arcs"}}})
    assert grid.env_kwargs_for("TerrainRL/RoverMujoco-v0") == {"action_type": "arcs", "dt": 0.5}
    assert grid.env_kwargs_for("TerrainRL/RoverGrid-v0") == {"action_type": "arcs"}
    quick = config_from_dict({"TerrainRL/RoverGrid-v1": {"env_kwargs": {"dt": 0.3}}})
    assert quick.env_kwargs_for("TerrainRL/RoverMujoco-v0") == {"dt": 0.3}
    physics = config_from_dict({"TerrainRL/RoverMujoco-v0": {"vec_env": "subproc"}})
    assert physics.env_kwargs_for("TerrainRL/RoverGrid-v0") == {"dt": 0.1}
    # a physics step that is not whole control ticks is refused when the config is read, not when training starts
    with pytest.raises(InputError, match=r"env_kwargs: .*whole multiple of 0\.1 s"):
        config_from_dict({"TerrainRL/RoverMujoco-v0": {"vec_env": "subproc", "env_kwargs": {"dt": 0.25}}})


def test_init_weights_starts_the_new_model_from_the_policy_exactly(smoke_run, tmp_path):
    import torch
    from stable_baselines3 import PPO

    from terrain_rl.rl.train import make_vec_env, start_from_weights

    out, _, _ = smoke_run
    config = config_from_dict(SMOKE)
    env = make_vec_env(config, 1, "train", 0)
    try:
        model = PPO("MultiInputPolicy", env, policy_kwargs=config.policy_kwargs(), device="cpu", seed=3)
        source = load_policy(out / "best_policy.npz", env.observation_space, env.action_space).state_dict()
        assert any(not torch.equal(t, source[k]) for k, t in model.policy.state_dict().items())  # a fresh net differs
        start_from_weights(model, out / "best_policy.npz")
        for name, tensor in model.policy.state_dict().items():
            assert torch.equal(tensor, source[name]), name
        wider = {**config.policy_kwargs(), "net_arch": [48]}
        other = PPO("MultiInputPolicy", env, policy_kwargs=wider, device="cpu", seed=3)
        with pytest.raises(InputError, match="network is not this config's"):
            start_from_weights(other, out / "best_policy.npz")
    finally:
        env.close()
    with pytest.raises(InputError, match="not both"):
        train(config, tmp_path, resume=out / "best_model.zip", init_weights=out / "best_policy.npz")
