"""N rovers of ``RoverGrid-v0`` stepped in one numpy call: a Gymnasium 1.x ``VectorEnv``.

Every per-rover quantity is an array over the batch; each rover's ground truth (blocked mask, cost) and padded
map channels live in one stacked array. The step is the single env's own dynamics (:mod:`.dynamics`, one compiled
call for all rovers), and the egocentric crops of all rovers are one gather. The LIDAR stops due in a step are
cast together (:class:`~terrain_rl.sim.scan_batch.ScanBatch`: one compiled call per terrain, the rovers' lines
shared over the cores); each rover's scan is then fused into its own world map and decided, one rover at a time.

Autoreset is ``SAME_STEP``: a rover whose episode ended is reset within the same ``step``; the observation
returned is its new episode's first, and ``infos["final_obs"]`` / ``infos["final_info"]`` carry the last one
(masked by ``infos["_final_obs"]``).
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..errors import InputError
from ..planning import PATH_COST_WEIGHT
from . import dynamics
from .base import (
    GOAL_SCALE,
    RoverConfig,
    RoverConfigV1,
    action_count,
    arc_table,
    check_reset_options,
    make_spaces,
    option_terrain_seed,
    pinned_start_goal,
    scan_action,
    scan_due,
    scan_plan_for,
)
from .crop import CropSampler
from .route import RouteGuide
from .sensing import SensedMap, resolve_cost_method, scan_batch
from .shield import ArcShield
from .world import get_world, sample_episode

STATUS = ("running", "goal", "crash", "off_map", "timeout")
RUNNING, GOAL, CRASH, OFF_MAP, TIMEOUT = range(5)


def checked_actions(cfg: RoverConfig, num_envs: int, actions, arcs: int) -> np.ndarray:
    """A batch of actions as the step reads them: (N,) indices into an arc table of ``arcs`` arcs, or (N, 2)
    finite values clipped to ±1; raises :class:`InputError` for indices outside the table and for NaN or infinite
    values."""
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"actions must be numbers, one row per rover, got {actions!r}") from None
    if cfg.action_type == "arcs":
        if a.size != num_envs:
            raise InputError(f"actions must be {num_envs} arc indices, one per rover, got shape {a.shape}")
        a = a.reshape(num_envs)
        # a fraction would be truncated to another arc than the one meant
        if not (np.isfinite(a).all() and np.all(a == np.round(a))):
            raise InputError(f"arc indices must be whole numbers, got {a}")
        a = a.astype(np.intp)
        if a.min() < 0 or a.max() >= arcs:
            raise InputError(f"arc indices must be in 0 … {arcs - 1}")
        return a
    if a.size != 2 * num_envs:
        raise InputError(f"continuous actions must be ({num_envs}, 2), speed and turn per rover, got shape "
                         f"{a.shape}")
    if not np.isfinite(a).all():  # before the clip, which would make an infinity a full command
        raise InputError("continuous actions must be finite")
    return np.clip(a.reshape(num_envs, 2), -1.0, 1.0)


def rover_options(options: dict | None, num_envs: int, rovers) -> dict:
    """The reset options of rover ``rovers`` (an index, or a slice for a block of rovers): the single env's keys
    (``terrain_seed``, ``start``, ``goal``), each one value for all rovers or a sequence of ``num_envs`` values,
    one per rover, of which the selected ones are kept."""
    options = check_reset_options(options)
    if not options:
        return {}
    single_ndim = {"terrain_seed": 0, "start": 1, "goal": 1}
    out = {}
    for key, value in options.items():
        if key in single_ndim and np.ndim(value) == single_ndim[key] + 1:
            if len(value) != num_envs:
                raise InputError(f"reset option {key!r} has {len(value)} per-rover values for {num_envs} "
                                 "rovers; give one value, or one per rover")
            value = list(value)[rovers]
        out[key] = value
    return out


class RoverGridVectorEnv(VectorEnv):
    """``num_envs`` rovers of :class:`~terrain_rl.envs.RoverGridEnv` in one batched env (same arguments).

    Observations are the single env's, batched (``"map"`` (N, 3, H, W) uint8 …); actions (N, 2) or (N,).
    ``infos`` holds per-rover arrays ``status`` (index into :data:`STATUS`), ``is_success``, ``path_cost``,
    ``path_length``, ``steps``, ``scans``, ``terrain_seed`` and ``shielded`` of the episode that ran in that step.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4, "autoreset_mode": AutoresetMode.SAME_STEP}
    env_name = "TerrainRL/RoverGrid-v0"
    config_class = RoverConfig

    def __init__(self, num_envs: int = 8, render_mode: str | None = None, **kwargs):
        if int(num_envs) != num_envs or num_envs < 1:
            raise InputError(f"num_envs must be a whole number ≥ 1, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.cfg = self.config_class.from_kwargs(f"{self.env_name} (vector)", kwargs)
        self.single_observation_space, self.single_action_space = make_spaces(self.cfg)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.arcs = arc_table(self.cfg.profile)
        self.cost_method = resolve_cost_method(self.cfg.cost_method, self.cfg.profile)  # a model loads once
        n = self.num_envs
        world = get_world(self.cfg.terrain_seeds[0], **self.cfg.world_kwargs())
        self.fine = world.fine
        self.sampler = CropSampler(world.map_grid, self.cfg.crop_size, self.cfg.crop_back)
        padded = self.sampler.pad_channels(np.zeros((3,) + world.map_grid.shape, np.uint8))
        # channels packed 4 bytes per cell (cost, lethal, unknown, 0), so a crop is one uint32 gather
        packed = np.zeros(self.sampler.padded_shape + (4,), dtype=np.uint8)
        packed[..., :3] = padded.transpose(1, 2, 0)
        self.packed = np.repeat(packed[None], n, axis=0)  # (N, Rp, Cp, 4)
        self._words = self.packed.view(np.uint32).reshape(-1)
        self._offsets = (np.arange(n) * (packed.shape[0] * packed.shape[1]))[:, None]
        cells = self.fine.rows * self.fine.cols
        self.blocked = np.zeros((n, cells), dtype=bool)
        self.cost = np.zeros((n, cells), dtype=np.float32)
        self.worlds = [None] * n
        self.sensed = [None] * n
        f64 = np.zeros(n)
        # Poses, distances and goals are columns of the arrays the dynamics step reads and updates in place.
        self._state, self._goal, self._out = np.zeros((n, 4)), np.zeros((n, 2)), np.zeros((n, 6))
        self.x, self.y, self.yaw, self.dist = (self._state[:, k] for k in
                                               (dynamics.X, dynamics.Y, dynamics.YAW, dynamics.DISTANCE))
        self.gx, self.gy = self._goal[:, 0], self._goal[:, 1]
        self.v, self.w = f64.copy(), f64.copy()
        self.path_cost, self.path_length, self.since_m = f64.copy(), f64.copy(), f64.copy()
        self.steps = np.zeros(n, dtype=np.int64)
        self.since_steps = np.zeros(n, dtype=np.int64)
        self.scan_pose = np.full((n, 3), np.nan)
        self.terrain_seed = np.zeros(n, dtype=np.int64)
        self.scans = np.zeros(n, dtype=np.int64)
        self.shielded = np.zeros(n, dtype=np.int64)
        self.scan_action = scan_action(self.cfg)
        self.scan_requested = np.zeros(n, dtype=bool)
        # the stop of scan_policy="learned" drives as a last row of the arc table: standing still
        self._drive = np.vstack([self.arcs, np.zeros((1, 2))]) if self.scan_action is not None else self.arcs
        self.shield = (ArcShield(self.cfg.profile, self.arcs, self.cfg.dt, self.cfg.shield_margin)
                       if self.cfg.shield else None)
        self._weights = dynamics.reward_weights(self.cfg, PATH_COST_WEIGHT)
        self._grid = dynamics.grid_parameters(self.fine)
        self.path0: list = []
        self.routes = ([RouteGuide(self.cfg.profile, self.cfg.route_lookahead, self.cfg.goal_radius)
                        for _ in range(n)] if self.cfg.guidance == "route" else None)

    # --- resets
    def _reset_one(self, i: int, options: dict | None = None) -> None:
        """A new episode for rover ``i``, in the single env's order of random draws (terrain, sensor, start)."""
        cfg, rng = self.cfg, self.np_random
        options = options or {}
        seed = option_terrain_seed(options)
        if seed is None:
            seed = cfg.terrain_seeds[int(rng.integers(len(cfg.terrain_seeds)))]
        world = get_world(int(seed), **cfg.world_kwargs())
        self.worlds[i] = world
        self.terrain_seed[i] = int(seed)
        self.blocked[i] = world.blocked.ravel()
        self.cost[i] = world.cost.ravel()
        interior = self.sampler.interior(self.channel_view(i))
        if cfg.sensing == "oracle":
            interior[:] = world.oracle_channels
            self.sensed[i] = None
        else:
            self.sensed[i] = SensedMap(world, interior, scan_plan_for(cfg), self.cost_method, rng)
        pinned = pinned_start_goal(world, options)
        (x, y, yaw), (gx, gy) = sample_episode(world, rng, cfg.goal_distance) if pinned is None else pinned
        self.x[i], self.y[i], self.yaw[i], self.gx[i], self.gy[i] = x, y, yaw, gx, gy
        self.v[i] = self.w[i] = 0.0
        self.dist[i] = math.hypot(gx - x, gy - y)
        self.steps[i] = self.shielded[i] = 0
        self.path_cost[i] = self.path_length[i] = 0.0
        if i == 0:
            self.path0 = [(x, y)]
        self._scan(i)
        if self.routes is not None and self.sensed[i] is None:
            self.routes[i].plan(world.truth_map, (x, y), (gx, gy), unknown="lethal")

    def _scan(self, i: int) -> None:
        self._scan_many([i])

    def _scan_many(self, rovers) -> None:
        """A LIDAR stop for each of ``rovers``: their scans cast in one batch (in rover order, so the random
        draws are those of the stops taken one by one), then each fused into its own map."""
        self.since_steps[rovers] = 0
        self.since_m[rovers] = 0.0
        self.scan_requested[rovers] = False
        sensing = [i for i in rovers if self.sensed[i] is not None]
        if not sensing:
            return
        poses = [(float(self.x[i]), float(self.y[i]), float(self.yaw[i])) for i in sensing]
        images = scan_batch(self.sensed[sensing[0]].plan).scan([self.worlds[i].terrain for i in sensing], poses,
                                                                 self.np_random)
        for i, pose, image in zip(sensing, poses, images, strict=True):
            self.sensed[i].fuse_image(image)
            self.scan_pose[i] = pose
            self.scans[i] = self.sensed[i].scans
            if self.routes is not None:
                self.routes[i].plan(self.sensed[i].cost_map(), pose[:2], (float(self.gx[i]), float(self.gy[i])))

    def reset(self, *, seed=None, options=None):
        """Reset every rover. ``options`` takes the single env's keys (``terrain_seed``, ``start``, ``goal``),
        each either one value for all rovers or a sequence of ``num_envs`` values, one per rover."""
        super().reset(seed=seed)
        for i in range(self.num_envs):
            self._reset_one(i, rover_options(options, self.num_envs, i))
        return self._observations(), {}

    def channel_view(self, i: int) -> np.ndarray:
        """Rover ``i``'s padded channels as a (3, Rp, Cp) view (writes go through)."""
        return self.packed[i, :, :, :3].transpose(2, 0, 1)

    # --- observation
    def _observations(self) -> dict:
        idx = self.sampler.batch_indices(self.x, self.y, self.yaw)
        words = self._words[idx + self._offsets]
        size = self.cfg.crop_size
        crop = words.view(np.uint8).reshape(self.num_envs, size * size, 4)[:, :, :3].transpose(0, 2, 1)
        dx, dy = self.gx - self.x, self.gy - self.y
        bearing = np.arctan2(dy, dx) - self.yaw
        goal = np.stack([np.minimum(np.hypot(dx, dy) / GOAL_SCALE, 1.0), np.sin(bearing), np.cos(bearing)], axis=1)
        p = self.cfg.profile
        speed = np.stack([self.v / p.max_speed, self.w / p.max_turn_rate], axis=1)
        crop = np.ascontiguousarray(crop).reshape(self.num_envs, 3, size, size)
        observations = {"map": crop, "goal": goal.astype(np.float32), "speed": speed.astype(np.float32)}
        if self.routes is not None:
            observations["route"] = np.array([route.features(float(x), float(y), float(yaw)) for route, x, y, yaw
                                              in zip(self.routes, self.x, self.y, self.yaw, strict=True)],
                                             dtype=np.float32)
        return observations

    def _commands(self, actions) -> tuple[np.ndarray, np.ndarray]:
        p = self.cfg.profile
        a = checked_actions(self.cfg, self.num_envs, actions, action_count(self.cfg))
        if self.cfg.action_type == "arcs":
            if self.scan_action is not None:
                self.scan_requested |= a == self.scan_action
            if self.shield is not None:
                a = self._shielded(a)
            return self._drive[a, 0], self._drive[a, 1]
        return (a[:, 0] + 1.0) * 0.5 * p.max_speed, a[:, 1] * p.max_turn_rate

    def _shielded(self, arcs: np.ndarray) -> np.ndarray:
        """Each rover's arc through the shield on its own sensed map (``shield=True``); a stop stands still, so it
        is safe as it is."""
        safe = np.array([arc if arc == self.scan_action else self.shield.filter(arc, m.passable, m.grid, x, y, yaw)
                         for arc, m, x, y, yaw in zip(arcs.tolist(), self.sensed, self.x.tolist(), self.y.tolist(),
                                                      self.yaw.tolist(), strict=True)], dtype=np.intp)
        self.shielded += safe != arcs
        return safe

    # --- step
    def step(self, actions):
        cfg = self.cfg
        v, w = self._commands(actions)
        out = self._out
        command = np.column_stack([v, w]).astype(np.float64)
        dynamics.step_kernel(self._state, command, self._goal, self.blocked, self.cost, self._grid, cfg.dt,
                             self._weights, out)
        ds, mean_cost, reward = (out[:, k].copy() for k in (dynamics.DS, dynamics.MEAN_COST, dynamics.REWARD))
        crashed, off_map, reached = (out[:, k] != 0 for k in (dynamics.CRASHED, dynamics.OFF_MAP, dynamics.REACHED))
        nx, ny = self.x, self.y
        self.v, self.w = v.astype(np.float64), w.astype(np.float64)
        self.steps += 1
        self.path_cost += ds * (1.0 + PATH_COST_WEIGHT * mean_cost)
        self.path_length += ds
        self.since_steps += 1
        self.since_m += ds
        if self.path0 is not None:
            self.path0.append((float(nx[0]), float(ny[0])))
        failed = crashed | off_map
        terminated = failed | reached
        truncated = ~terminated & (self.steps >= cfg.max_steps)
        status = np.full(self.num_envs, RUNNING)
        status[truncated] = TIMEOUT
        status[reached] = GOAL
        status[crashed] = CRASH
        status[off_map] = OFF_MAP
        done = terminated | truncated
        # as the single env: a truncated episode's last observation still gets its due scan
        if cfg.scan_policy == "schedule":
            due = ~terminated & ((self.since_steps >= cfg.scan_every) | (self.since_m >= cfg.scan_distance))
        elif cfg.scan_policy == "learned":
            due = ~terminated & self.scan_requested
        else:
            due = np.array([not terminated[i] and self.sensed[i] is not None and scan_due(
                cfg, self.sensed[i], (float(self.x[i]), float(self.y[i]), float(self.yaw[i])), self.scan_pose[i],
                int(self.since_steps[i]), float(self.since_m[i])) for i in range(self.num_envs)], dtype=bool)
        self._scan_many(np.nonzero(due)[0])
        infos = {"status": status, "is_success": reached, "path_cost": self.path_cost.copy(),
                 "path_length": self.path_length.copy(), "steps": self.steps.copy(), "scans": self.scans.copy(),
                 "terrain_seed": self.terrain_seed.copy(), "shielded": self.shielded.copy()}
        if done.any():
            final = self._observations()
            for i in np.nonzero(done)[0]:
                self._reset_one(i)
            infos["final_obs"] = final
            infos["_final_obs"] = done
            infos["final_info"] = {k: v.copy() for k, v in infos.items() if k not in ("final_obs", "_final_obs")}
            infos["_final_info"] = done
        return self._observations(), reward, terminated, truncated, infos

    def render(self):
        if self.render_mode != "rgb_array" or self.worlds[0] is None:
            return None
        from .render import _sensed_image, _truth_image, draw_panel

        world = self.worlds[0]
        view = _View(self, world)
        pose = (float(self.x[0]), float(self.y[0]), float(self.yaw[0]))
        goal = (float(self.gx[0]), float(self.gy[0]))
        left = draw_panel(world, _truth_image(world), self.path0, pose, goal)
        right = draw_panel(world, _sensed_image(view), self.path0, pose, goal)
        return np.concatenate([left, np.full((left.shape[0], 4, 3), 255, np.uint8), right], axis=1)


class RoverGridV1VectorEnv(RoverGridVectorEnv):
    """``num_envs`` rovers of :class:`~terrain_rl.envs.rover_grid.RoverGridV1Env` (``TerrainRL/RoverGrid-v1``)."""

    env_name = "TerrainRL/RoverGrid-v1"
    config_class = RoverConfigV1


class _View:
    """What the renderer reads from a single env, for rover 0 of the batch."""

    def __init__(self, env: RoverGridVectorEnv, world):
        self.world = world
        self._sampler = env.sampler
        self._padded = env.channel_view(0)


__all__ = ["RoverGridV1VectorEnv", "RoverGridVectorEnv", "STATUS"]
