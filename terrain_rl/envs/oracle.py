"""The yardstick of every agent's path cost: the lowest-cost crash-free path of an episode, on the ground truth.

**The rules, the same for every agent and for the oracle.** The rover is its centre point. It crashes when the
centre enters a *blocked* fine cell of the ground truth (a cell within the rover's inscribed radius of a lethal
one: :attr:`World.blocked`) and leaves the map at the grid's edge. An episode succeeds when the centre comes within
``goal_radius`` of the goal. A path costs ∫ (1 + w · c) ds along it, c the ground-truth cost of the fine cell
under the centre and w = ``PATH_COST_WEIGHT`` (5); the agents accumulate it over their steps' samples, a polyline
is scored by :func:`~terrain_rl.envs.world.path_cost` (samples every half cell).

**The oracle path** (:func:`optimal_path`) is found in two steps: Dijkstra over the fine cells (8-connected,
skimage's ``MCP_Geometric`` on 1 + w · c, blocked cells impassable) from the start to the cheapest cell centre
within ``goal_radius`` of the goal, then string-pulling: a run of cells is replaced by its chord wherever the
chord is crash-free (sampled every quarter cell) and cheaper, which removes the grid's 8-direction zig-zag.

**Why a cost ratio is ≥ 1.** The oracle of an episode (:func:`episode_oracle`) is the cheaper of that path and
every crash-free path an agent drove to the goal on the same episode: all are paths under the rules above, so
no agent's successful path can cost less than it, and ``cost / oracle`` ≥ 1 by construction. How often an agent
found the cheaper path is reported (``by``), and says how close to optimal the search is.
"""

from __future__ import annotations

import math

import numpy as np

from ..planning import PATH_COST_WEIGHT
from .world import World, path_cost

#: How the result tables state the oracle (the experiments quote it under their tables).
ORACLE_RULE = ("the oracle of an episode is its lowest-cost crash-free path on the ground truth (Dijkstra on the "
               "fine cells, string-pulled, or an agent's cheaper crash-free path: terrain_rl/envs/oracle.py), so "
               "cost / oracle is ≥ 1 by construction; the planner (oracle) row is the planner driving on the "
               "ground truth")


def _crash_free(world: World, a, b) -> bool:
    """Does the segment a → b keep the centre out of blocked cells (sampled every quarter cell) and on the map?"""
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    n = max(2, int(math.ceil(length / (world.fine.resolution / 4.0))) + 1)
    t = np.linspace(0.0, 1.0, n)
    return not bool(world.is_blocked(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])).any())


def optimal_path(world: World, start, goal, goal_radius: float, weight: float = PATH_COST_WEIGHT):
    """The oracle path (see the module docstring): ``(path (N, 2), cost, length)``, or None when no crash-free
    path reaches the goal region."""
    from skimage.graph import MCP_Geometric

    grid = world.fine
    per_metre = (1.0 + weight * world.cost.astype(float)) * grid.resolution
    per_metre[world.blocked] = np.inf
    row, col, inside = grid.world_to_cell(start[0], start[1])
    if not inside or world.blocked[int(row), int(col)]:
        return None
    mcp = MCP_Geometric(per_metre, fully_connected=True)
    costs, _ = mcp.find_costs([(int(row), int(col))])
    xs, ys = grid.cell_centers()
    cx, cy = np.meshgrid(xs, ys)
    near_goal = (np.hypot(cx - goal[0], cy - goal[1]) <= goal_radius) & np.isfinite(costs) & ~world.blocked
    if not near_goal.any():
        return None
    target = np.unravel_index(np.argmin(np.where(near_goal, costs, np.inf)), costs.shape)
    cells = np.asarray(mcp.traceback(target))
    px, py = grid.cell_to_world(cells[:, 0], cells[:, 1])
    path = np.column_stack([px, py])
    path[0] = start  # from the rover's own position, in its own (start) cell
    path = _pull_string(world, path, weight)
    cost, length = path_cost(world, path, weight)
    return path, cost, length


def _pull_string(world: World, path: np.ndarray, weight: float) -> np.ndarray:
    """Replace runs of the path by their chord where that is crash-free and cheaper (greedy, farthest first)."""
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        best = i + 1
        for j in range(len(path) - 1, i + 1, -1):
            if not _crash_free(world, path[i], path[j]):
                continue
            chord, _ = path_cost(world, path[[i, j]], weight)
            along, _ = path_cost(world, path[i:j + 1], weight)
            if chord <= along:
                best = j
                break
        out.append(path[best])
        i = best
    return np.asarray(out)


def episode_oracle(planned, driven: dict) -> dict:
    """The oracle of one episode: the cheaper of the planned path (``(path, cost, length)`` or None) and the
    crash-free paths the agents drove to the goal (``{agent: (cost, length)}``). Returns ``{"cost", "length",
    "by"}``, ``by`` naming where it came from (``"plan"`` or the agent), or cost NaN when neither exists."""
    candidates = [("plan", planned[1], planned[2])] if planned is not None else []
    candidates += [(agent, cost, length) for agent, (cost, length) in driven.items()]
    if not candidates:
        return {"cost": math.nan, "length": math.nan, "by": None}
    by, cost, length = min(candidates, key=lambda c: c[1])
    return {"cost": float(cost), "length": float(length), "by": by}
