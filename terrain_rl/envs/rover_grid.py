"""``TerrainRL/RoverGrid-v0``: a unicycle rover on procedural terrain, seeing the sensed cost map."""

from __future__ import annotations

import math

from .base import RoverEnvBase

#: Samples of the ground truth along each step's arc (crash test and cost).
SUBSTEPS = 3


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
    with turn rates −1 … 1 × ``max_turn_rate`` and two turns on the spot. Each action holds for ``dt`` s.

    ## Observation space
    ``Dict``:

    * ``"map"``: ``Box(0, 255, (3, crop_size, crop_size), uint8)``, an egocentric crop of the sensed map rotated
      to the rover's heading (row 0 farthest ahead, column 0 on the left, the rover ``crop_back`` rows from the
      bottom; ``map_resolution`` m per cell). Channels: cost (0 … 255; 255 lethal), lethal (255 or 0), unknown
      (255 where never seen). Off the map reads lethal. Unknown is a channel, so no NaN ever appears;
    * ``"goal"``: ``Box(-1, 1, (3,), float32)``, min(distance / 10 m, 1), sin and cos of the goal's bearing;
    * ``"speed"``: ``Box(-1, 1, (2,), float32)``, the last speed and turn rate over their limits.

    With ``sensing="oracle"`` the crop is of the ground truth (pooled onto the map grid), for ablations.

    ## Rewards
    ``progress_reward`` × the decrease of the distance to the goal, minus ``cost_penalty`` × 5 × the mean
    ground-truth cost (0 … 1) under the step × its length (the planner's per-metre cost ``1 + 5 cost`` less the
    length), minus ``time_penalty`` per step; ``+goal_reward`` on reaching the goal, ``−crash_penalty`` on a
    crash.

    ## Episode end
    Terminated when the rover is within ``goal_radius`` of the goal (``info["status"] == "goal"``) or crashes:
    its centre enters a cell within the inscribed radius of a ground-truth lethal cell (a rock, a ditch, a belly
    or slope hazard: ``"crash"``), or leaves the map (``"off_map"``). Truncated after ``max_steps`` steps
    (``"timeout"``). ``info`` also carries ``is_success``, ``path_cost`` (∫ (1 + 5 cost) ds on the ground
    truth), ``path_length``, ``steps``, ``scans`` and ``terrain_seed``.

    ## Arguments
    ``terrain_seeds`` ("train", "heldout" or a list of ints), ``preset`` ("lunar", "field", "office"),
    ``size_m`` (16), ``resolution`` (0.125 m ground truth), ``map_resolution`` (0.25 m), ``crop_size`` (32),
    ``crop_back`` (8), ``sensing`` ("lidar" or "oracle"), ``scan_every`` (8), ``scan_distance`` (2 m),
    ``scan_plan`` (a :class:`~terrain_rl.rangeimage.ScanPlan`; default ``envs.sensing.ENV_SCAN_PLAN``),
    ``cost_method`` (a cost method for ``build_costmap``), ``action_type``, ``dt`` (0.5 s), ``max_steps`` (120),
    ``goal_distance`` ((4, 7) m), ``goal_radius`` (0.5 m), ``profile`` (K10), the reward weights above, and
    ``render_mode`` (None or "rgb_array": the ground truth and the sensed map side by side, with the rover, its
    path and the goal). ``reset(options={"terrain_seed": s, "start": (x, y, yaw), "goal": (x, y)})`` pins an
    episode.

    ## Seeding
    ``reset(seed=s)`` seeds everything random (terrain choice, start, goal, scanner noise): the same seed gives
    the same episode.
    """

    env_name = "TerrainRL/RoverGrid-v0"

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._new_episode(options)
        return self._observation(), self._info()

    def step(self, action):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        v, w = self._command(action)
        dt = self.cfg.dt
        world = self.world
        fine = world.fine
        x0f, y0f = fine.origin
        inv = 1.0 / fine.resolution
        rows, cols = fine.shape
        blocked, cost = world.blocked, world.cost
        x, y, yaw = self.x, self.y, self.yaw
        crashed = off_map = False
        total_cost = 0.0
        h = dt / SUBSTEPS
        for k in range(1, SUBSTEPS + 1):
            t = h * k
            if abs(w) > 1e-9:
                th = yaw + w * t
                nx = x + v / w * (math.sin(th) - math.sin(yaw))
                ny = y - v / w * (math.cos(th) - math.cos(yaw))
            else:
                th = yaw
                nx = x + v * t * math.cos(yaw)
                ny = y + v * t * math.sin(yaw)
            r = math.floor((ny - y0f) * inv)
            c = math.floor((nx - x0f) * inv)
            if not (0 <= r < rows and 0 <= c < cols):
                off_map = True
                total_cost += 1.0
                break
            total_cost += float(cost[r, c])
            if blocked[r, c]:
                crashed = True
                break
        samples = k
        ds = abs(v) * h * samples
        self.x, self.y = nx, ny
        self.yaw = math.remainder(th, 2.0 * math.pi)
        self.v, self.omega = v, w
        self.steps += 1
        mean_cost = total_cost / samples
        self.path_cost += ds * (1.0 + 5.0 * mean_cost)
        self.path_length += ds
        self.path.append((self.x, self.y))
        self.since_scan_steps += 1
        self.since_scan_m += ds
        reached = math.hypot(self.goal[0] - self.x, self.goal[1] - self.y) <= self.cfg.goal_radius
        reward = self._reward(ds, mean_cost, crashed or off_map, reached and not (crashed or off_map))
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
        return self._observation(), reward, terminated, truncated, self._info()
