"""``scan_policy="learned"``: the LIDAR stop as an action of the policy (RoverGrid), in the single, batched and
sharded envs, through the shield, and asked for by the planner agent where the on-demand rule would stop."""

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from terrain_rl.envs import GRID_ID, GRID_V1_ID, RoverGridEnv, RoverGridVectorEnv, make_env, make_vector_env
from terrain_rl.envs.base import undecided_ahead
from terrain_rl.envs.baselines import PlannerAgent
from terrain_rl.envs.rover_mujoco import RoverMujocoEnv
from terrain_rl.envs.shield import ArcShield
from terrain_rl.envs.world import POLICY_HELDOUT_SEEDS
from terrain_rl.errors import InputError

LEARNED = dict(scan_policy="learned", action_type="arcs")
STOP = 9  # the action after the nine arcs


def test_a_learned_scan_env_passes_gymnasiums_and_stable_baselines3s_checkers():
    env = make_env(GRID_V1_ID, terrain_seeds=[0, 1], **LEARNED).unwrapped
    assert env.action_space.n == 10 and env.scan_action == STOP
    check_env(env, skip_render_check=True)
    sb3_check_env(make_env(GRID_V1_ID, terrain_seeds=[0, 1], **LEARNED).unwrapped, warn=False)


def _rover(env, batched):
    if batched:
        return float(env.x[0]), float(env.y[0]), float(env.yaw[0]), env.sensed[0]
    return env.x, env.y, env.yaw, env.sensed


@pytest.mark.parametrize("batched", [False, True], ids=["single", "vector"])
def test_with_learned_scans_the_rover_stops_only_when_it_takes_the_stop_action(batched):
    kwargs = dict(terrain_seeds=[0, 1, 2], max_steps=400, **LEARNED)
    env = RoverGridVectorEnv(num_envs=1, **kwargs) if batched else RoverGridEnv(**kwargs)
    env.reset(seed=5)
    rng = np.random.default_rng(2)
    cfg = env.cfg
    scans, stops, undecided_passed = 1, 0, 0
    for step in range(120):
        x, y, yaw, sensed = _rover(env, batched)
        points = int(sensed.terrain_map.count.sum())
        stop = step % 7 == 6
        action = STOP if stop else int(rng.integers(0, 7 if step % 3 else 9))
        _, reward, terminated, truncated, info = env.step(np.array([action]) if batched else action)
        if bool(np.ravel(terminated)[0] or np.ravel(truncated)[0]):
            assert not stop, f"step {step}: standing still to scan ended the episode"
            env.reset(seed=step)
            scans = 1
            continue
        now = int(np.ravel(info["scans"])[0])
        nx, ny, nyaw, sensed = _rover(env, batched)
        if stop:
            stops += 1
            assert now == scans + 1, f"step {step}: the stop action took no scan"
            assert (nx, ny, nyaw) == (x, y, yaw), f"step {step}: the rover moved while it scanned"
            assert float(np.ravel(reward)[0]) == pytest.approx(-cfg.time_penalty, abs=1e-12)
            assert int(sensed.terrain_map.count.sum()) > points
        else:
            assert now == scans, f"step {step}: a stop the policy did not ask for"
            undecided_passed += undecided_ahead(cfg, sensed, (nx, ny, nyaw), (x, y, yaw))
        scans = now
    # the rover drove past undecided ground where the on-demand rule would have stopped, and stopped when asked
    assert stops >= 10 and undecided_passed >= 10, (stops, undecided_passed)


def test_the_stop_action_needs_arcs_and_a_sensor_and_is_a_grid_option():
    with pytest.raises(InputError, match="stop and scan.*action_type='arcs'"):
        make_env(GRID_V1_ID, scan_policy="learned")
    with pytest.raises(InputError, match="sensing='oracle'.*sensing='lidar'"):
        make_env(GRID_ID, scan_policy="learned", action_type="arcs", sensing="oracle")
    with pytest.raises(InputError, match="physics rover.*'schedule' or 'on_demand'"):
        RoverMujocoEnv(scan_policy="learned", action_type="arcs")
    env = make_env(GRID_V1_ID, terrain_seeds=[0], **LEARNED).unwrapped
    env.reset(seed=0)
    with pytest.raises(InputError, match="arc index must be in 0 … 9, got 10"):
        env.step(10)
    on_demand = make_env(GRID_V1_ID, terrain_seeds=[0], action_type="arcs").unwrapped
    on_demand.reset(seed=0)
    with pytest.raises(InputError, match="arc index must be in 0 … 8, got 9"):
        on_demand.step(STOP)


def test_a_one_rover_vector_env_with_the_shield_is_the_single_env_stop_for_stop():
    kwargs = dict(terrain_seeds=[0, 1, 2], max_steps=40, guidance="route", shield=True, **LEARNED)
    single = make_env(GRID_V1_ID, **kwargs).unwrapped
    vector = make_vector_env(GRID_V1_ID, 1, **kwargs)
    obs, _ = single.reset(seed=4)
    v_obs, _ = vector.reset(seed=4)
    rng = np.random.default_rng(0)
    ends = stops = 0
    for step in range(150):
        action = int(rng.integers(10))
        scans = single.sensed.scans
        obs, reward, terminated, truncated, info = single.step(action)
        v_obs, v_reward, v_term, v_trunc, v_info = vector.step(np.array([action]))
        assert reward == pytest.approx(float(v_reward[0]), abs=1e-9), step
        assert (terminated, truncated) == (bool(v_term[0]), bool(v_trunc[0])), step
        if terminated or truncated:
            ends += 1
            obs, _ = single.reset()
        else:
            assert info["scans"] == int(v_info["scans"][0]) == scans + (action == STOP), step
            stops += action == STOP
        for key in obs:
            np.testing.assert_array_equal(obs[key], v_obs[key][0], err_msg=f"{key} at step {step}")
    assert ends >= 2 and stops >= 8
    # the evaluation's shield (the policy's rows) also lets a stop through, and still checks the arcs
    shield = ArcShield.for_env(single)
    assert shield.filter_env(single, STOP) == STOP
    with pytest.raises(InputError, match="arc index must be in 0 … 8, got 10"):
        shield.filter_env(single, 10)


def test_the_sharded_env_takes_the_stop_action():
    env = make_vector_env(GRID_V1_ID, 4, workers=2, terrain_seeds=[0, 1], **LEARNED)
    try:
        env.reset(seed=0)
        actions = np.array([STOP, 3, STOP, 3])
        _, _, _, _, first = env.step(actions)
        _, _, _, _, second = env.step(actions)
        np.testing.assert_array_equal(second["scans"] - first["scans"], [1, 0, 1, 0])
        with pytest.raises(InputError, match="arc indices must be in 0 … 9"):
            env.step(np.array([10, 0, 0, 0]))
    finally:
        env.close()


@pytest.mark.parametrize("lookahead", [1.5, 0.1], ids=["default", "short"])
def test_the_planner_asks_for_the_stops_the_on_demand_rule_would_make_and_never_drives_into_undecided_ground(
        lookahead):
    # a short lookahead leaves undecided ground beside the rule's corridor within the crash radius: the guard's
    seeds = list(POLICY_HELDOUT_SEEDS)
    env = RoverGridEnv(terrain_seeds=seeds, max_steps=60, lookahead=lookahead, **LEARNED)
    agent = PlannerAgent(env, "sensed")
    p = env.cfg.profile
    asked = driven = 0
    for episode in range(3):
        obs, _ = env.reset(seed=episode, options={"terrain_seed": seeds[episode]})
        agent.reset()
        xs, ys = env.sensed.grid.cell_centers()
        cx, cy = np.meshgrid(xs, ys)
        while True:
            before = env.sensed.passable.copy()
            x0, y0, yaw0 = env.x, env.y, env.yaw
            due = undecided_ahead(env.cfg, env.sensed, (x0, y0, yaw0), env.scan_pose)
            action = agent.act(obs)
            assert (action == STOP) == due, f"episode {episode}: a stop {'not ' if due else ''}asked for"
            asked += action == STOP
            obs, _, terminated, truncated, info = env.step(action)
            driven += math.hypot(env.x - x0, env.y - y0)
            along = (cx - x0) * math.cos(yaw0) + (cy - y0) * math.sin(yaw0)
            entered = (np.hypot(cx - env.x, cy - env.y) <= p.inscribed_radius - 0.02) & \
                (along >= p.length / 2 + 0.02)
            assert not np.any(entered & np.isnan(before)), f"episode {episode}: drove into undecided cells"
            if terminated or truncated:
                break
    assert asked >= 3 and driven > 5.0, (asked, driven)
