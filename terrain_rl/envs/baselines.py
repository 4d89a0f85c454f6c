"""Planner baselines that drive the rover envs: replanning on the sensed map, and the oracle on the ground truth.

:class:`PlannerAgent` plans with :class:`~terrain_rl.planning.Planner` (Nav2-style inflation from the rover's
footprint) and follows the path with pure pursuit, emitting the env's own actions (arcs or continuous):

* ``map="sensed"``: replans on the episode's fused sensed map after every LIDAR stop, unknown cells free (the
  optimistic assumption of sense–plan–act; they are rescanned before the rover gets there);
* ``map="oracle"``: plans once on the ground truth at its full resolution.

The inscribed radius is widened by ``margin`` so that pure pursuit, which cuts corners, keeps clear of the
crash cells (exactly the planner's inscribed radius); the follower is the same for both.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..planning import PATH_COST_WEIGHT, Inflation, Planner

MAPS = ("sensed", "oracle")


class PlannerAgent:
    """Plan and follow on a single rover env (:class:`~terrain_rl.envs.RoverGridEnv` or the MuJoCo one).

    Args:
        env: the (unwrapped) env.
        map: "sensed" or "oracle".
        lookahead: pure-pursuit lookahead, m.
        margin: extra inscribed radius, m.
        weight: the planner's cost weight (default the planner's, ``PATH_COST_WEIGHT``).
    """

    def __init__(self, env, map: str = "sensed", lookahead: float = 1.0, margin: float = 0.15,
                 weight: float = PATH_COST_WEIGHT):
        if map not in MAPS:
            raise InputError(f"map must be one of {MAPS}, got {map!r}")
        self.env = env
        self.map = map
        self.lookahead = float(lookahead)
        self.margin = float(margin)
        self.weight = float(weight)
        self.path = None
        self._scans = -1
        self._world = None

    def _inflation(self, margin: float) -> Inflation:
        p = self.env.cfg.profile
        return Inflation(inflation_radius=p.circumscribed_radius + margin, inscribed_radius=p.inscribed_radius + margin)

    def _plan(self) -> None:
        env = self.env
        start, goal = (env.x, env.y), env.goal
        if self.map == "oracle":
            cost_map, unknown = env.world.truth_map, "lethal"
        else:
            cost_map, unknown = env.sensed.cost_map(), "free"
        # with the margin first; a rover already within it (or a sensed map that boxes it in with a false lethal
        # cell) falls back to the plain inscribed radius, then to no inflation
        for inflation in (self._inflation(self.margin), self._inflation(0.0), None):
            result = Planner(cost_map, weight=self.weight, unknown=unknown, inflation=inflation).plan(start, goal)
            if result.success:
                break
        self.path = result.path if result.success and len(result.path) else np.array([goal])

    def act(self, observation=None):
        env = self.env
        scans = -1 if env.sensed is None else env.sensed.scans
        if self.path is None or env.world is not self._world or (self.map == "sensed" and scans != self._scans):
            self._world, self._scans = env.world, scans
            self._plan()
        target = self._target()
        bearing = math.remainder(math.atan2(target[1] - env.y, target[0] - env.x) - env.yaw, 2 * math.pi)
        p = env.cfg.profile
        if env.cfg.action_type == "arcs":
            if abs(bearing) > 0.6:
                return len(env.arcs) - 1 if bearing > 0 else len(env.arcs) - 2
            wanted = max(-1.0, min(1.0, bearing / (env.cfg.dt * p.max_turn_rate)))
            arcs = env.arcs[:-2]
            return int(np.argmin(np.abs(arcs[:, 1] / p.max_turn_rate - wanted)))
        turn = max(-1.0, min(1.0, bearing / (env.cfg.dt * p.max_turn_rate)))
        speed = 1.0 if abs(bearing) < 0.6 else -1.0
        return np.array([speed, turn], dtype=np.float32)

    def _target(self):
        env = self.env
        path = self.path
        d = np.hypot(path[:, 0] - env.x, path[:, 1] - env.y)
        nearest = int(np.argmin(d))
        ahead = np.nonzero(d[nearest:] >= self.lookahead)[0]
        k = nearest + int(ahead[0]) if ahead.size else len(path) - 1
        return path[k]

    def reset(self) -> None:
        self.path = None
        self._world = None
        self._scans = -1
