"""The rover environments: both checkers, seeding, observations, rendering, the batched env, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import terrain_rl.envs  # noqa: F401
from terrain_rl.envs import GRID_ID, MUJOCO_ID, RoverGridEnv, RoverGridVectorEnv
from terrain_rl.envs.world import HELDOUT_SEEDS, TRAIN_SEEDS, VALIDATION_SEEDS, get_world, path_cost
from terrain_rl.errors import InputError

FEW = [0, 1, 2]


@pytest.mark.parametrize("kwargs", [{}, {"action_type": "arcs"}, {"sensing": "oracle"}])
def test_grid_env_passes_both_checkers(kwargs):
    env = gym.make(GRID_ID, render_mode="rgb_array", terrain_seeds=FEW, **kwargs).unwrapped
    check_env(env, skip_render_check=False)
    sb3_check_env(env, warn=False)


def test_mujoco_env_passes_both_checkers():
    env = gym.make(MUJOCO_ID, render_mode="rgb_array", terrain_seeds=FEW, max_steps=20).unwrapped
    check_env(env, skip_render_check=False)
    sb3_check_env(env, warn=False)


def _rollout(env, seed, steps=30):
    obs, _ = env.reset(seed=seed)
    frames = [obs]
    rewards = []
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        frames.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return frames, rewards, info


def test_same_seed_same_episode_and_different_seed_differs():
    env = RoverGridEnv(terrain_seeds=FEW)
    a, ra, ia = _rollout(env, 7)
    b, rb, ib = _rollout(env, 7)
    c, _, _ = _rollout(env, 8)
    assert len(a) == len(b) and ra == rb and ia == ib
    for x, y in zip(a, b, strict=True):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    assert not all(np.array_equal(x["map"], y["map"]) for x, y in zip(a, c, strict=False))


def test_observations_are_finite_and_unknown_is_a_channel():
    env = RoverGridEnv(terrain_seeds=FEW, max_steps=40)
    obs, _ = env.reset(seed=3)
    m = obs["map"]
    assert m.dtype == np.uint8 and m.shape == (3, 32, 32)
    # one scan sees the ground ahead, not behind: both known and unknown cells in the crop
    assert (m[2] == 255).any() and (m[2] == 0).any()
    ahead, behind = m[2][:16], m[2][-6:]
    assert (ahead == 0).mean() > (behind == 0).mean()
    for _ in range(40):
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        assert np.isfinite(obs["goal"]).all() and np.isfinite(obs["speed"]).all()
        if term or trunc:
            obs, _ = env.reset()


def test_driving_into_a_hazard_crashes_and_reaching_the_goal_succeeds():
    env = RoverGridEnv(terrain_seeds=FEW, sensing="oracle")
    world = get_world(0, **env.cfg.world_kwargs())
    rows, cols = np.nonzero(world.blocked & (world.clearance < 0.05))
    r, c = rows[len(rows) // 2], cols[len(cols) // 2]
    hx, hy = world.fine.cell_to_world(r, c)
    # start 1.5 m away facing the hazard, goal beyond it
    free = np.argwhere(~world.blocked)
    d = np.hypot(*(np.array(world.fine.cell_to_world(free[:, 0], free[:, 1])) - np.array([[hx], [hy]])))
    k = np.argmin(np.abs(d - 1.5))
    sx, sy = world.fine.cell_to_world(*free[k])
    yaw = float(np.arctan2(hy - sy, hx - sx))
    beyond = (float(np.clip(hx + 3 * np.cos(yaw), -7.5, 7.5)), float(np.clip(hy + 3 * np.sin(yaw), -7.5, 7.5)))
    env.reset(seed=0, options={"terrain_seed": 0, "start": (sx, sy, yaw), "goal": beyond})
    for _ in range(10):
        _, reward, term, _, info = env.step(np.array([1.0, 0.0], np.float32))
        if term:
            break
    assert info["status"] in ("crash", "off_map") and reward < -5
    env.reset(seed=0, options={"terrain_seed": 0, "start": (sx, sy, 0.0), "goal": (sx + 0.3, sy)})
    _, reward, term, _, info = env.step(np.array([-1.0, 0.0], np.float32))
    assert term and info["status"] == "goal" and info["is_success"] and reward > 5


def test_render_draws_map_rover_and_path():
    env = RoverGridEnv(terrain_seeds=FEW, render_mode="rgb_array")
    env.reset(seed=1)
    first = env.render()
    for _ in range(3):
        env.step(np.array([-1.0, 1.0], np.float32))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert (np.all(frame == (250, 200, 40), axis=-1)).sum() > 50  # the rover disc
    assert (np.all(frame == (40, 170, 60), axis=-1)).sum() > 10  # the goal
    assert not np.array_equal(first, frame)


def test_seed_sets_do_not_overlap():
    assert not set(TRAIN_SEEDS) & set(HELDOUT_SEEDS)
    assert not set(TRAIN_SEEDS) & set(VALIDATION_SEEDS)
    assert not set(VALIDATION_SEEDS) & set(HELDOUT_SEEDS)


def test_path_cost_of_a_straight_free_line_is_its_length():
    world = get_world(0)
    free = world.cost == 0
    # the longest run of zero-cost cells along any row
    best = (0, 0, 0)
    for r in range(free.shape[0]):
        run = 0
        for c in range(free.shape[1]):
            run = run + 1 if free[r, c] else 0
            if run > best[0]:
                best = (run, r, c)
    run, r, c = best
    assert run >= 16
    x0, y = world.fine.cell_to_world(r, c - run + 1)
    x1, _ = world.fine.cell_to_world(r, c)
    cost, length = path_cost(world, [(x0, y), (x1, y)])
    assert length == pytest.approx(x1 - x0) and cost == pytest.approx(x1 - x0)
    rough = path_cost(world, [(x0, y), (x1, y)], weight=5.0)[0]
    world_cost = world.cost.copy()
    try:
        world.cost[r, c - run + 1:c + 1] = 0.5
        assert path_cost(world, [(x0, y), (x1, y)])[0] == pytest.approx(rough + 2.5 * (x1 - x0), rel=0.1)
    finally:
        world.cost[:] = world_cost


def test_vector_env_matches_spaces_and_resets_in_the_same_step():
    env = RoverGridVectorEnv(4, terrain_seeds=FEW, sensing="oracle")
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    ended = 0
    for _ in range(60):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.isfinite(rew).all()
        if (term | trunc).any():
            ended += 1
            final = info["final_obs"]
            assert final["map"].shape == obs["map"].shape and info["_final_obs"].tolist() == (term | trunc).tolist()
    assert ended > 0


def test_vector_crop_equals_the_single_env_crop():
    single = RoverGridEnv(terrain_seeds=[0], sensing="oracle")
    batch = RoverGridVectorEnv(2, terrain_seeds=[0], sensing="oracle")
    batch.reset(seed=0)
    for i in range(2):
        single.reset(seed=0, options={"terrain_seed": 0, "start": (batch.x[i], batch.y[i], batch.yaw[i]),
                                      "goal": (batch.gx[i], batch.gy[i])})
        np.testing.assert_array_equal(single._observation()["map"], batch._observations()["map"][i])


def test_make_vec_uses_the_native_batched_env():
    venv = gym.make_vec(GRID_ID, num_envs=3, vectorization_mode="vector_entry_point", terrain_seeds=FEW)
    obs, _ = venv.reset(seed=0)
    assert isinstance(venv, RoverGridVectorEnv) and obs["map"].shape == (3, 3, 32, 32)


@pytest.mark.parametrize("kwargs, message", [
    ({"sensing": "sonar"}, "sensing must be one of"),
    ({"terrain_seed": 3}, "unknown argument"),
    ({"action_type": "jump"}, "action_type"),
    ({"terrain_seeds": "test"}, "unknown terrain seed set"),
    ({"goal_distance": (5, 2)}, "goal_distance"),
])
def test_bad_arguments_raise_clear_errors(kwargs, message):
    with pytest.raises(InputError, match=message):
        gym.make(GRID_ID, **kwargs)


def test_unknown_env_id_is_a_clear_error():
    with pytest.raises(gym.error.Error, match="RoverGrid"):
        gym.make("TerrainRL/RoverGrid-v9")


def test_bad_actions_raise():
    env = RoverGridEnv(terrain_seeds=FEW, action_type="arcs")
    env.reset(seed=0)
    with pytest.raises(InputError, match="arc index"):
        env.step(42)
    cont = RoverGridEnv(terrain_seeds=FEW)
    cont.reset(seed=0)
    with pytest.raises(InputError, match="finite"):
        cont.step(np.array([np.nan, 0.0]))


def test_mujoco_env_drives_and_senses_line_by_line():
    env = gym.make(MUJOCO_ID, terrain_seeds=FEW, max_steps=80).unwrapped
    env.reset(seed=2)
    x0, y0 = env.x, env.y
    scans0 = env.sensed.scans
    for _ in range(35):
        _, _, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term or trunc:
            break
    moved = np.hypot(env.x - x0, env.y - y0)
    assert moved > 0.5 or info["status"] in ("crash", "collision", "stuck", "tipped", "off_map")
    assert info["scans"] > scans0 or term  # a 30-line sweep completes every 30 steps


def test_a_pinned_start_off_the_terrain_is_refused():
    env = RoverGridEnv(terrain_seeds=FEW)
    with pytest.raises(InputError, match="must lie on the terrain"):
        env.reset(seed=0, options={"terrain_seed": 0, "start": (50.0, 0.0, 0.0), "goal": (0.0, 0.0)})
