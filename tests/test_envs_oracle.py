"""The oracle path: crash-free under the agents' rules, into the goal region, no dearer than the ground-truth
planner's own plan, and the reference that makes every agent's cost / oracle ≥ 1."""

from __future__ import annotations

import math

import numpy as np
import pytest

from terrain_rl.envs import RoverGridEnv
from terrain_rl.envs.baselines import PlannerAgent
from terrain_rl.envs.oracle import episode_oracle, optimal_path
from terrain_rl.envs.world import path_cost


@pytest.fixture(scope="module")
def episodes():
    env = RoverGridEnv(terrain_seeds="heldout", action_type="arcs")
    out = []
    for k in range(6):
        env.reset(seed=k)
        out.append((env.world, (env.x, env.y), tuple(env.goal), env.cfg.goal_radius, env))
    return out


def _dense(path, step):
    """The polyline sampled every ``step`` metres (both ends included)."""
    points = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, math.ceil(math.hypot(*(b - a)) / step))
        points.extend(a + (b - a) * t for t in np.arange(1, n + 1) / n)
    return np.asarray(points)


def test_the_oracle_path_keeps_the_rules_and_reaches_the_goal_region(episodes):
    for world, start, goal, radius, _ in episodes:
        path, cost, length = optimal_path(world, start, goal, radius)
        assert tuple(path[0]) == pytest.approx(start)
        assert math.hypot(path[-1][0] - goal[0], path[-1][1] - goal[1]) <= radius + 1e-9
        samples = _dense(path, world.fine.resolution / 8)
        assert not world.is_blocked(samples[:, 0], samples[:, 1]).any()  # never a blocked cell, never off the map
        assert (cost, length) == pytest.approx(path_cost(world, path))
        # no path to the region is shorter than the straight line to its edge, or cheaper than 1 per metre
        assert cost >= length >= math.hypot(goal[0] - start[0], goal[1] - start[1]) - radius - 1e-9


def test_the_oracle_path_is_no_dearer_than_the_ground_truth_planners_plan(episodes):
    env = episodes[0][4]
    for k in range(len(episodes)):
        env.reset(seed=k)
        world, start, goal, radius = env.world, (env.x, env.y), tuple(env.goal), env.cfg.goal_radius
        _, cost, _ = optimal_path(world, start, goal, radius)
        planner = PlannerAgent(env, "oracle")
        planner.reset()
        planner.act()  # plans once, on the ground truth, with its inflation
        plan = np.vstack([start, planner.path])
        reach = next(i for i, p in enumerate(plan) if math.hypot(p[0] - goal[0], p[1] - goal[1]) <= radius)
        planned, _ = path_cost(world, plan[:reach + 1])
        assert cost <= planned + 1e-9


def test_episode_oracle_takes_the_cheapest_crash_free_path():
    plan = (np.zeros((2, 2)), 7.0, 6.0)
    assert episode_oracle(plan, {"policy": (7.5, 7.5)}) == {"cost": 7.0, "length": 6.0, "by": "plan"}
    assert episode_oracle(plan, {"policy": (6.5, 6.5)})["by"] == "policy"
    assert math.isnan(episode_oracle(None, {})["cost"])
    assert episode_oracle(None, {"policy": (6.5, 6.5)})["cost"] == 6.5
