"""The rover environments: both checkers, seeding, observations, rendering, the batched env, bad input."""

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import terrain_rl.envs  # noqa: F401
from terrain_rl.envs import GRID_ID, MUJOCO_ID, RoverGridEnv, RoverGridVectorEnv
from terrain_rl.envs import base as env_base
from terrain_rl.envs.vector import CRASH, GOAL, RUNNING, TIMEOUT
from terrain_rl.envs.world import (
    POLICY_HELDOUT_SEEDS,
    POLICY_TRAIN_SEEDS,
    POLICY_VALIDATION_SEEDS,
    get_world,
    path_cost,
)
from terrain_rl.errors import InputError

FEW = [0, 1, 2]
FULL_AHEAD = np.array([1.0, 0.0], np.float32)  # 0.9 m/s straight on: 0.45 m a step, sampled at 0.15, 0.30, 0.45 m
STAND = np.array([-1.0, 0.0], np.float32)  # speed 0, no turn
ROW_Y = -8.0 + 64.5 * 0.125  # the centre of fine row 64 of the default 16 m world (origin −8 m, 0.125 m cells)


def hand_world(wall_col=None):
    """Terrain 0's world with a hand-made ground truth: no hazard, zero cost everywhere, and optionally one lethal
    column of fine cells (cost 1) at ``wall_col``: x ∈ [−8 + 0.125 · wall_col, −8 + 0.125 · (wall_col + 1))."""
    world = get_world(0)
    assert world.fine.origin == (-8.0, -8.0) and world.fine.resolution == 0.125
    blocked = np.zeros_like(world.blocked)
    cost = np.zeros_like(world.cost)
    if wall_col is not None:
        blocked[:, wall_col] = True
        cost[:, wall_col] = 1.0
    return dataclasses.replace(world, blocked=blocked, cost=cost)


@pytest.mark.parametrize("kwargs", [{}, {"action_type": "arcs"}, {"sensing": "oracle"}])
def test_grid_env_passes_both_checkers(kwargs):
    env = gym.make(GRID_ID, render_mode="rgb_array", terrain_seeds=FEW, **kwargs).unwrapped
    check_env(env, skip_render_check=False)
    sb3_check_env(env, warn=False)


def test_reset_takes_its_seed_and_options_by_name_only_as_gymnasiums_api_does():
    env = gym.make(GRID_ID, terrain_seeds=FEW).unwrapped
    with pytest.raises(TypeError):
        env.reset(3)  # a positional seed is refused, not taken as something else
    with pytest.raises(TypeError):
        env.reset(None, {"terrain_seed": FEW[0]})
    first, _ = env.reset(seed=3, options={"terrain_seed": FEW[0]})
    again, _ = env.reset(seed=3, options={"terrain_seed": FEW[0]})
    np.testing.assert_array_equal(first["map"], again["map"])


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
    rng = np.random.default_rng(3)
    for _ in range(40):
        action = rng.uniform(-1.2, 1.2, 2).astype(np.float32)  # a little outside the box: clipped to ±1
        obs, _, term, trunc, _ = env.step(action)
        # the goal seen from the rover, from its pose: distance / 10 m (at most 1), sin and cos of the bearing
        dx, dy = env.goal[0] - env.x, env.goal[1] - env.y
        bearing = math.atan2(dy, dx) - env.yaw
        goal = [min(math.hypot(dx, dy) / 10.0, 1.0), math.sin(bearing), math.cos(bearing)]
        np.testing.assert_allclose(obs["goal"], goal, rtol=0, atol=1e-7)  # float32 of numbers in [−1, 1]
        # speed (−1 … 1 → 0 … v_max) and turn rate over their limits: (a0 + 1) / 2 and a1, clipped
        a0, a1 = np.clip(action.astype(float), -1.0, 1.0)
        np.testing.assert_allclose(obs["speed"], [(a0 + 1.0) / 2.0, a1], rtol=0, atol=1e-7)
        if term or trunc:
            obs, _ = env.reset()


def test_driving_into_a_wall_crashes_on_the_step_worked_by_hand(monkeypatch):
    world = hand_world(wall_col=80)  # lethal x ∈ [2.0, 2.125): thinner than a step, so every sample must be tested
    monkeypatch.setattr(env_base, "get_world", lambda seed, **kwargs: world)
    env = RoverGridEnv(terrain_seeds=[0], sensing="oracle")
    env.reset(seed=0, options={"terrain_seed": 0, "start": (1.01, ROW_Y, 0.0), "goal": (4.0, ROW_Y)})
    # steps 1 and 2 end at x = 1.46 and 1.91, every sample short of the wall: progress 0.45 less 0.05 per step
    for x in (1.46, 1.91):
        _, reward, term, trunc, info = env.step(FULL_AHEAD)
        assert not term and not trunc and info["status"] == "running"
        assert env.x == pytest.approx(x, abs=1e-12) and env.y == ROW_Y
        assert reward == pytest.approx(0.40, abs=1e-12)
    # step 3's first sample, x = 2.06, is in the wall: the rover stops there, 0.15 m on
    _, reward, term, trunc, info = env.step(FULL_AHEAD)
    assert term and not trunc and info["status"] == "crash" and not info["is_success"] and info["steps"] == 3
    assert env.x == pytest.approx(2.06, abs=1e-12)
    assert info["path_length"] == pytest.approx(0.45 + 0.45 + 0.15, abs=1e-12)
    # the crash sample costs 1: 0.15 m at 1 + 5 · 1 per metre; reward 0.15 − 5 · 1 · 0.15 − 0.05 − 10
    assert info["path_cost"] == pytest.approx(0.9 + 0.15 * 6.0, abs=1e-12)
    assert reward == pytest.approx(0.15 - 0.75 - 0.05 - 10.0, abs=1e-12)


def test_reaching_the_goal_ends_the_episode_on_the_step_worked_by_hand(monkeypatch):
    world = hand_world()
    monkeypatch.setattr(env_base, "get_world", lambda seed, **kwargs: world)
    env = RoverGridEnv(terrain_seeds=[0], sensing="oracle")
    env.reset(seed=0, options={"terrain_seed": 0, "start": (-2.0, ROW_Y, 0.0), "goal": (0.0, ROW_Y)})
    # 2 m to go at 0.45 m a step: 1.55, 1.10, 0.65 m left (outside the 0.5 m goal radius), then 0.20 m
    for _ in range(3):
        _, reward, term, trunc, info = env.step(FULL_AHEAD)
        assert not term and not trunc and reward == pytest.approx(0.40, abs=1e-12)
    _, reward, term, trunc, info = env.step(FULL_AHEAD)
    assert term and not trunc and info["status"] == "goal" and info["is_success"] and info["steps"] == 4
    assert reward == pytest.approx(0.45 - 0.05 + 10.0, abs=1e-12)
    assert info["path_length"] == pytest.approx(1.8, abs=1e-12) and info["path_cost"] == pytest.approx(1.8, abs=1e-12)
    # already within the goal radius and standing still: the goal on the first step, time penalty only
    env.reset(seed=0, options={"terrain_seed": 0, "start": (-2.0, ROW_Y, 0.0), "goal": (-1.7, ROW_Y)})
    _, reward, term, _, info = env.step(STAND)
    assert term and info["status"] == "goal" and info["steps"] == 1 and info["path_length"] == 0.0
    assert reward == pytest.approx(10.0 - 0.05, abs=1e-12)


def test_driving_at_a_real_hazard_stops_in_its_footprint_cells():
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
        _, reward, term, _, info = env.step(FULL_AHEAD)
        if term:
            break
    # it reaches the lethal cell's centre on step 4 (1.5 m / 0.45 m), so it crashes on that step or before, and
    # stops at the sample that entered a crash cell: the ground truth's mask says so, not the env
    assert info["status"] == "crash" and info["steps"] <= 4
    path = np.asarray(env.path)
    assert world.is_blocked(*path[-1]) and not world.is_blocked(path[:-1, 0], path[:-1, 1]).any()
    assert reward < -10.0 + 0.45


def test_render_draws_map_rover_and_path():
    env = RoverGridEnv(terrain_seeds=FEW, render_mode="rgb_array")
    env.reset(seed=1)
    first = env.render()
    for _ in range(3):
        env.step(np.array([-1.0, 1.0], np.float32))
    frame = env.render()
    # two panels of 2 px per 0.125 m cell (16 m → 256 px) with a 4 px gap
    assert frame.shape == (256, 256 + 4 + 256, 3) and frame.dtype == np.uint8
    # discs of the inscribed radius (0.45 m = 7.2 px) at the rover and of 0.5 m (8 px) at the goal, north up, in
    # each panel; the rover's heading line covers up to R + 1 of its pixels. A disc of radius R holds between
    # π (R − √2/2)² and π (R + √2/2)² pixel centres.
    for color, (x, y), radius, covered in (((250, 200, 40), (env.x, env.y), 7.2, 9),
                                          ((40, 170, 60), env.goal, 8.0, 0)):
        for offset in (0, 260):
            rr, cc = np.nonzero(np.all(frame[:, offset:offset + 256] == color, axis=-1))
            assert math.pi * (radius - 0.5**0.5) ** 2 - covered <= rr.size <= math.pi * (radius + 0.5**0.5) ** 2
            assert abs(cc.mean() - (x + 8.0) / 0.125 * 2) < 1.5
            assert abs(rr.mean() - (256 - (y + 8.0) / 0.125 * 2)) < 1.5
    assert not np.array_equal(first, frame)


def test_seed_sets_do_not_overlap():
    assert not set(POLICY_TRAIN_SEEDS) & set(POLICY_HELDOUT_SEEDS)
    assert not set(POLICY_TRAIN_SEEDS) & set(POLICY_VALIDATION_SEEDS)
    assert not set(POLICY_VALIDATION_SEEDS) & set(POLICY_HELDOUT_SEEDS)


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
        # samples every half cell at segment midpoints: every sample lies in the run, so 1 + 5 · 0.5 per metre
        world.cost[r, c - run + 1:c + 1] = 0.5
        assert rough == x1 - x0
        assert path_cost(world, [(x0, y), (x1, y)])[0] == pytest.approx(3.5 * (x1 - x0), rel=1e-12)
        # cost 0.5 on the first m cells only: the first cell holds one sample, the others two each, of the
        # 2 (run − 1) samples, so 2m − 1 samples cost 0.5 (their mean is taken in float32, the cost layer's type)
        m = 5
        world.cost[r, c - run + 1 + m:c + 1] = 0.0
        share = (2 * m - 1) / (2 * (run - 1))
        assert path_cost(world, [(x0, y), (x1, y)])[0] == pytest.approx((x1 - x0) * (1 + 2.5 * share), rel=1e-6)
    finally:
        world.cost[:] = world_cost


def test_vector_env_matches_spaces_and_resets_in_the_same_step():
    env = RoverGridVectorEnv(4, terrain_seeds=[0], sensing="oracle", max_steps=5)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    # hand-made ground truth per rover: rover 0 drives at a wall 0.99 m ahead (crash on step 3), rover 1 at its goal
    # 2 m ahead (goal on step 4), rover 2 stands 3 m from its goal and rover 3 drives away from its goal (both time
    # out on step 5)
    wall = hand_world(wall_col=80)
    clear = hand_world()
    for i, (x, gx, world) in enumerate(((1.01, 4.0, wall), (-2.0, 0.0, clear), (-2.0, 1.0, clear),
                                        (-2.0, -5.0, clear))):
        env.blocked[i], env.cost[i] = world.blocked.ravel(), world.cost.ravel()
        env.x[i], env.y[i], env.yaw[i], env.gx[i], env.gy[i] = x, ROW_Y, 0.0, gx, ROW_Y
        env.dist[i] = abs(gx - x)
    actions = np.array([FULL_AHEAD, FULL_AHEAD, STAND, FULL_AHEAD])
    ends = {3: {0: CRASH}, 4: {1: GOAL}, 5: {2: TIMEOUT, 3: TIMEOUT}}
    steps = np.zeros(4, dtype=int)
    for step in range(1, 6):
        if step > 3:
            actions[0] = STAND  # rover 0's new episode (a random start on terrain 0) waits where it is
        obs, rew, term, trunc, info = env.step(actions)
        assert env.observation_space.contains(obs)
        steps += 1
        done = ends.get(step, {})
        expected_term = [i in done and done[i] != TIMEOUT for i in range(4)]
        expected_trunc = [i in done and done[i] == TIMEOUT for i in range(4)]
        assert term.tolist() == expected_term and trunc.tolist() == expected_trunc, step
        assert info["status"].tolist() == [done.get(i, RUNNING) for i in range(4)], step
        if step <= 2:
            np.testing.assert_allclose(rew, [0.40, 0.40, -0.05, -0.50], rtol=0, atol=1e-12)
        if step == 3:  # as the single env: stopped at the sample in the wall, 0.15 m on
            assert rew[0] == pytest.approx(0.15 - 0.75 - 0.05 - 10.0, abs=1e-12)
            assert info["final_info"]["path_length"][0] == pytest.approx(1.05, abs=1e-12)
            assert info["final_info"]["path_cost"][0] == pytest.approx(1.8, abs=1e-12)
        if step == 4:
            assert rew[1] == pytest.approx(0.45 - 0.05 + 10.0, abs=1e-12)
        if done:
            assert info["_final_obs"].tolist() == (term | trunc).tolist()
            assert info["final_info"]["steps"][list(done)].tolist() == [step] * len(done)
            assert info["final_obs"]["map"].shape == obs["map"].shape
            for i in done:
                steps[i] = 0  # reset in the same step: the returned observation is the new episode's first
        assert env.steps.tolist() == steps.tolist(), step
    assert rew[2] == pytest.approx(-0.05, abs=1e-12) and rew[3] == pytest.approx(-0.50, abs=1e-12)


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
    # a fraction or a second value would pick another arc than the one meant, silently
    for action in (1.5, np.array([3, 4]), "two", np.array([np.inf])):
        with pytest.raises(InputError, match="one whole number"):
            env.step(action)
    env.step(np.int64(3))  # numpy's integers, and one-element arrays (SB3's), are arcs
    env.step(np.array([2]))


def test_bad_batched_actions_raise_naming_the_shape_they_need():
    arcs = RoverGridVectorEnv(2, terrain_seeds=FEW, action_type="arcs")
    arcs.reset(seed=0)
    with pytest.raises(InputError, match=r"2 arc indices, one per rover, got shape \(3,\)"):
        arcs.step(np.array([0, 1, 2]))
    with pytest.raises(InputError, match="whole numbers"):
        arcs.step(np.array([0.5, 1.2]))
    cont = RoverGridVectorEnv(2, terrain_seeds=FEW)
    cont.reset(seed=0)
    with pytest.raises(InputError, match=r"\(2, 2\), speed and turn per rover, got shape \(3, 2\)"):
        cont.step(np.zeros((3, 2), np.float32))
    with pytest.raises(InputError, match="finite"):  # an infinity is no full command
        cont.step(np.array([[np.inf, 0.0], [0.0, 0.0]]))
    with pytest.raises(InputError, match="must be numbers"):
        cont.step([["fast", 0.0], [0.0, 0.0]])


def test_mujoco_env_drives_and_senses_line_by_line():
    env = gym.make(MUJOCO_ID, terrain_seeds=FEW, max_steps=80).unwrapped
    env.reset(seed=2)
    x0, y0, yaw0 = env.x, env.y, env.yaw
    assert env.sensed.scans == 1  # the full scan at rest
    # the ground truth is clear 4 m straight ahead, so 35 steps (3.5 s) at 0.9 m/s end nowhere
    ahead = np.linspace(0.0, 4.0, 81)
    assert not get_world(2).is_blocked(x0 + ahead * math.cos(yaw0), y0 + ahead * math.sin(yaw0)).any()
    for step in range(1, 36):
        _, _, term, trunc, info = env.step(FULL_AHEAD)
        assert not term and not trunc and info["status"] == "running", (step, info["status"])
        assert info["scans"] == 1 + step // 30  # one scan per 30-line sweep, a line a step
    # the wheels turn at 0.9 m/s: at most 3.15 m in 3.5 s, and most of it (spin-up from rest costs a little)
    along = (env.x - x0) * math.cos(yaw0) + (env.y - y0) * math.sin(yaw0)
    across = -(env.x - x0) * math.sin(yaw0) + (env.y - y0) * math.cos(yaw0)
    assert 0.8 * 3.15 < along <= 3.15 * 1.01 and abs(across) < 0.2
    assert abs(math.remainder(env.yaw - yaw0, 2 * math.pi)) < 0.1


def test_each_wheel_is_steered_along_its_contact_points_velocity_on_the_commanded_motion():
    import mujoco

    from terrain_rl.envs.rover_mujoco import wheel_commands
    from terrain_rl.rover import K10
    from terrain_rl.sim.scene import WHEELS

    # where the compiled model puts each knuckle, from the chassis centre (the base frame's origin is the front face)
    env = gym.make(MUJOCO_ID, terrain_seeds=FEW).unwrapped
    env.reset(seed=0)
    model = env.scene.model
    knuckle = [model.body_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{w}_steer")] for w in WHEELS]
    wheels = [(float(p[0]) + K10.length / 2, float(p[1])) for p in knuckle]
    assert {(x > 0, y > 0) for x, y in wheels} == {(True, True), (True, False), (False, True), (False, False)}
    for v, omega in ((0.9, 0.0), (0.0, 1.0), (0.0, -1.0), (0.6, 0.5), (-0.3, 0.8)):
        speeds, headings = wheel_commands(v, omega, K10, np.zeros(4))
        assert np.all(np.abs(headings) <= math.pi / 2)
        for (x, y), spin, heading in zip(wheels, speeds, headings, strict=True):
            rolled = spin * K10.wheel_radius * np.array([math.cos(heading), math.sin(heading)])
            np.testing.assert_allclose(rolled, (v - omega * y, omega * x), atol=1e-12)
    # a wheel asked for no motion keeps the heading it has
    _, kept = wheel_commands(0.0, 0.0, K10, np.array([0.1, -0.2, 0.3, -0.4]))
    np.testing.assert_array_equal(kept, [0.1, -0.2, 0.3, -0.4])


def test_the_physics_rover_turns_on_the_spot_at_the_commanded_rate():
    # skid-steered, this rover turned on the spot at 4-20 % of the commanded rate (its tyres scrubbing sideways)
    env = gym.make(MUJOCO_ID, terrain_seeds=FEW).unwrapped
    for seed in (1, 3):
        env.reset(seed=seed)
        rates = []
        for _ in range(25):
            _, _, term, trunc, _ = env.step(np.array([-1.0, 1.0], np.float32))  # v = 0, ω = the rover's maximum
            assert not term and not trunc
            rates.append(env.omega)
        assert np.mean(rates[5:]) > 0.8 * env.cfg.profile.max_turn_rate, (seed, np.round(rates, 2))


def test_a_pinned_start_off_the_terrain_is_refused():
    env = RoverGridEnv(terrain_seeds=FEW)
    with pytest.raises(InputError, match="must lie on the terrain"):
        env.reset(seed=0, options={"terrain_seed": 0, "start": (50.0, 0.0, 0.0), "goal": (0.0, 0.0)})


@pytest.mark.parametrize("options, message", [
    ({"terrain_seeds": 3}, "unknown reset option"),  # misspelt: the episode would have been drawn at random
    ({"foo": 1, "terrain_seed": 0}, "unknown reset option.*foo"),
    ({"terrain_seed": "x"}, "terrain_seed must be a whole number"),
    ({"terrain_seed": 1.5}, "terrain_seed must be a whole number"),
    ({"terrain_seed": True}, "terrain_seed must be a whole number"),
    ([("terrain_seed", 0)], "must be a dict"),
])
@pytest.mark.parametrize("kind", ["single", "vector", "mujoco"])
def test_bad_reset_options_are_named_not_ignored(options, message, kind):
    if kind == "single":
        env = RoverGridEnv(terrain_seeds=FEW)
    elif kind == "vector":
        env = RoverGridVectorEnv(2, terrain_seeds=FEW)
    else:
        env = gym.make(MUJOCO_ID, size_m=6.0, goal_distance=(1.0, 2.0)).unwrapped
    with pytest.raises(InputError, match=message):
        env.reset(seed=0, options=options)
    env.reset(seed=0, options={"terrain_seed": np.int64(FEW[0])})  # numpy's integers are whole numbers too
    assert int(np.atleast_1d(env.terrain_seed)[0]) == FEW[0]


def test_mujoco_rover_driving_off_the_terrain_ends_the_episode_off_map_and_never_raises():
    """Full speed straight ahead on a 6 m terrain: some episodes leave it (the scanner, half a rover ahead,
    leaves first). Each must end with a status, never an error from the simulator."""
    import gymnasium as gym

    env = gym.make("TerrainRL/RoverMujoco-v0", size_m=6.0, goal_distance=(1.0, 2.0), goal_radius=0.1)
    statuses = []
    for seed in range(8):
        env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        statuses.append(info["status"])
        if info["status"] == "off_map":
            rover = env.unwrapped
            on_ground = rover.world.fine.contains(rover.x, rover.y) and np.isfinite(
                rover.world.terrain.height_at(rover.x, rover.y))
            assert terminated and not on_ground
    assert "off_map" in statuses


def test_mujoco_scanner_casts_from_the_chassis_true_pose():
    """The chassis tipped 9° nose-up and rolled 7° (set in MuJoCo's state, then one line measured): the line's
    rays must start at MuJoCo's scanner site and lie in the plane of MuJoCo's scanner body (its x-y plane, tilted
    with the chassis and the tilt joint), and the points they give on the terrain under them. A scanner cast
    from a level frame at the same place starts 10+ cm away and scans a plane 9° off."""
    import math

    import mujoco

    env = gym.make("TerrainRL/RoverMujoco-v0").unwrapped
    env.reset(seed=0)  # 6 m and more of terrain ahead of the rover
    scene, d, m = env.scene, env.scene.data, env.scene.model
    q = scene.ids["root_q"]
    roll, pitch, yaw = math.radians(7.0), math.radians(-9.0), env.yaw
    cr, sr, cp, sp, cy, sy = (f(a / 2) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    d.qpos[q + 2] += 0.4  # lifted so that the tipped chassis does not sit in the ground
    d.qpos[q + 3:q + 7] = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                           cr * cp * sy - sr * sp * cy)
    d.qpos[scene.ids["tilt_q"]] = math.radians(-35.0)
    mujoco.mj_forward(m, d)
    fused = []
    env.sensed.fuse_points = lambda points, origin, decide=True: fused.append((np.asarray(points), origin))
    env._measure_line()
    points, origin = fused[0]
    assert len(points) > 20
    site = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "lidar")]
    np.testing.assert_allclose(origin, site, rtol=0, atol=1e-6)
    normal = d.xmat[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "lidar")].reshape(3, 3)[:, 2]
    directions = (points - origin) / np.linalg.norm(points - origin, axis=1, keepdims=True)
    # the LMS200's range noise moves a point along its own ray, never out of the scan plane
    assert np.abs(directions @ normal).max() < 1e-6
    ground = env.world.terrain.height_at(points[:, 0], points[:, 1])
    assert np.median(np.abs(points[:, 2] - ground)) < 0.03  # rocks stand above the heightfield: the median


def _drive(env, command, seed, limit):
    """Reset with ``seed`` and hold ``command`` until the episode ends or ``limit`` steps: (pose, status, steps)."""
    env.reset(seed=seed)
    for _ in range(limit):
        _, _, terminated, truncated, info = env.step(command)
        if terminated or truncated:
            break
    return (env.x, env.y, env.yaw, env.path_length, env.path_cost), info["status"], info["steps"]


def test_a_mujoco_step_of_half_a_second_is_five_control_ticks_under_one_command():
    # a grid policy acts every 0.5 s; RoverMujoco-v0 holds its command for dt, the wheels re-steered at 10 Hz
    command = np.array([0.6, 0.3], np.float32)
    tick = gym.make(MUJOCO_ID, terrain_seeds=FEW).unwrapped
    held = gym.make(MUJOCO_ID, terrain_seeds=FEW, dt=0.5).unwrapped
    assert (tick.cfg.max_steps, held.cfg.max_steps) == (600, 120)  # 60 s either way
    ticks, _, _ = _drive(tick, command, seed=2, limit=10)
    steps, _, _ = _drive(held, command, seed=2, limit=2)
    np.testing.assert_allclose(steps, ticks, rtol=0, atol=1e-9)
    assert held.sensed.scans == tick.sensed.scans and held.steps == 2
    # an episode that ends inside a step ends at that tick, not at the step's end
    near = dict(terrain_seeds=FEW, size_m=6.0, goal_distance=(1.0, 2.0), goal_radius=0.1)
    full_speed = np.array([1.0, 0.0], np.float32)
    ticks, status, tick_steps = _drive(gym.make(MUJOCO_ID, **near).unwrapped, full_speed, seed=3, limit=600)
    steps, held_status, held_steps = _drive(gym.make(MUJOCO_ID, **near, dt=0.5).unwrapped, full_speed, seed=3,
                                            limit=120)
    assert status != "timeout" and held_status == status
    assert held_steps == math.ceil(tick_steps / 5)
    np.testing.assert_allclose(steps, ticks, rtol=0, atol=1e-9)


@pytest.mark.parametrize("dt", [0.25, 0.0, -0.5, float("nan"), "fast"])
def test_a_mujoco_step_that_is_not_whole_control_ticks_is_refused(dt):
    with pytest.raises(InputError, match=r"dt .*whole multiple of 0\.1 s"):
        gym.make(MUJOCO_ID, terrain_seeds=FEW, dt=dt)


def test_the_physics_rover_collides_with_walls_and_the_ground_but_not_by_standing_on_its_tyres():
    import mujoco

    env = gym.make(MUJOCO_ID, terrain_seeds=FEW, preset="office").unwrapped
    env.reset(seed=0)
    scene = env.scene
    m, d, q = scene.model, scene.data, scene.ids["root_q"]
    assert d.ncon >= 4 and not env._collided()  # the tyres on the floor
    rest = d.qpos.copy()
    wall = next(int(g) for g in scene.obstacle_geoms if m.geom_size[g][2] > 0.5)
    d.qpos[q:q + 2] = m.geom_pos[wall][:2]  # the chassis moved into a wall
    mujoco.mj_forward(m, d)
    assert env._collided()
    # alongside the wall, 0.4 m off its face: only the outer tyres touch it (a tyre on an obstacle is a collision)
    d.qpos[:] = rest
    d.qpos[q:q + 2] = m.geom_pos[wall][0] + m.geom_size[wall][0] + 0.4, m.geom_pos[wall][1]
    d.qpos[q + 3:q + 7] = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # heading along the wall
    mujoco.mj_forward(m, d)
    touching = {int(g) for pair in d.contact.geom[:d.ncon] if wall in pair for g in pair} - {wall}
    assert touching and touching <= scene.ids["tyres"]
    assert env._collided()
    d.qpos[:] = rest
    d.qpos[q + 2] -= 0.35  # the chassis sunk into the floor
    mujoco.mj_forward(m, d)
    assert env._collided()
    d.qpos[:] = rest
    mujoco.mj_forward(m, d)
    assert not env._collided()
