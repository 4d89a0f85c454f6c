"""Rover dynamics: the footprint crash against a brute-force distance, and the batched env against single envs."""

import dataclasses
import math

import numpy as np
import pytest

from terrain_rl.envs import RoverGridEnv, RoverGridVectorEnv
from terrain_rl.envs import base as env_base
from terrain_rl.envs import vector as vector_module
from terrain_rl.envs.dynamics import grid_parameters, step_kernel
from terrain_rl.envs.vector import STATUS
from terrain_rl.envs.world import get_world
from terrain_rl.errors import InputError
from terrain_rl.grid import GridSpec
from terrain_rl.rover import K10, RoverProfile

FULL_AHEAD = np.array([1.0, 0.0], np.float32)  # 0.9 m/s for 0.5 s: samples 0.15 m apart


def _hazard_and_approach():
    """A ground-truth lethal cell of terrain 0 with open ground on one side, and a straight approach to it.

    Returns (start pose, goal, expected samples): the rover's centre positions every 0.15 m, up to and including
    the first whose cell centre lies within the inscribed radius of a lethal cell centre, by brute force over all
    lethal cells of ``Terrain.hazards`` (not the env's own mask).
    """
    world = get_world(0)
    _, lethal = world.terrain.hazards(K10)
    grid = world.fine
    lethal_rc = np.argwhere(lethal)
    lx, ly = grid.cell_to_world(lethal_rc[:, 0], lethal_rc[:, 1])
    lethal_xy = np.column_stack([lx, ly])

    def nearest(x, y):
        r, c, inside = grid.world_to_cell(x, y)
        cx, cy = grid.cell_to_world(r, c)
        return float(np.min(np.hypot(lethal_xy[:, 0] - cx, lethal_xy[:, 1] - cy)))

    rng = np.random.default_rng(0)
    for index in rng.permutation(len(lethal_rc)):
        hx, hy = lethal_xy[index]
        for bearing in np.linspace(-math.pi, math.pi, 16, endpoint=False):
            sx, sy = hx - 2.0 * math.cos(bearing), hy - 2.0 * math.sin(bearing)
            if not (-7.0 < sx < 7.0 and -7.0 < sy < 7.0) or nearest(sx, sy) < 1.0:
                continue
            path = []
            for k in range(1, 40):
                x, y = sx + 0.15 * k * math.cos(bearing), sy + 0.15 * k * math.sin(bearing)
                path.append((x, y))
                if nearest(x, y) <= K10.inscribed_radius:
                    break
            # the crash happens inside the footprint, at least a cell short of the lethal cell itself
            if nearest(*path[-1]) > 1.5 * grid.resolution:
                goal = (hx + 1.0 * math.cos(bearing), hy + 1.0 * math.sin(bearing))
                return (sx, sy, bearing), goal, path
    raise AssertionError("terrain 0 has no approachable hazard")


@pytest.mark.parametrize("batched", [False, True], ids=["single", "vector"])
def test_the_rover_crashes_when_its_footprint_touches_a_hazard_not_its_centre(batched):
    start, goal, expected = _hazard_and_approach()
    options = {"terrain_seed": 0, "start": start, "goal": goal}
    if batched:
        env = RoverGridVectorEnv(num_envs=1, terrain_seeds=[0], sensing="oracle")
        env.reset(seed=0, options=options)
    else:
        env = RoverGridEnv(terrain_seeds=[0], sensing="oracle")
        env.reset(seed=0, options=options)
    steps_needed = math.ceil(len(expected) / 3)
    for step in range(1, steps_needed + 1):
        action = FULL_AHEAD[None] if batched else FULL_AHEAD
        _, _, terminated, _, info = env.step(action)
        status = STATUS[int(info["status"][0])] if batched else info["status"]
        position = (float(np.ravel(env.x)[0]), float(np.ravel(env.y)[0]))
        if step < steps_needed:
            assert status == "running", f"step {step}: {status} before the footprint reached the hazard"
    assert status == "crash" and bool(np.ravel(terminated)[0])
    if not batched:  # the vector env has reset the rover already; on a straight line the length says where
        assert position == pytest.approx(expected[-1], abs=1e-9)
    length = float(np.ravel(info["path_length"])[0])
    assert length == pytest.approx(0.15 * len(expected), abs=1e-9)


def _random_actions(rng, n):
    return rng.uniform(-1, 1, (n, 2)).astype(np.float32)


def _assert_same_step(single_out, vector_out, i, where, compare_map=True):
    obs, reward, terminated, truncated, info = single_out
    v_obs, v_reward, v_terminated, v_truncated, v_info = vector_out
    done = bool(v_terminated[i] or v_truncated[i])
    if done:  # the vector env has already reset rover i: its last observation is in final_obs
        v_obs, v_info = v_info["final_obs"], v_info["final_info"]
    for key in ("map", "goal", "speed") if compare_map else ("goal", "speed"):
        np.testing.assert_array_equal(obs[key], v_obs[key][i], err_msg=f"{where}: observation {key}")
    assert reward == pytest.approx(float(v_reward[i]), abs=1e-9), where
    assert (terminated, truncated) == (bool(v_terminated[i]), bool(v_truncated[i])), where
    assert info["status"] == STATUS[int(v_info["status"][i])], where
    for key in ("path_cost", "path_length"):
        assert info[key] == pytest.approx(float(v_info[key][i]), abs=1e-9), f"{where}: {key}"
    for key in ("steps", "scans", "terrain_seed"):
        assert info[key] == int(v_info[key][i]), f"{where}: {key}"
    return done


SLOW_TURNER = RoverProfile(max_speed=0.7, max_turn_rate=0.6)  # limits that are not 1, so a swapped * and / shows


@pytest.mark.parametrize("sensing, action_type", [("oracle", "continuous"), ("lidar", "continuous"),
                                                  ("oracle", "arcs")])
def test_the_vector_env_steps_as_n_single_envs(sensing, action_type):
    # Three rovers pinned to three episodes, stepped with the same random actions, until each one's episode ends.
    seeds = [0, 1, 2]
    kwargs = dict(terrain_seeds=seeds, sensing=sensing, max_steps=60, action_type=action_type, profile=SLOW_TURNER)
    singles = [RoverGridEnv(**kwargs) for _ in seeds]
    episodes = []
    for env, terrain_seed in zip(singles, seeds, strict=True):
        env.reset(seed=terrain_seed)
        episodes.append(((env.x, env.y, env.yaw), tuple(env.goal)))
    vector = RoverGridVectorEnv(num_envs=3, **kwargs)
    options = {"terrain_seed": seeds, "start": [e[0] for e in episodes], "goal": [e[1] for e in episodes]}
    v_obs, _ = vector.reset(seed=5, options=options)
    for i, env in enumerate(singles):
        obs, _ = env.reset(seed=5, options={"terrain_seed": seeds[i], "start": episodes[i][0],
                                            "goal": episodes[i][1]})
        np.testing.assert_array_equal(obs["goal"], v_obs["goal"][i])
        if sensing == "oracle":  # the lidar's noise comes from each env's own generator
            np.testing.assert_array_equal(obs["map"], v_obs["map"][i])
    rng = np.random.default_rng(11)
    alive = [True] * 3
    ended = {"crash": 0, "goal": 0, "off_map": 0, "timeout": 0}
    for step in range(60):
        if action_type == "arcs":
            actions = rng.integers(0, 9, 3)
        else:  # a little outside the box (clipped to ±1), and mostly forward so episodes end in crashes too
            actions = (rng.uniform(-1.3, 1.3, (3, 2)) * [[1.0, 1.0]]).astype(np.float32)
            actions[:, 0] = np.abs(actions[:, 0])
        v_out = vector.step(actions)
        for i, env in enumerate(singles):
            if not alive[i]:
                continue
            out = env.step(actions[i])
            # the lidar's noise comes from each env's own generator, so only the oracle's maps are identical
            if _assert_same_step(out, v_out, i, f"step {step}, rover {i}", compare_map=sensing == "oracle"):
                alive[i] = False
                ended[out[4]["status"]] += 1
            else:
                assert (env.x, env.y, env.yaw) == pytest.approx(
                    (float(vector.x[i]), float(vector.y[i]), float(vector.yaw[i])), abs=1e-9)
        if alive[0]:  # rover 0's path is the one the batched env renders
            np.testing.assert_allclose(vector.path0, singles[0].path, rtol=0, atol=1e-9)
        if not any(alive):
            break
    assert not any(alive)
    assert ended["crash"] + ended["off_map"] >= 1  # the crash check was exercised, not just timeouts


@pytest.mark.parametrize("steps", [1_000, 10_000], ids=["1k", "10k"])
def test_a_one_rover_vector_env_is_the_single_env_across_resets(steps):
    # Same seed, same actions: every random draw (terrain, start, goal, scanner noise) happens in the same order,
    # so observations, rewards and episode ends agree through 10,000 steps of episodes and autoresets (the 1,000-step
    # run is the one mutation testing uses).
    kwargs = dict(terrain_seeds=[0, 1, 2, 3], max_steps=25)
    single = RoverGridEnv(**kwargs)
    vector = RoverGridVectorEnv(num_envs=1, **kwargs)
    obs, _ = single.reset(seed=3)
    v_obs, _ = vector.reset(seed=3)
    for key in obs:
        np.testing.assert_array_equal(obs[key], v_obs[key][0])
    rng = np.random.default_rng(4)
    episodes = 0
    statuses = set()
    for step in range(steps):
        action = _random_actions(rng, 1)
        out = single.step(action[0])
        v_out = vector.step(action)
        if _assert_same_step(out, v_out, 0, f"step {step}"):
            episodes += 1
            statuses.add(out[4]["status"])
            obs, _ = single.reset()
            for key in obs:
                np.testing.assert_array_equal(obs[key], v_out[0][key][0], err_msg=f"reset after step {step}")
        else:
            assert (single.x, single.y, single.yaw) == pytest.approx(
                (float(vector.x[0]), float(vector.y[0]), float(vector.yaw[0])), abs=1e-9)
    # random driving crashes and times out within 1,000 steps; 10,000 also reach goals
    required = {"crash", "timeout"} | ({"goal"} if steps >= 10_000 else set())
    assert episodes >= steps // 33 and required <= statuses, statuses


@pytest.mark.parametrize("bad", [-1, 9])
def test_the_vector_env_refuses_arcs_outside_the_table(bad):
    env = RoverGridVectorEnv(num_envs=2, terrain_seeds=[0], sensing="oracle", action_type="arcs")
    env.reset(seed=0)
    with pytest.raises(InputError, match="0 … 8"):
        env.step(np.array([0, bad]))
    env.step(np.array([0, 8]))  # both ends of the table are valid


def _uniform_cost_world(cost):
    """Terrain 0's world with no hazard and the same ground-truth cost everywhere."""
    world = get_world(0)
    return dataclasses.replace(world, blocked=np.zeros_like(world.blocked),
                               cost=np.full_like(world.cost, cost))


@pytest.mark.parametrize("batched", [False, True], ids=["single", "vector"])
def test_a_step_over_costly_ground_pays_its_mean_cost(monkeypatch, batched):
    # 0.45 m straight over ground of cost 0.25: path cost 0.45 · (1 + 5 · 0.25) = 1.0125; reward = progress 0.45
    # − 1 · 5 · 0.25 · 0.45 − 0.05 = −0.1625 (worked from the env docstring's reward)
    world = _uniform_cost_world(0.25)
    monkeypatch.setattr(env_base, "get_world", lambda seed, **kwargs: world)
    monkeypatch.setattr(vector_module, "get_world", lambda seed, **kwargs: world)
    options = {"terrain_seed": 0, "start": (0.0, 0.0, 0.0), "goal": (5.0, 0.0)}
    env = (RoverGridVectorEnv(num_envs=1, terrain_seeds=[0], sensing="oracle") if batched
           else RoverGridEnv(terrain_seeds=[0], sensing="oracle"))
    env.reset(seed=0, options=options)
    _, reward, _, _, info = env.step(FULL_AHEAD[None] if batched else FULL_AHEAD)
    assert float(np.ravel(reward)[0]) == pytest.approx(-0.1625, abs=1e-12)
    assert float(np.ravel(info["path_cost"])[0]) == pytest.approx(1.0125, abs=1e-12)
    assert float(np.ravel(info["path_length"])[0]) == pytest.approx(0.45, abs=1e-12)


@pytest.mark.parametrize("v, w, yaw", [(0.9, 0.5, 0.3), (0.6, -0.8, 2.0), (0.3, 0.25, -2.9)])
def test_a_turning_step_follows_the_unicycles_circle(monkeypatch, v, w, yaw):
    # Geometry, not the code's formula: the rover stays on the circle of radius v / ω about its turning centre,
    # turns by ω · dt, and its chord is 2 R sin(ω · dt / 2).
    world = _uniform_cost_world(0.0)
    monkeypatch.setattr(env_base, "get_world", lambda seed, **kwargs: world)
    profile = RoverProfile(max_speed=1.0, max_turn_rate=1.0)
    env = RoverGridEnv(terrain_seeds=[0], sensing="oracle", profile=profile)
    env.reset(seed=0, options={"terrain_seed": 0, "start": (0.5, -0.5, yaw), "goal": (5.0, 5.0)})
    env.step(np.array([2.0 * v - 1.0, w], np.float32))
    radius = v / abs(w)
    side = np.sign(w)
    centre = (0.5 - side * radius * np.sin(yaw), -0.5 + side * radius * np.cos(yaw))
    assert np.hypot(env.x - centre[0], env.y - centre[1]) == pytest.approx(radius, abs=1e-6)
    turned = w * 0.5
    assert math.remainder(env.yaw - yaw - turned, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)
    chord = np.hypot(env.x - 0.5, env.y + 0.5)
    assert chord == pytest.approx(2 * radius * abs(np.sin(turned / 2)), abs=1e-6)


def test_the_dynamics_kernel_on_a_hand_worked_grid():
    # A 4 × 6 grid of 0.5 m cells from (2, -3): x 2 … 5, y -3 … -1 (neither square nor symmetric), and reward weights
    # that are all different, so no swapped index can hide. Four rovers, 0.9 m/s for 0.5 s, samples 0.15 m apart.
    grid = GridSpec((2.0, -3.0), 0.5, (4, 6))
    np.testing.assert_array_equal(grid_parameters(grid), [2.0, -3.0, 0.5, 4.0, 6.0])
    cost = np.full((4, 6), 0.25, np.float32)
    cost[1, 4] = 1.0
    cost[3, 4:] = 0.5
    blocked = np.zeros((4, 6), bool)
    blocked[1, 4] = True
    weights = np.array([1.5, 0.7, 5.0, 0.05, 12.0, 9.0, 0.5])  # progress, cost, path weight, time, crash, goal, radius
    state = np.array([[2.25, -2.75, 0.0, 2.45],  # A: along row 0, cells (0, 0), (0, 1), (0, 1)
                      [3.75, -2.25, 0.0, 1.25],  # B: into the blocked cell (1, 4) at its second sample
                      [2.25, -2.9, -np.pi / 2, 1.9],  # C: out through the bottom edge at its first sample
                      [4.75, -1.25, np.pi, 0.30]])  # D: along the top row to its goal, cells (3, 5), (3, 4), (3, 4)
    goal = np.array([[4.70, -2.75], [5.0, -2.25], [2.25, -1.0], [4.45, -1.25]])
    out = np.zeros((4, 6))
    step_kernel(state, np.array([[0.9, 0.0]] * 4), goal, np.tile(blocked.ravel(), (4, 1)),
                np.tile(cost.ravel(), (4, 1)), grid_parameters(grid), 0.5, weights, out)
    np.testing.assert_allclose(state[:, :2], [[2.70, -2.75], [4.05, -2.25], [2.25, -3.05], [4.30, -1.25]],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(state[:, 3], [2.0, 0.95, 2.05, 0.15], rtol=0, atol=1e-12)
    ds, mean_cost, reward, crashed, off_map, reached = out.T
    np.testing.assert_allclose(ds, [0.45, 0.30, 0.15, 0.45], rtol=0, atol=1e-12)
    np.testing.assert_allclose(mean_cost, [0.25, 0.625, 1.0, 0.5], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(crashed, [0, 1, 0, 0])
    np.testing.assert_array_equal(off_map, [0, 0, 1, 0])
    np.testing.assert_array_equal(reached, [0, 0, 0, 1])
    # progress · 1.5 − 0.7 · 5 · mean cost · ds − 0.05, then −12 on a crash or leaving the map, +9 at the goal
    np.testing.assert_allclose(reward, [0.23125, -12.25625, -12.8, 8.3875], rtol=0, atol=1e-12)


def test_the_dynamics_kernel_leaves_the_map_on_every_side_and_keeps_the_heading_in_one_turn():
    # The hand-worked 4 × 6 grid above: E drives north out through the top edge (row 4 of 4) at its second sample,
    # F west out through the left edge (column −1) at its first; G turns on the spot from 3.0 rad past π, and its
    # heading comes back as the same direction within (−π, π].
    grid = GridSpec((2.0, -3.0), 0.5, (4, 6))
    cost = np.full((4, 6), 0.25, np.float32)
    blocked = np.zeros((4, 6), bool)
    weights = np.array([1.5, 0.7, 5.0, 0.05, 12.0, 9.0, 0.5])
    goal = np.array([[3.25, 5.0], [0.0, -2.75], [4.75, -2.25]])
    state = np.array([[3.25, -1.25, np.pi / 2, 0.0], [2.1, -2.75, np.pi, 0.0], [3.25, -2.25, 3.0, 0.0]])
    state[:, 3] = np.hypot(goal[:, 0] - state[:, 0], goal[:, 1] - state[:, 1])
    out = np.zeros((3, 6))
    step_kernel(state, np.array([[0.9, 0.0], [0.9, 0.0], [0.0, 1.0]]), goal, np.tile(blocked.ravel(), (3, 1)),
                np.tile(cost.ravel(), (3, 1)), grid_parameters(grid), 0.5, weights, out)
    ds, mean_cost, _, crashed, off_map, reached = out.T
    np.testing.assert_array_equal(off_map, [1, 1, 0])
    np.testing.assert_array_equal(crashed, [0, 0, 0])
    np.testing.assert_allclose(ds, [0.30, 0.15, 0.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(mean_cost, [(0.25 + 1.0) / 2, 1.0, 0.25], rtol=0, atol=1e-7)
    np.testing.assert_allclose(state[:2, :2], [[3.25, -0.95], [1.95, -2.75]], rtol=0, atol=1e-12)
    assert state[2, 2] == pytest.approx(3.5 - 2 * np.pi, abs=1e-12) and -np.pi < state[2, 2] <= np.pi
    np.testing.assert_allclose(state[2, :2], [3.25, -2.25], rtol=0, atol=1e-12)


@pytest.mark.parametrize("batched", [False, True], ids=["single", "vector"])
def test_the_schedule_stops_at_exactly_its_distance_and_its_step_count_not_a_step_later(batched):
    env = RoverGridVectorEnv(num_envs=1, terrain_seeds=[0]) if batched else RoverGridEnv(terrain_seeds=[0])
    env.reset(seed=0)
    turn = np.array([-1.0, 1.0], np.float32)  # on the spot: the step adds no distance
    cfg = env.cfg

    def stopped_after(since_m, since_steps):
        if batched:
            env.since_m[0], env.since_steps[0] = since_m, since_steps
        else:
            env.since_scan_m, env.since_scan_steps = since_m, since_steps
        scans = int(np.ravel(env.step(turn[None] if batched else turn)[4]["scans"])[0])
        return scans

    scans = stopped_after(0.0, 0)
    assert stopped_after(cfg.scan_distance, 0) == scans + 1  # exactly the distance: a stop now
    assert stopped_after(np.nextafter(cfg.scan_distance, 0.0), 0) == scans + 1  # just short of it: none
    assert stopped_after(0.0, cfg.scan_every - 1) == scans + 2  # this step is the scan_every-th since the last
    assert stopped_after(0.0, cfg.scan_every - 2) == scans + 2


@pytest.mark.parametrize("batched", [False, True], ids=["single", "vector"])
def test_a_rover_exactly_the_goal_radius_from_its_goal_has_reached_it(batched):
    world = get_world(0)
    x, y = (float(v) for v in world.fine.cell_to_world(*world.free_cells[len(world.free_cells) // 2]))
    env = RoverGridVectorEnv(num_envs=1, terrain_seeds=[0]) if batched else RoverGridEnv(terrain_seeds=[0])
    radius = env.cfg.goal_radius  # 0.5 m: the goal 0.5 m east, and the rover turns on the spot
    env.reset(seed=0, options={"terrain_seed": 0, "start": (x, y, 1.0), "goal": (x + radius, y)})
    turn = np.array([-1.0, 1.0], np.float32)
    _, _, terminated, _, info = env.step(turn[None] if batched else turn)
    assert bool(np.ravel(terminated)[0]) and bool(np.ravel(info["is_success"])[0])
