"""TerrainRL/RoverGrid-v1: the realistic task (8 … 20 m missions on 32 m terrains, lunar and field mixed,
scan-on-demand stops) through the upstream checkers, its batched form, its bad arguments, and v0 left as it was."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from terrain_rl.envs import GRID_ID, GRID_V1_ID, RoverGridEnv, RoverGridV1Env, make_env, make_vector_env
from terrain_rl.envs.world import preset_for
from terrain_rl.errors import InputError
from terrain_rl.rl.config import config_from_dict

# The task the issue sets for v1, and v0's as the issue describes it (kept for reproduction).
V1_SIZE_M, V1_MISSION_M = 32.0, (8.0, 20.0)
V0_SIZE_M, V0_MISSION_M = 16.0, (4.0, 7.0)


def test_v1_passes_gymnasiums_and_stable_baselines3s_checkers():
    env = gym.make(GRID_V1_ID, terrain_seeds=[0, 1])
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(GRID_V1_ID, terrain_seeds=[0, 1]), warn=False)


def test_v1_missions_are_8_to_20_m_on_32_m_terrains_of_both_presets():
    env = RoverGridV1Env(terrain_seeds=list(range(6)))
    presets, distances = set(), []
    for seed in range(12):
        env.reset(seed=seed)
        x0, x1, y0, y1 = env.world.fine.extent
        assert (x1 - x0, y1 - y0) == (V1_SIZE_M, V1_SIZE_M)
        presets.add(env.world.terrain.preset)
        distances.append(math.hypot(env.goal[0] - env.x, env.goal[1] - env.y))
    assert presets == {"lunar", "field"}
    assert min(distances) >= V1_MISSION_M[0] - 1e-9 and max(distances) <= V1_MISSION_M[1] + 1e-9
    assert max(distances) - min(distances) > 4.0  # the range is used, not one distance
    assert env.cfg.scan_policy == "on_demand"
    # each terrain seed is always built with the same preset: even lunar, odd field
    assert [preset_for(s, "mixed") for s in range(4)] == ["lunar", "field", "lunar", "field"]


def test_v0_keeps_its_task():
    env = RoverGridEnv(terrain_seeds=[0, 1])
    env.reset(seed=0)
    x0, x1, _, _ = env.world.fine.extent
    assert x1 - x0 == V0_SIZE_M and env.world.terrain.preset == "lunar"
    assert env.cfg.goal_distance == V0_MISSION_M and env.cfg.scan_policy == "schedule"


def test_v1_refuses_an_unknown_argument_naming_v1_and_its_valid_arguments():
    with pytest.raises(InputError, match=r"RoverGrid-v1 got unknown argument\(s\) crop_width.*valid arguments"):
        gym.make(GRID_V1_ID, crop_width=40)
    with pytest.raises(InputError, match="RoverGrid-v1 \\(vector\\) got unknown"):
        make_vector_env(GRID_V1_ID, 2, crop_width=40)
    with pytest.raises(InputError, match="unknown terrain preset 'moon'.*mixed"):
        RoverGridV1Env(preset="moon")
    with pytest.raises(InputError, match="unknown argument"):
        config_from_dict({GRID_V1_ID: {"env_kwargs": {"crop_width": 40}}})


@pytest.mark.parametrize("env_id, guidance", [(GRID_V1_ID, "none"), (GRID_V1_ID, "route"), (GRID_ID, "route")])
def test_a_one_rover_v1_vector_env_is_the_single_v1_env(env_id, guidance):
    kwargs = dict(terrain_seeds=[0, 1, 2], max_steps=40, guidance=guidance)
    single = make_env(env_id, **kwargs).unwrapped
    vector = make_vector_env(env_id, 1, **kwargs)
    assert vector.cfg == single.cfg
    obs, _ = single.reset(seed=4)
    v_obs, _ = vector.reset(seed=4)
    rng = np.random.default_rng(0)
    ends = 0
    for step in range(150):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        action[0] = abs(action[0])
        obs, reward, terminated, truncated, info = single.step(action)
        v_obs, v_reward, v_term, v_trunc, v_info = vector.step(action[None])
        assert reward == pytest.approx(float(v_reward[0]), abs=1e-9), step
        assert (terminated, truncated) == (bool(v_term[0]), bool(v_trunc[0])), step
        if terminated or truncated:
            ends += 1
            obs, _ = single.reset()
        for key in obs:
            np.testing.assert_array_equal(obs[key], v_obs[key][0], err_msg=f"{key} at step {step}")
    assert ends >= 2 and ("route" in obs) == (guidance == "route")


def test_v1_is_a_new_id_beside_v0_and_trains_from_a_config():
    assert {GRID_ID, GRID_V1_ID} <= set(gym.registry)
    vec = gym.make_vec(GRID_V1_ID, num_envs=2, vectorization_mode="vector_entry_point", terrain_seeds=[0])
    assert vec.unwrapped.cfg.size_m == V1_SIZE_M
    config = config_from_dict({GRID_V1_ID: {"n_envs": 2, "env_kwargs": {"terrain_seeds": [0, 1]}}})
    assert config.env_id == GRID_V1_ID
