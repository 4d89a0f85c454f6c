"""The route hint of the rover envs (``guidance="route"``): where a plan on the map so far leads, a little ahead.

Why: a policy sees its crop of the map, 6 m ahead and 4 m to each side, and the bearing of a goal up to 20 m
away. On v1's missions a rock field or a ditch wider than the crop is a local minimum of "go toward the goal":
the shipped v1 policy timed out turning back and forth in a quarter of its held-out episodes. A field rover
splits the job between a global planner on everything it has mapped and a local controller that follows the
plan and keeps clear of what is close. With guidance, the env does the first, replanning with the planner
agent's own planner (Nav2-style inflation of the rover's footprint; unknown ground free, the optimistic
assumption of sense–plan–act) whenever a stop changes the map, and the policy learns the second: it observes the
point ``lookahead`` metres along the plan from the plan's point nearest the rover, as pure pursuit's carrot.
"""

from __future__ import annotations

import math

import numpy as np

from ..costmap import CostMap
from ..planning import PATH_COST_WEIGHT, Inflation, Planner
from ..rover import RoverProfile

#: The values of the envs' ``guidance`` argument.
GUIDANCE = ("none", "route")
#: Metres over the inscribed radius the first plan keeps clear (the planner agent's ``margin``), and the decay
#: of its inflated cost (the planner agent's ``cost_scaling_factor``).
ROUTE_MARGIN = 0.15
ROUTE_COST_SCALING = 20.0


class RouteGuide:
    """One rover's route: planned on a cost map, read as the carrot ``lookahead`` m along it.

    Args:
        profile: the rover (its inscribed and circumscribed radii inflate the map).
        lookahead: metres along the route from its point nearest the rover to the carrot.
        goal_radius: the episode's goal radius; a plan may end at the reachable cell nearest a blocked goal
            within it, less half a cell, as the planner agent's plans do.
    """

    def __init__(self, profile: RoverProfile, lookahead: float, goal_radius: float):
        self.lookahead = float(lookahead)
        self.goal_radius = float(goal_radius)
        self.inflations = [Inflation(inflation_radius=profile.circumscribed_radius + margin,
                                     inscribed_radius=profile.inscribed_radius + margin,
                                     cost_scaling_factor=ROUTE_COST_SCALING) for margin in (ROUTE_MARGIN, 0.0)]
        self.path = np.zeros((0, 2))
        self.along = np.zeros(0)
        self.plans = 0

    def plan(self, cost_map: CostMap, start, goal, unknown: str = "free") -> None:
        """Plan from ``start`` (x, y) to ``goal`` (x, y) on ``cost_map``: with the footprint and a margin, then
        with the bare footprint (a rover already inside the margin), then for a point; where even that finds no
        way, the straight line to the goal."""
        tolerance = max(self.goal_radius - cost_map.grid.resolution / 2.0, 0.0)
        self.plans += 1
        for inflation in (*self.inflations, None):
            result = Planner(cost_map, weight=PATH_COST_WEIGHT, unknown=unknown, inflation=inflation).plan(
                start, goal, smooth=False, goal_tolerance=tolerance)
            if result.success and len(result.path):
                self._set(np.vstack([np.asarray(start, dtype=float)[None, :2], result.path]))
                return
        self._set(np.array([start[:2], goal[:2]], dtype=float))

    def _set(self, path: np.ndarray) -> None:
        self.path = path
        self.along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])

    def features(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """(distance to the carrot / ``lookahead`` clipped to 1, sin and cos of its bearing from the heading)."""
        path = self.path
        if not len(path):
            return 0.0, 0.0, 1.0
        nearest = int(np.argmin(np.hypot(path[:, 0] - x, path[:, 1] - y)))
        s = self.along[nearest] + self.lookahead
        cx, cy = np.interp(s, self.along, path[:, 0]), np.interp(s, self.along, path[:, 1])
        distance = math.hypot(cx - x, cy - y)
        bearing = math.atan2(cy - y, cx - x) - yaw
        return min(distance / self.lookahead, 1.0), math.sin(bearing), math.cos(bearing)
