"""One rover dynamics for ``RoverGrid-v0`` and its batched env: a step of N rovers on their ground truth.

A step holds the command (v, ω) for ``dt`` seconds on the unicycle's exact arc and samples the ground truth at
``SUBSTEPS`` points along it. A rover stops at the first sample that leaves the map (``off_map``) or whose fine
cell is blocked, i.e. within the inscribed radius of a lethal cell (``crash``); the step's length is
|v| · dt / SUBSTEPS per sample taken, its mean cost the ground-truth cost over those samples (1 off the map).

Reward (the env docstring's): progress toward the goal, minus ``cost_penalty`` × ``weight`` × mean cost × length,
minus ``time_penalty``; ``−crash_penalty`` on a crash or leaving the map, ``+goal_reward`` on reaching the goal
(within ``goal_radius``) without either. The single env calls this with one rover, the batched env with N, so the
two cannot drift apart.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Samples of the ground truth along each step's arc (crash test and cost).
SUBSTEPS = 3

#: Turn rates below this (rad/s) drive straight: v / ω would lose its digits.
STRAIGHT_TURN_RATE = 1e-9


#: Columns of the state array: position, heading and the distance to the goal.
X, Y, YAW, DISTANCE = range(4)
#: Columns of the step's outcome array.
DS, MEAN_COST, REWARD, CRASHED, OFF_MAP, REACHED = range(6)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def step_kernel(state, command, goal, blocked, cost, grid, dt, weights, out):
    """Advance every rover's ``state`` (N, 4: x, y, yaw, distance to the goal) in place under ``command``
    (N, 2: v, ω) toward ``goal`` (N, 2); write (length, mean cost, reward, crashed, off map, reached) into ``out``
    (N, 6). ``blocked`` and ``cost`` are (N, rows · cols), flat per rover; ``grid`` = (x0, y0, resolution, rows,
    cols); ``weights`` = (progress_reward, cost_penalty, path_cost_weight, time_penalty, crash_penalty,
    goal_reward, goal_radius)."""
    x0, y0, resolution = grid[0], grid[1], grid[2]
    rows, cols = int(grid[3]), int(grid[4])
    inv = 1.0 / resolution
    h = dt / SUBSTEPS
    for i in range(state.shape[0]):
        vi, wi = command[i, 0], command[i, 1]
        xi, yi, yawi = state[i, X], state[i, Y], state[i, YAW]
        turning = abs(wi) > STRAIGHT_TURN_RATE
        nx, ny, th = xi, yi, yawi
        total = 0.0
        samples = 0
        crashed = False
        off_map = False
        for k in range(1, SUBSTEPS + 1):
            t = h * k
            if turning:
                th = yawi + wi * t
                nx = xi + vi / wi * (math.sin(th) - math.sin(yawi))
                ny = yi - vi / wi * (math.cos(th) - math.cos(yawi))
            else:
                nx = xi + vi * t * math.cos(yawi)
                ny = yi + vi * t * math.sin(yawi)
            samples += 1
            r = math.floor((ny - y0) * inv)
            c = math.floor((nx - x0) * inv)
            if not (0 <= r < rows and 0 <= c < cols):
                off_map = True
                total += 1.0
                break
            cell = r * cols + c
            total += cost[i, cell]
            if blocked[i, cell]:
                crashed = True
                break
        ds = abs(vi) * h * samples
        mean_cost = total / samples
        distance = math.hypot(goal[i, 0] - nx, goal[i, 1] - ny)
        failed = crashed or off_map
        reached = distance <= weights[6] and not failed
        reward = weights[0] * (state[i, DISTANCE] - distance)
        reward -= weights[1] * weights[2] * mean_cost * ds + weights[3]
        if failed:
            reward -= weights[4]
        elif reached:
            reward += weights[5]
        state[i, X] = nx
        state[i, Y] = ny
        state[i, YAW] = math.atan2(math.sin(th), math.cos(th)) if abs(th) > math.pi else th
        state[i, DISTANCE] = distance
        out[i, DS] = ds
        out[i, MEAN_COST] = mean_cost
        out[i, REWARD] = reward
        out[i, CRASHED] = crashed
        out[i, OFF_MAP] = off_map
        out[i, REACHED] = reached


def reward_weights(cfg, path_cost_weight: float) -> np.ndarray:
    """The reward and goal parameters of a :class:`~terrain_rl.envs.base.RoverConfig`, in kernel order."""
    return np.array([cfg.progress_reward, cfg.cost_penalty, path_cost_weight, cfg.time_penalty, cfg.crash_penalty,
                     cfg.goal_reward, cfg.goal_radius], dtype=np.float64)


def grid_parameters(grid) -> np.ndarray:
    """(x0, y0, resolution, rows, cols) of a GridSpec, in kernel order."""
    return np.array([grid.origin[0], grid.origin[1], grid.resolution, grid.rows, grid.cols], dtype=np.float64)
