"""Planner baselines that drive the rover envs: replanning on the sensed map, and the oracle on the ground truth.

:class:`PlannerAgent` plans with :class:`~terrain_rl.planning.Planner` (Nav2-style inflation from the rover's
footprint) and follows the path with pure pursuit, emitting the env's own actions (arcs or continuous):

* ``map="sensed"``: replans on the episode's fused sensed map after every LIDAR stop, unknown cells free (the
  optimistic assumption of sense–plan–act: it may plan through ground it has not seen). With the env's
  ``scan_policy="on_demand"`` it never drives into that ground: before a step that would bring an undecided
  cell within the rover's inscribed radius (where a hazard would be a crash) it turns on the spot instead,
  toward the path, so that the next stop sees the ground first, and plans around what a stop beside it could
  not decide. With ``scan_policy="learned"`` it takes the env's stop action wherever the on-demand rule would
  have stopped, and is guarded as on demand;
* ``map="oracle"``: plans once on the ground truth at its full resolution.

The inscribed radius is widened by ``margin`` so that pure pursuit, which cuts corners, keeps clear of the
crash cells (exactly the planner's inscribed radius); the follower is the same for both.
"""

from __future__ import annotations

import math

import numpy as np

from ..costmap import CostMap
from ..errors import InputError
from ..features.layers import DEFAULT_MIN_POINTS
from ..planning import PATH_COST_WEIGHT, Inflation, Planner
from .base import undecided_ahead

MAPS = ("sensed", "oracle")
#: What the agent does when no plan fits the rover: plan for a point and drive it, or turn on the spot.
FALLBACKS = ("point", "turn")
#: How much longer than a narrow plan the plan with the full margin may be before the narrow one is taken.
DETOUR_RATIO = 1.3
#: A lethal call resting on fewer points than this (the PCA minimum of the map's decision) is tentative while
#: it lies further than :data:`TENTATIVE_REACH` (m) from the rover: planned through as the dearest ground.
TENTATIVE_POINTS = DEFAULT_MIN_POINTS
TENTATIVE_REACH = 1.5


class PlannerAgent:
    """Plan and follow on a single rover env (:class:`~terrain_rl.envs.RoverGridEnv` or the MuJoCo one).

    Args:
        env: the (unwrapped) env.
        map: "sensed" or "oracle".
        lookahead: pure-pursuit lookahead, m.
        margin: extra inscribed radius, m.
        weight: the planner's cost weight (default the planner's, ``PATH_COST_WEIGHT``).
        cost_scaling_factor: 1/m, how fast the inflation cost decays beyond the inscribed radius (Nav2's
            parameter). 20, twice Nav2's default: on 150 validation episodes on demand it cut the sensed planner's
            cost / oracle from 1.18 to 1.15 at the same crash rate (a slower decay keeps it wide of every
            obstacle; the crash radius is the inscribed one either way).
        narrow_margin, detour_ratio: when the plan with ``margin`` is more than ``detour_ratio`` times as long as
            a plan with only ``narrow_margin`` (m) over the inscribed radius, the narrow plan is taken: a gap a
            little wider than the rover is worth a slower, closer pass, not a walk around the whole obstacle (on
            150 validation episodes on demand: cost / oracle 1.146 → 1.136 at the same 2 % crashes; the planner
            on the ground truth 1.117 → 1.108). Default :data:`DETOUR_RATIO`, and never (``math.inf``) on an env
            whose rover is not ``kinematic``: the physics rover slips off a close pass (on the ground truth it
            crashed in 2 of 50 MuJoCo transfer episodes with narrow plans, none without).
        smooth: follow plans shortcut into straight legs (``Planner.plan(smooth=True)``) rather than the
            8-connected cells: on 150 validation episodes on demand the planner on the ground truth drove 1.109 →
            1.076 × the oracle's cost; the sensed one 1.137 → 1.151 over its successes (one more episode reached
            its goal, the long way), the same 3 crashes.
        guard: turn on the spot rather than bring undecided ground within the crash radius (``map="sensed"``);
            default: when the env stops on demand (``scan_policy="on_demand"``, or ``"learned"``, where the agent
            asks for those stops itself), whose stops then decide that ground, and its rover is ``kinematic``. On
            v0's fixed schedule the scanner sees nothing closer than 1.2 m, so a guarded rover would not set off;
            there it plans and drives optimistically, as before. The
            physics rover's scanner rides at the chassis' front face, so a stop sees nothing within about half a
            metre of the bumper, ground the guard waits for a stop to decide: guarded there, 6 of 20 validation
            episodes timed out turning back and forth; unguarded, with the stops on demand, all 20 reached the
            goal.
        tentative_points, tentative_reach: a sensed cell called lethal on fewer than ``tentative_points`` points
            (too few for its own plane; rock flanks and slopes seen edge-on) that lies more than
            ``tentative_reach`` m away is planned through as the dearest passable ground, and lethal again once
            the rover comes within that reach (it plans again there): a weak call far off is not worth a long
            detour before a nearer look. On 100 validation episodes on demand (success / crashes, cost / oracle):
            lunar 100 / 0, 1.168 → 100 / 0, 1.125; field 96 / 4, 1.202 → 97 / 3, 1.171; the saliency
            classifier's maps 99 / 1, 1.146 → 100 / 0, 1.151; one lunar episode's 32 m walk around a rock field
            shrank to 8 m. A 2 m reach: 1.122 / 1.178 / 1.135 with 1 / 4 / 1 crashes; 3 m gained nothing.
            Defaults :data:`TENTATIVE_POINTS` and :data:`TENTATIVE_REACH`; 0 points turns it off, as it is on an
            env whose rover is not ``kinematic`` (not measured on the physics rover).
        fallback: when no plan with the rover's footprint reaches the goal region (every plan may end at the
            nearest cell the rover fits within ``goal_radius`` − half a cell of the goal): ``"point"`` (default)
            plans for a point robot and drives that, straight at the goal if even that fails; ``"turn"`` turns on
            the spot toward the goal until a stop shows a way (on 100 validation episodes on demand no crashes,
            but 2 % (lunar) and 11 % (field) timeouts where ``"point"`` reached 100 % and 96 %).
    """

    def __init__(self, env, map: str = "sensed", lookahead: float = 0.7, margin: float = 0.15,
                 weight: float = PATH_COST_WEIGHT, guard: bool | None = None, cost_scaling_factor: float = 20.0,
                 narrow_margin: float = 0.05, detour_ratio: float | None = None, smooth: bool = True,
                 fallback: str = "point", tentative_points: int | None = None,
                 tentative_reach: float = TENTATIVE_REACH):
        if map not in MAPS:
            raise InputError(f"map must be one of {MAPS}, got {map!r}")
        if fallback not in FALLBACKS:
            raise InputError(f"fallback must be one of {FALLBACKS}, got {fallback!r}")
        self.fallback = fallback
        self.env = env
        self.map = map
        self.lookahead = float(lookahead)
        self.margin = float(margin)
        self.weight = float(weight)
        self.cost_scaling_factor = float(cost_scaling_factor)
        self.narrow_margin = float(narrow_margin)
        if detour_ratio is None:
            detour_ratio = DETOUR_RATIO if getattr(env, "kinematic", True) else math.inf
        self.detour_ratio = float(detour_ratio)
        if tentative_points is None:
            tentative_points = TENTATIVE_POINTS if getattr(env, "kinematic", True) else 0
        if int(tentative_points) != tentative_points or tentative_points < 0:
            raise InputError(f"tentative_points must be a whole number ≥ 0, got {tentative_points!r}")
        if not math.isfinite(tentative_reach) or tentative_reach < 0:
            raise InputError(f"tentative_reach must be a number of metres ≥ 0, got {tentative_reach!r}")
        self.tentative_points, self.tentative_reach = int(tentative_points), float(tentative_reach)
        self._tentative = np.zeros((0, 2))  # centres of the cells the current plan took as tentative
        self.guard = guard
        self.smooth = bool(smooth)
        self.path = None
        self._scans = -1
        self._world = None
        self.held = 0  # steps it turned on the spot instead of entering unseen ground
        self.avoid: set = set()  # map cells a stop beside them left undecided: planned around, at the top cost

    def _inflation(self, margin: float) -> Inflation:
        p = self.env.cfg.profile
        return Inflation(inflation_radius=p.circumscribed_radius + margin, inscribed_radius=p.inscribed_radius + margin,
                         cost_scaling_factor=self.cost_scaling_factor)

    def _plan(self) -> None:
        env = self.env
        start, goal = (env.x, env.y), env.goal
        if self.map == "oracle":
            cost_map, unknown = env.world.truth_map, "lethal"
        else:
            cost_map, unknown = env.sensed.cost_map(), "free"
            if self.avoid:
                rows, cols = (np.array(v) for v in zip(*self.avoid, strict=True))
                # the dearest passable cells, not lethal ones: inflated as lethal they would wall the rover in,
                # since they lie just ahead of it
                passable, cost = cost_map.passable.copy(), cost_map.cost.copy()
                passable[rows, cols], cost[rows, cols] = 1.0, 1.0
                cost_map = CostMap(cost_map.grid, {"cost": cost, "passable": passable}, cost_map.metadata)
            cost_map = self._tentative_map(cost_map)
        # with the margin first; a rover already within it (or a sensed map that boxes it in with a false lethal
        # cell) falls back to the plain inscribed radius, then (sensed) to a map where the lethal cells that wall
        # in its start are only the dearest ground, and only then (fallback "point") to a plan without the
        # footprint. Each may end short of a goal the rover does not fit beside, at the nearest cell it fits within
        # the goal radius (the episode ends there): a goal by a rock is reached from its free side
        tolerance = max(env.cfg.goal_radius - cost_map.grid.resolution / 2.0, 0.0)
        attempts = [(cost_map, self._inflation(self.margin)), (cost_map, self._inflation(0.0))]
        if self.map == "sensed":
            attempts.append((self._start_freed(cost_map), self._inflation(0.0)))
        if self.fallback == "point":
            attempts.append((cost_map, None))
        for planning_map, inflation in attempts:
            result = Planner(planning_map, weight=self.weight, unknown=unknown, inflation=inflation).plan(
                start, goal, smooth=self.smooth, goal_tolerance=tolerance)
            if result.success:
                break
        if result.success and inflation is attempts[0][1] and self.narrow_margin < self.margin:
            narrow = Planner(cost_map, weight=self.weight, unknown=unknown,
                             inflation=self._inflation(self.narrow_margin)).plan(
                start, goal, smooth=self.smooth, goal_tolerance=tolerance)
            if narrow.success and result.length > self.detour_ratio * narrow.length:
                result = narrow
        if result.success and len(result.path):
            self.path = result.path
        else:
            self.path = np.array([goal]) if self.fallback == "point" else np.zeros((0, 2))

    def _tentative_map(self, cost_map: CostMap) -> CostMap:
        """``cost_map`` with the tentative lethal cells (see ``tentative_points``) made the dearest passable
        ground; their centres are kept, so the agent plans again once it comes within reach of one."""
        self._tentative = np.zeros((0, 2))
        if not self.tentative_points:
            return cost_map
        env = self.env
        count = env.sensed.terrain_map.count.reshape(cost_map.grid.shape)
        rows, cols = np.nonzero((cost_map.passable == 0) & (count > 0) & (count < self.tentative_points))
        xs, ys = cost_map.grid.cell_centers()
        far = np.hypot(xs[cols] - env.x, ys[rows] - env.y) > self.tentative_reach
        if not far.any():
            return cost_map
        rows, cols = rows[far], cols[far]
        self._tentative = np.column_stack([xs[cols], ys[rows]])
        passable, cost = cost_map.passable.copy(), cost_map.cost.copy()
        passable[rows, cols], cost[rows, cols] = 1.0, 1.0
        return CostMap(cost_map.grid, {"cost": cost, "passable": passable}, cost_map.metadata)

    def _start_freed(self, cost_map: CostMap) -> CostMap:
        """``cost_map`` with the lethal cells within the inflated radius of the rover's centre made the dearest
        passable ground: the rover stands beside them already, and a plan must be able to lead it away."""
        env = self.env
        p = env.cfg.profile
        xs, ys = cost_map.grid.cell_centers()
        cx, cy = np.meshgrid(xs, ys)
        near = (np.hypot(cx - env.x, cy - env.y) <= p.circumscribed_radius + self.margin) & (cost_map.passable == 0)
        passable, cost = cost_map.passable.copy(), cost_map.cost.copy()
        passable[near], cost[near] = 1.0, 1.0
        return CostMap(cost_map.grid, {"cost": cost, "passable": passable}, cost_map.metadata)

    def act(self, observation=None):
        env = self.env
        scans = -1 if env.sensed is None else env.sensed.scans
        near_tentative = len(self._tentative) and bool(np.any(
            np.hypot(self._tentative[:, 0] - env.x, self._tentative[:, 1] - env.y) <= self.tentative_reach))
        if self.path is None or env.world is not self._world or (self.map == "sensed" and scans != self._scans) \
                or near_tentative:
            self._world, self._scans = env.world, scans
            self._plan()
        if self.map == "sensed" and env.sensed is not None and getattr(env, "scan_action", None) is not None \
                and undecided_ahead(env.cfg, env.sensed, (env.x, env.y, env.yaw), env.scan_pose):
            return env.scan_action  # the stop the on-demand rule would make here, asked for
        if not len(self.path):  # no plan the rover fits: it turns toward the goal until a stop shows a way
            return self._turn(self._bearing(env.goal))
        bearing = self._bearing(self._target())
        p = env.cfg.profile
        if self.map == "sensed" and self._guarded() and env.sensed is not None and self._enters_unseen(bearing):
            self.held += 1
            self._plan()  # around what it just added to avoid: those cells become passable, so a plan still exists
            return self._turn(self._bearing(self._target()))
        if env.cfg.action_type == "arcs":
            if abs(bearing) > 0.6:
                return len(env.arcs) - 1 if bearing > 0 else len(env.arcs) - 2
            wanted = max(-1.0, min(1.0, bearing / (env.cfg.dt * p.max_turn_rate)))
            arcs = env.arcs[:-2]
            return int(np.argmin(np.abs(arcs[:, 1] / p.max_turn_rate - wanted)))
        turn = max(-1.0, min(1.0, bearing / (env.cfg.dt * p.max_turn_rate)))
        speed = 1.0 if abs(bearing) < 0.6 else -1.0
        return np.array([speed, turn], dtype=np.float32)

    def _guarded(self) -> bool:
        """Does the agent hold rather than bring undecided ground within its crash radius (see ``guard``)?"""
        if self.guard is not None:
            return bool(self.guard)
        return self.env.cfg.scan_policy in ("on_demand", "learned") and self.env.kinematic

    def _bearing(self, point) -> float:
        """The angle (rad, −π … π) from the rover's heading to ``point``."""
        env = self.env
        return math.remainder(math.atan2(point[1] - env.y, point[0] - env.x) - env.yaw, 2 * math.pi)

    def _turn(self, bearing: float):
        """The env's action for a turn on the spot toward ``bearing`` (rad from the heading)."""
        turn = 1.0 if bearing >= 0 else -1.0
        if self.env.cfg.action_type == "arcs":
            return len(self.env.arcs) - 1 if turn > 0 else len(self.env.arcs) - 2
        return np.array([-1.0, turn], dtype=np.float32)

    def _enters_unseen(self, bearing: float) -> bool:
        """Would driving toward ``bearing`` this step bring an undecided cell ahead of the bumper within the
        inscribed radius of the rover's centre? Such cells join ``avoid`` (the last stop, here, could not
        decide them: occluded, or a shadow), and the path is planned again around them."""
        env = self.env
        p, sensed = env.cfg.profile, env.sensed
        turn = max(-1.0, min(1.0, bearing / (env.cfg.dt * p.max_turn_rate))) * p.max_turn_rate * env.cfg.dt
        reach = p.max_speed * env.cfg.dt
        heading = env.yaw + turn / 2.0
        grid = sensed.grid
        xs, ys = grid.cell_centers()
        span = reach + p.inscribed_radius + grid.resolution
        cols = np.nonzero(np.abs(xs - env.x) <= span)[0]
        rows = np.nonzero(np.abs(ys - env.y) <= span)[0]
        cx, cy = np.meshgrid(xs[cols], ys[rows])
        nx, ny = env.x + reach * math.cos(heading), env.y + reach * math.sin(heading)
        along = (cx - env.x) * math.cos(heading) + (cy - env.y) * math.sin(heading)
        disc = np.hypot(cx - nx, cy - ny) <= p.inscribed_radius
        undecided = disc & (along >= p.length / 2.0) & ~np.isfinite(sensed.passable[np.ix_(rows, cols)])
        if not undecided.any():
            return False
        r, c = np.nonzero(undecided)
        self.avoid.update(zip(rows[r].tolist(), cols[c].tolist(), strict=True))
        return True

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
        self._tentative = np.zeros((0, 2))
        self._world = None
        self._scans = -1
        self.held = 0
        self.avoid = set()
