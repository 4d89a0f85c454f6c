"""The batched grid env over worker processes: the same rollouts as its workers' envs run here, and a worker
that dies, hangs or is given bad input stops the env with an error that names it, never a hang."""

import os
import signal

import numpy as np
import pytest

from terrain_rl.envs import GRID_ID, GRID_V1_ID, make_vector_env
from terrain_rl.envs.sb3 import SB3VecEnvAdapter
from terrain_rl.envs.shards import EnvWorkerError, ShardedVectorEnv
from terrain_rl.errors import InputError

KWARGS = dict(terrain_seeds=[0, 1, 2], max_steps=20)


def _actions(rng, n):
    actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    actions[:, 0] = np.abs(actions[:, 0])
    return actions


@pytest.mark.parametrize("env_id", [GRID_ID, GRID_V1_ID])
def test_a_sharded_env_steps_as_its_workers_envs_would_here(env_id):
    sharded = make_vector_env(env_id, 5, workers=2, **KWARGS)
    try:
        assert isinstance(sharded, ShardedVectorEnv) and sharded.blocks == [(0, 3), (3, 5)]
        seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(9).spawn(2)]
        here = [make_vector_env(env_id, hi - lo, **KWARGS) for lo, hi in sharded.blocks]
        obs, _ = sharded.reset(seed=9)
        parts = [env.reset(seed=s)[0] for env, s in zip(here, seeds, strict=True)]
        for key in obs:
            np.testing.assert_array_equal(obs[key], np.concatenate([p[key] for p in parts]))
        assert sharded.observation_space.contains(obs)
        rng = np.random.default_rng(3)
        ended = 0
        for step in range(45):
            actions = _actions(rng, 5)
            out = sharded.step(actions)
            outs = [env.step(actions[lo:hi]) for env, (lo, hi) in zip(here, sharded.blocks, strict=True)]
            for key in out[0]:
                np.testing.assert_array_equal(out[0][key], np.concatenate([o[0][key] for o in outs]), err_msg=key)
            for j in (1, 2, 3):
                np.testing.assert_array_equal(out[j], np.concatenate([o[j] for o in outs]), err_msg=f"step {step}")
            np.testing.assert_array_equal(out[4]["status"], np.concatenate([o[4]["status"] for o in outs]))
            done = out[2] | out[3]
            if done.any():
                ended += int(done.sum())
                np.testing.assert_array_equal(out[4]["_final_obs"], done)
                finals = [o[4].get("final_obs") for o in outs]
                for i in np.nonzero(done)[0]:
                    k = 0 if i < 3 else 1
                    local = i - sharded.blocks[k][0]
                    np.testing.assert_array_equal(out[4]["final_obs"]["map"][i], finals[k]["map"][local])
                    assert out[4]["final_info"]["path_length"][i] == outs[k][4]["final_info"]["path_length"][local]
        assert ended >= 3  # episodes ended and autoreset in both workers' blocks
    finally:
        sharded.close()


def test_a_killed_worker_stops_the_env_with_an_error_naming_it():
    env = ShardedVectorEnv(GRID_ID, 4, 2, sensing="oracle", **KWARGS)
    env.reset(seed=0)
    os.kill(env._processes[1].pid, signal.SIGKILL)
    env._processes[1].join(timeout=10)
    with pytest.raises(EnvWorkerError, match=r"worker 1 \(rovers 2–3.*(gone|died).*-9"):
        env.step(np.zeros((4, 2), np.float32))
    with pytest.raises(EnvWorkerError, match="closed"):
        env.step(np.zeros((4, 2), np.float32))
    assert not any(p.is_alive() for p in env._processes)


def test_a_worker_that_stops_answering_times_out_and_is_stopped():
    env = ShardedVectorEnv(GRID_ID, 2, 2, sensing="oracle", **KWARGS)
    env.reset(seed=0)
    env.timeout = 2.0  # after the start and the first reset, whose world builds may take longer on a busy machine
    os.kill(env._processes[0].pid, signal.SIGSTOP)
    with pytest.raises(EnvWorkerError, match=r"worker 0 .* did not answer within 2 s"):
        env.step(np.zeros((2, 2), np.float32))
    assert not any(p.is_alive() for p in env._processes)


def test_bad_input_in_a_worker_is_the_workers_input_error_and_the_env_goes_on():
    with pytest.raises(InputError, match="unknown argument"):
        ShardedVectorEnv(GRID_ID, 2, 2, crop_width=3)
    env = ShardedVectorEnv(GRID_ID, 4, 2, sensing="oracle", action_type="arcs", **KWARGS)
    try:
        env.reset(seed=1)
        for bad in ([99, 1, 2, 3], [0, 1, 2, -1]):
            with pytest.raises(InputError, match="arc indices"):
                env.step(np.array(bad))
        obs, *_, infos = env.step(np.array([0, 1, 2, 3]))  # no worker stepped on a bad batch: all in step
        assert obs["map"].shape == (4, 3, 32, 32)
        np.testing.assert_array_equal(infos["steps"], 1)
        with pytest.raises(InputError, match="4 actions"):
            env.step(np.array([0, 1]))
    finally:
        env.close()
    with pytest.raises(InputError, match="must not exceed"):
        ShardedVectorEnv(GRID_ID, 1, 2)


def test_stable_baselines3_steps_a_sharded_env_through_the_adapter():
    venv = SB3VecEnvAdapter(make_vector_env(GRID_ID, 4, workers=2, sensing="oracle", **KWARGS))
    try:
        venv.seed(0)
        obs = venv.reset()
        assert obs["map"].shape == (4, 3, 32, 32)
        finished = 0
        for _ in range(25):
            venv.step_async(np.ones((4, 2), np.float32))
            obs, rewards, dones, infos = venv.step_wait()
            finished += sum("terminal_observation" in info for info in infos)
        assert rewards.shape == (4,) and finished >= 4  # every rover's episode ended (20 steps at most)
    finally:
        venv.close()
