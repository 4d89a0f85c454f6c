"""The route hint (``guidance="route"``): the carrot of a plan on the map so far, against hand-worked scenes, and
in the envs (the upstream checkers, a replan at every stop, bad input; the batched env equal to the single one
is tests/test_envs_v1.py's)."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from terrain_rl.costmap import CostMap
from terrain_rl.envs import GRID_V1_ID, RoverGridV1Env, make_vector_env
from terrain_rl.envs.route import RouteGuide
from terrain_rl.errors import InputError
from terrain_rl.grid import GridSpec
from terrain_rl.rover import K10

RES = 0.25


def open_map(rows=40, cols=40, walls=()):
    """A free map of ``rows × cols`` cells of 0.25 m from (0, 0), with lethal cells at ``walls`` (row, col)."""
    grid = GridSpec(origin=(0.0, 0.0), resolution=RES, shape=(rows, cols))
    cost = np.zeros((rows, cols), np.float32)
    passable = np.ones((rows, cols), np.float32)
    for r, c in walls:
        cost[r, c], passable[r, c] = 1.0, 0.0
    return CostMap(grid, {"cost": cost, "passable": passable})


def centre(cell: int) -> float:
    return (cell + 0.5) * RES


def guide(lookahead=2.0):
    return RouteGuide(K10, lookahead=lookahead, goal_radius=0.5)


def test_on_open_ground_the_carrot_is_lookahead_metres_toward_the_goal():
    route = guide()
    start, goal = (centre(4), centre(20)), (centre(32), centre(20))
    route.plan(open_map(), start, goal)
    # the carrot is 2 m down the row: straight ahead of a rover facing +x, on its right when it faces +y
    assert route.features(*start, 0.0) == pytest.approx((1.0, 0.0, 1.0), abs=1e-9)
    assert route.features(*start, math.pi / 2) == pytest.approx((1.0, -1.0, 0.0), abs=1e-9)
    # halfway along, 1.5 m short of the last point: the carrot is the plan's end, 1.5 m ahead of the rover
    near_end = (centre(32) - 1.5, centre(20))
    d = math.hypot(route.path[-1, 0] - near_end[0], route.path[-1, 1] - near_end[1])
    assert route.features(*near_end, 0.0) == pytest.approx((d / 2.0, 0.0, 1.0), abs=1e-9)


def test_the_carrot_is_measured_along_the_route_from_its_point_nearest_the_rover():
    route = guide(lookahead=1.0)
    start, goal = (centre(4), centre(20)), (centre(32), centre(20))
    route.plan(open_map(), start, goal)
    # a rover 0.5 m to the left of the route's point at x = 3.125: its carrot is 1 m further along, at x = 4.125
    x, y = centre(12), centre(20) + 0.5
    expected = math.atan2(-0.5, 1.0)
    assert route.features(x, y, 0.0) == pytest.approx(
        (min(math.hypot(1.0, 0.5), 1.0), math.sin(expected), math.cos(expected)), abs=1e-9)


def test_the_route_goes_round_a_wall_the_goal_lies_behind():
    # a wall across x = 4 m from y = 0 to 7 m, open above: the goal straight ahead lies behind it
    wall = [(r, 16) for r in range(0, 28)]
    cost_map = open_map(walls=wall)
    route = guide()
    start, goal = (centre(8), centre(12)), (centre(28), centre(12))
    route.plan(cost_map, start, goal)
    _, sin_b, cos_b = route.features(*start, 0.0)
    assert sin_b > 0.5  # to the left (up, toward the wall's open end), not at the goal straight ahead
    # the route passes the wall's end with the rover's inscribed radius clear of every wall cell
    wall_xy = np.array([(centre(c), centre(r)) for r, c in wall])
    gaps = np.hypot(route.path[:, None, 0] - wall_xy[None, :, 0], route.path[:, None, 1] - wall_xy[None, :, 1])
    assert gaps.min() >= K10.inscribed_radius
    assert route.path[:, 1].max() > centre(27)  # it goes over the wall's top


def test_a_goal_walled_off_leaves_the_straight_line_to_it():
    ring = [(r, c) for r in range(16, 25) for c in range(24, 33) if r in (16, 24) or c in (24, 32)]
    route = guide()
    start, goal = (centre(8), centre(20)), (centre(28), centre(20))
    route.plan(open_map(walls=ring), start, goal)
    np.testing.assert_allclose(route.path, [start, goal])
    assert route.features(*start, 0.0) == pytest.approx((1.0, 0.0, 1.0), abs=1e-9)


def test_a_rover_inside_the_margin_still_gets_a_route_with_its_footprint():
    # rock A 0.5 m beside the start: inside the 0.15 m margin over the 0.45 m inscribed radius, outside the bare
    # radius; rock B 0.25 m off the straight line to the goal, which a point would graze
    rock_a = (20 + int(math.ceil((K10.inscribed_radius + 0.05) / RES)), 8)
    rock_b = (21, 20)
    route = guide()
    start, goal = (centre(8), centre(20)), (centre(32), centre(20))
    route.plan(open_map(walls=[rock_a, rock_b]), start, goal)
    assert route.path[-1] == pytest.approx(goal)
    clearance = np.hypot(route.path[1:, 0] - centre(rock_b[1]), route.path[1:, 1] - centre(rock_b[0]))
    assert clearance.min() >= K10.inscribed_radius  # the footprint's plan, not a point's


def test_route_guided_v1_passes_gymnasiums_and_stable_baselines3s_checkers():
    env = gym.make(GRID_V1_ID, terrain_seeds=[0, 1], guidance="route")
    assert env.observation_space["route"] == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(GRID_V1_ID, terrain_seeds=[0, 1], guidance="route"), warn=False)
    assert "route" not in gym.make(GRID_V1_ID).observation_space.spaces  # v1's own spaces are unchanged


def test_the_route_is_planned_again_at_every_stop_on_the_sensed_map():
    env = RoverGridV1Env(terrain_seeds=[0, 1], guidance="route", action_type="arcs", max_steps=60)
    env.reset(seed=3)
    assert env.route.plans == env.sensed.scans == 1
    routes = {env.route.path.tobytes()}
    for _ in range(40):
        _, _, terminated, truncated, _ = env.step(3)  # straight ahead at full speed
        assert env.route.plans == env.sensed.scans
        routes.add(env.route.path.tobytes())
        if terminated or truncated:
            break
    assert env.sensed.scans > 2 and len(routes) > 2  # each stop's map gave its own route


def test_with_the_ground_truth_the_route_is_planned_once_on_it():
    env = RoverGridV1Env(terrain_seeds=[0], guidance="route", sensing="oracle")
    observation, _ = env.reset(seed=0)
    assert env.route.plans == 1
    assert observation["route"] == pytest.approx(env.route.features(env.x, env.y, env.yaw))
    truth = env.world.truth_map
    rows, cols, inside = truth.grid.world_to_cell(env.route.path[1:, 0], env.route.path[1:, 1])
    assert inside.all() and (truth.passable[rows, cols] == 1).all()  # through ground-truth free cells only


def test_a_bad_guidance_or_route_lookahead_is_refused_by_name():
    with pytest.raises(InputError, match=r"guidance must be one of \('none', 'route'\), got 'path'"):
        RoverGridV1Env(guidance="path")
    with pytest.raises(InputError, match="route_lookahead must be a positive number"):
        make_vector_env(GRID_V1_ID, 2, guidance="route", route_lookahead=0)
