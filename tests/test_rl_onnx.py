"""Policies exported to ONNX (`terrain-rl export-policy`, terrain_rl.rl.OnnxPolicy): the same actions as the torch
policy on 10,000 observations, scores to 1e-5, run without torch, and files that are not such policies refused.

The torch reference is the policy rebuilt from its weights file by SB3 (`load_policy`), its action head's output
computed by SB3's own modules; the ONNX side is onnxruntime on the exported graph.
"""

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import terrain_rl.envs  # noqa: F401
from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.rl import OnnxPolicy
from terrain_rl.rl.onnx_policy import export_onnx
from terrain_rl.rl.policy import load_policy, read_policy_config, save_policy

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "experiments" / "policies" / "ppo_rovergrid.npz"


def torch_scores(policy, batch) -> np.ndarray:
    with torch.no_grad():
        obs, _ = policy.obs_to_tensor(batch)
        features = policy.extract_features(obs, policy.pi_features_extractor)
        return policy.action_net(policy.mlp_extractor.forward_actor(features)).numpy()


def observations(space, env, n_random=9500, n_recorded=500, seed=0) -> dict:
    """10,000 observations: random ones over the whole space, and ones the env gives on a random drive."""
    rng = np.random.default_rng(seed)
    batch = {key: (rng.integers(0, 256, (n_random,) + box.shape, dtype=np.uint8) if key == "map" else
                   rng.uniform(-1, 1, (n_random,) + box.shape).astype(np.float32)) for key, box in space.items()}
    recorded = []
    obs, _ = env.reset(seed=seed)
    for k in range(n_recorded):
        recorded.append(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset(seed=seed + k + 1)
    for key in batch:
        batch[key] = np.concatenate([batch[key], np.stack([o[key] for o in recorded])])
    return batch


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    path = export_onnx(SHIPPED, tmp_path_factory.mktemp("onnx") / "policy.onnx")
    return path, load_policy(SHIPPED)


def test_the_shipped_policy_acts_the_same_on_10000_observations(shipped):
    path, policy = shipped
    env = gym.make("TerrainRL/RoverGrid-v0", **read_policy_config(SHIPPED).env_kwargs()).unwrapped
    env.action_space.seed(0)
    batch = observations(policy.observation_space, env)
    onnx_policy = OnnxPolicy(path, env.observation_space, env.action_space)
    actions, scores, _ = onnx_policy.run(batch)
    assert len(actions) == 10_000
    np.testing.assert_allclose(scores, torch_scores(policy, batch), rtol=0, atol=1e-5)
    torch_actions, _ = policy.predict(batch, deterministic=True)
    np.testing.assert_array_equal(actions, torch_actions)
    one = {k: v[9999] for k, v in batch.items()}
    action, state = onnx_policy.predict(one)
    assert state is None and int(action) == int(torch_actions[9999]) and np.ndim(action) == 0


def test_a_continuous_policy_is_clipped_to_its_box(tmp_path):
    from stable_baselines3 import PPO

    from terrain_rl.rl.config import config_from_dict
    from terrain_rl.rl.policy import SmallCNN

    config = config_from_dict({"TerrainRL/RoverGrid-v0": {
        "n_envs": 1, "policy_kwargs": "dict(net_arch=dict(pi=[16], vf=[16]), features_extractor_kwargs="
                                      "dict(features_dim=16))",
        "env_kwargs": {"action_type": "continuous", "sensing": "oracle"}}})
    env = gym.make("TerrainRL/RoverGrid-v0", **config.env_kwargs())
    model = PPO("MultiInputPolicy", env, seed=3, device="cpu",
                policy_kwargs={**config.policy_kwargs(), "features_extractor_class": SmallCNN})
    with torch.no_grad():  # a mean that leaves the box, so that the clip is exercised
        model.policy.action_net.bias.fill_(2.5)
    save_policy(model, tmp_path / "p.npz", config)
    path = export_onnx(tmp_path / "p.npz", tmp_path / "p.onnx")
    policy = load_policy(tmp_path / "p.npz")
    batch = observations(policy.observation_space, env.unwrapped, n_random=300, n_recorded=20)
    actions, scores, _ = OnnxPolicy(path).run(batch)
    np.testing.assert_allclose(scores, torch_scores(policy, batch), rtol=0, atol=1e-5)
    np.testing.assert_allclose(actions, policy.predict(batch, deterministic=True)[0], rtol=0, atol=1e-5)
    assert actions.max() == 1.0 and scores.max() > 1.0


def test_a_route_guided_policy_takes_its_route_as_an_input(tmp_path):
    from stable_baselines3 import PPO

    from terrain_rl.rl.config import config_from_dict
    from terrain_rl.rl.policy import SmallCNN

    config = config_from_dict({"TerrainRL/RoverGrid-v1": {
        "n_envs": 1, "policy_kwargs": "dict(net_arch=dict(pi=[16], vf=[16]), features_extractor_kwargs="
                                      "dict(features_dim=16))",
        "env_kwargs": {"action_type": "arcs", "guidance": "route", "terrain_seeds": [0, 1]}}})
    env = gym.make("TerrainRL/RoverGrid-v1", **config.env_kwargs())
    model = PPO("MultiInputPolicy", env, seed=3, device="cpu",
                policy_kwargs={**config.policy_kwargs(), "features_extractor_class": SmallCNN})
    save_policy(model, tmp_path / "p.npz", config)
    path = export_onnx(tmp_path / "p.npz", tmp_path / "p.onnx")
    policy = load_policy(tmp_path / "p.npz")
    env.action_space.seed(0)
    batch = observations(policy.observation_space, env.unwrapped, n_random=300, n_recorded=20)
    onnx_policy = OnnxPolicy(path, env.observation_space, env.action_space)
    assert onnx_policy.inputs == ("map", "goal", "speed", "route")
    actions, scores, _ = onnx_policy.run(batch)
    np.testing.assert_allclose(scores, torch_scores(policy, batch), rtol=0, atol=1e-5)
    np.testing.assert_array_equal(actions, policy.predict(batch, deterministic=True)[0])
    turned = {**batch, "route": -batch["route"]}  # the same scenes with the route elsewhere: other scores
    assert np.abs(onnx_policy.run(turned)[1] - scores).max() > 1e-3
    with pytest.raises(InputError, match="dict of map, goal, speed, route"):
        onnx_policy.run({k: v for k, v in batch.items() if k != "route"})
    with pytest.raises(InputError, match="different observation space"):
        OnnxPolicy(path, gym.make("TerrainRL/RoverGrid-v1").observation_space)


def test_onnx_policy_runs_without_torch(shipped):
    path, _ = shipped
    code = ("import sys; sys.modules['torch'] = None\n"  # any import of torch now fails
            "import numpy as np\n"
            "from terrain_rl.rl.onnx_policy import OnnxPolicy\n"
            f"p = OnnxPolicy({str(path)!r})\n"
            "obs = {'map': np.zeros((3, 32, 32), np.uint8), 'goal': np.array([1, 0, 0.5], np.float32),"
            " 'speed': np.zeros(2, np.float32)}\n"
            "a, _ = p.predict(obs)\n"
            "assert 'torch' not in [m for m in sys.modules if sys.modules[m] is not None]\n"
            "print(int(a))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert 0 <= int(done.stdout.strip()) < 9


def test_files_that_are_not_exported_policies_are_refused(shipped, tmp_path):
    import onnx
    from onnx import TensorProto, helper

    path, policy = shipped
    (tmp_path / "fake.onnx").write_bytes(b"import os; os.system('echo hacked')\n")
    with pytest.raises(FileFormatError, match="not a readable ONNX model"):
        OnnxPolicy(tmp_path / "fake.onnx")
    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "g",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    # stamped with a released opset: onnx's own default can run ahead of what onnxruntime loads
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(tmp_path / "other.onnx"))
    with pytest.raises(FileFormatError, match="not a terrain_rl policy"):
        OnnxPolicy(tmp_path / "other.onnx")
    other_env = gym.make("TerrainRL/RoverGrid-v0", action_type="continuous", sensing="oracle")
    with pytest.raises(InputError, match="different action space"):
        OnnxPolicy(path, policy.observation_space, other_env.action_space)
    with pytest.raises(InputError, match="deterministically"):
        OnnxPolicy(path).predict({"map": np.zeros((3, 32, 32), np.uint8), "goal": np.zeros(3, np.float32),
                                  "speed": np.zeros(2, np.float32)}, deterministic=False)
    with pytest.raises(InputError, match=r"\.onnx"):
        export_onnx(SHIPPED, tmp_path / "policy.pt")


def test_evaluate_policy_takes_the_onnx_file_and_gives_the_npz_results(shipped, tmp_path):
    from terrain_rl.rl.evaluate import evaluate

    path, _ = shipped
    kwargs = dict(episodes=3, env_kwargs=read_policy_config(SHIPPED).env_kwargs(), agents=("policy",))
    from_npz = evaluate(SHIPPED, **kwargs)["rows"]["policy"]["results"]
    from_onnx = evaluate(path, **kwargs)["rows"]["policy"]["results"]
    assert from_onnx == from_npz
    done = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "export-policy", str(SHIPPED), "-o",
                           str(tmp_path / "cli.onnx")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "Discrete actions from map, goal, speed" in done.stdout
