"""``TerrainRL/RoverGrid-v0`` and ``-v1``: a unicycle rover on procedural terrain, seeing the sensed cost map."""

from __future__ import annotations

import numpy as np

from ..planning import PATH_COST_WEIGHT
from .base import RoverConfigV1, RoverEnvBase
from .dynamics import CRASHED, DS, MEAN_COST, OFF_MAP, REACHED, REWARD, grid_parameters, reward_weights, step_kernel


class RoverGridEnv(RoverEnvBase):
    """Drive a rover to a goal across procedurally generated terrain, seeing only what its tilting LIDAR saw.

    ## Description
    A K10-like rover (a unicycle with bounded speed and turn rate; footprint and clearance from its
    :class:`~terrain_rl.rover.RoverProfile`) starts at a random free pose of a terrain drawn from
    ``terrain_seeds`` and must reach a goal 4 … 7 m away. It senses as the paper's rover does: at every stop
    (each ``scan_every`` steps or ``scan_distance`` metres, and at the start) it takes a simulated SICK LMS200
    tilting scan, the real pipeline (``to_points`` → world frame → ``build_costmap``) turns it into a cost map,
    and that is fused into the episode's sensed map. Between stops a step is pure numpy.

    ## Action space
    ``action_type="continuous"`` (default): ``Box(-1, 1, (2,), float32)``, speed (−1 → 0, 1 → ``max_speed``)
    and turn rate (±1 → ±``max_turn_rate``). ``action_type="arcs"``: ``Discrete(9)``, seven arcs at full speed
    with turn rates −1 … 1 × ``max_turn_rate`` and two turns on the spot. Each action holds for ``dt`` s. With
    ``scan_policy="learned"`` (arcs only): ``Discrete(10)``, action 9 the stop: the rover stands still for the step
    and takes a LIDAR scan at its end, and no other stop is made after the reset's.

    ## Observation space
    ``Dict``:

    * ``"map"``: ``Box(0, 255, (3, crop_size, crop_size), uint8)``, an egocentric crop of the sensed map rotated
      to the rover's heading (row 0 farthest ahead, column 0 on the left, the rover ``crop_back`` rows from the
      bottom; ``map_resolution`` m per cell). Channels: cost (0 … 255; 255 lethal), lethal (255 or 0), unknown
      (255 where never seen). Off the map reads lethal. Unknown is a channel, so no NaN ever appears;
    * ``"goal"``: ``Box(-1, 1, (3,), float32)``, min(distance / 10 m, 1), sin and cos of the goal's bearing;
    * ``"speed"``: ``Box(-1, 1, (2,), float32)``, the last speed and turn rate over their limits;
    * ``"route"``, only with ``guidance="route"``: ``Box(-1, 1, (3,), float32)``, the route hint: min(distance /
      ``route_lookahead``, 1), sin and cos of the bearing of the point ``route_lookahead`` m along a plan from
      the plan's point nearest the rover. The plan is the planner agent's planner (the rover's footprint
      inflated, unknown ground free) on the sensed map, made again after every stop
      (:class:`~terrain_rl.envs.route.RouteGuide`); with ``sensing="oracle"``, on the ground truth once.

    With ``sensing="oracle"`` the crop is of the ground truth (pooled onto the map grid), for ablations.

    ## Rewards
    ``progress_reward`` × the decrease of the distance to the goal, minus ``cost_penalty`` × w × the mean
    ground-truth cost (0 … 1) under the step × its length (the planner's per-metre cost ``1 + w cost`` less the
    length, w the planner's default ``PATH_COST_WEIGHT``, 5), minus ``time_penalty`` per step; ``+goal_reward`` on
    reaching the goal, ``−crash_penalty`` on a crash.

    ## Episode end
    Terminated when the rover is within ``goal_radius`` of the goal (``info["status"] == "goal"``) or crashes:
    its centre enters a cell within the inscribed radius of a ground-truth lethal cell (a rock, a ditch, a belly
    or slope hazard: ``"crash"``), or leaves the map (``"off_map"``). Truncated after ``max_steps`` steps
    (``"timeout"``). ``info`` also carries ``is_success``, ``path_cost`` (∫ (1 + w cost) ds on the ground
    truth), ``path_length``, ``steps``, ``scans``, ``terrain_seed`` and ``shielded`` (arcs the shield replaced).

    ## Arguments
    ``terrain_seeds`` ("train", "heldout" or a list of ints), ``preset`` ("lunar", "field", "office"),
    ``size_m`` (16), ``resolution`` (0.125 m ground truth), ``map_resolution`` (0.25 m), ``crop_size`` (32),
    ``crop_back`` (8), ``sensing`` ("lidar" or "oracle"), ``scan_every`` (8), ``scan_distance`` (2 m),
    ``scan_policy`` ("schedule"; "on_demand": a stop whenever the ground ahead is undecided, see v1; "learned":
    only where the policy takes the stop action), ``lookahead`` (1.5 m, the on-demand corridor), ``scan_plan`` (a
    :class:`~terrain_rl.rangeimage.ScanPlan`; default ``envs.sensing.ENV_SCAN_PLAN``, on demand or learned
    ``NEAR_SCAN_PLAN``),
    ``cost_method`` (the sensed map's decision: "thresholds", the world map's default; "saliency", the shipped
    cell classifier, or the path of a saved cell model ``.npz``, either keeping the world map's step and slope
    limits lethal whatever it says; or a cost method object, used as it is), ``action_type``,
    ``dt`` (0.5 s), ``max_steps`` (120),
    ``goal_distance`` ((4, 7) m), ``goal_radius`` (0.5 m), ``profile`` (K10), the reward weights above,
    ``guidance`` ("none", or "route" for the ``"route"`` observation), ``route_lookahead`` (2 m), ``shield``
    (False; True puts every arc through :class:`~terrain_rl.envs.shield.ArcShield` on the sensed map before it is
    driven: an arc that would bring the rover within its inscribed radius + ``shield_margin`` (0.05 m) of a lethal
    map cell, and nearer than it is, becomes the safe arc nearest in turn rate; needs ``action_type="arcs"`` and
    ``sensing="lidar"``; ``info["shielded"]`` counts the episode's replaced arcs), and
    ``render_mode`` (None or "rgb_array": the ground truth and the sensed map side by side, with the rover, its
    path and the goal). ``reset(options={"terrain_seed": s, "start": (x, y, yaw), "goal": (x, y)})`` pins an
    episode.

    ## Seeding
    ``reset(seed=s)`` seeds everything random (terrain choice, start, goal, scanner noise): the same seed gives
    the same episode.
    """

    env_name = "TerrainRL/RoverGrid-v0"

    def __init__(self, render_mode: str | None = None, **kwargs):
        super().__init__(render_mode=render_mode, **kwargs)
        self._weights = reward_weights(self.cfg, PATH_COST_WEIGHT)
        # one rover's rows of the shared dynamics' arrays, kept between steps
        self._state, self._out = np.zeros((1, 4)), np.zeros((1, 6))
        self._command_row, self._goal_row = np.zeros((1, 2)), np.zeros((1, 2))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._new_episode(options)
        world = self.world
        self._blocked_rows, self._cost_rows = world.blocked.reshape(1, -1), world.cost.reshape(1, -1)
        self._grid = grid_parameters(world.fine)
        self._goal_row[0] = self.goal
        return self._observation(), self._info()

    def step(self, action):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        v, w = self._command(action)
        state, out = self._state, self._out
        state[0] = self.x, self.y, self.yaw, self._distance
        self._command_row[0] = v, w
        step_kernel(state, self._command_row, self._goal_row, self._blocked_rows, self._cost_rows, self._grid,
                    self.cfg.dt, self._weights, out)
        crashed, off_map, reached = bool(out[0, CRASHED]), bool(out[0, OFF_MAP]), bool(out[0, REACHED])
        ds, mean_cost = float(out[0, DS]), float(out[0, MEAN_COST])
        self.x, self.y, self.yaw, self._distance = (float(value) for value in state[0])
        self.v, self.omega = v, w
        self.steps += 1
        self.path_cost += ds * (1.0 + PATH_COST_WEIGHT * mean_cost)
        self.path_length += ds
        self.path.append((self.x, self.y))
        self.since_scan_steps += 1
        self.since_scan_m += ds
        terminated = crashed or off_map or reached
        truncated = not terminated and self.steps >= self.cfg.max_steps
        if off_map:
            self.status = "off_map"
        elif crashed:
            self.status = "crash"
        elif reached:
            self.status = "goal"
        elif truncated:
            self.status = "timeout"
        if not terminated:
            self._sense()
        return self._observation(), float(out[0, REWARD]), terminated, truncated, self._info()


class RoverGridV1Env(RoverGridEnv):
    """``TerrainRL/RoverGrid-v1``: :class:`RoverGridEnv` on a realistic task, longer missions on larger terrains
    of both outdoor presets, the rover scanning whenever the ground ahead is unknown.

    Action space, observation space, rewards, episode end and seeding are v0's (see :class:`RoverGridEnv`); the
    arguments are v0's with these defaults changed:

    * ``size_m`` 32 (v0: 16): a 32 m × 32 m terrain, 256 × 256 cells of ground truth, a 128 × 128 map;
    * ``preset`` ``"mixed"`` (v0: ``"lunar"``): terrain seed s is lunar when s is even, field when odd
      (:func:`~terrain_rl.envs.world.preset_for`), so every seed set holds rocks, craters and mounds, and slopes,
      rough patches, vegetation, a ditch, a cliff edge, wires and branches;
    * ``goal_distance`` (8, 20) m (v0: (4, 7));
    * ``max_steps`` 300 (v0: 120): 20 m at full speed takes 45 steps;
    * ``scan_policy`` ``"on_demand"`` (v0: ``"schedule"``): the rover stops to scan whenever undecided cells lie
      in the corridor its front sweeps over the next ``lookahead`` m, with the near scan plan down to the mount's
      −75° (``envs.sensing.NEAR_SCAN_PLAN``), so it never drives onto ground no scan has seen.

    ## Version history
    * v1 (this): the task above. A v0 policy runs here unchanged (same spaces); its figures are not v0's.
      ``guidance="route"`` (2026-12-24) adds the route hint to the observation; the default, ``"none"``,
      leaves v1's spaces, dynamics and figures as they were, so no new version. ``shield=True`` (2026-12-25)
      drives every arc through the arc shield; the default, False, leaves v1 as it was. ``scan_policy="learned"``
      (2026-12-25) makes the stops an action of the policy (action 9, the rover standing still for a step)
      instead of the on-demand rule; the default stays ``"on_demand"``.
    * v0: missions of 4 … 7 m on 16 m lunar terrains, a scan every 8 steps or 2 m. Kept unchanged so that
      published v0 figures reproduce.
    """

    env_name = "TerrainRL/RoverGrid-v1"
    config_class = RoverConfigV1
