"""What both rover environments share: arguments, spaces, observation, reward, sensing stops and rendering."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..errors import InputError
from ..planning import PATH_COST_WEIGHT
from ..rangeimage import ScanPlan
from ..rover import K10, RoverProfile
from .crop import CropSampler
from .route import GUIDANCE, RouteGuide
from .sensing import NEAR_SCAN_PLAN, SensedMap, check_cost_method, resolve_cost_method
from .shield import SHIELD_MARGIN, ArcShield, check_shieldable
from .world import World, get_world, preset_for, resolve_seeds, sample_episode

SENSING = ("lidar", "oracle")
SCAN_POLICIES = ("schedule", "on_demand", "learned")
#: With ``scan_policy="on_demand"``, a new stop needs the rover to have moved (m) or turned (rad) since the last:
#: a scan from the same pose sees nothing new.
RESCAN_MOVE, RESCAN_TURN = 0.05, 0.15
ACTION_TYPES = ("continuous", "arcs")
#: Goal distance normalisation (m): the observation carries min(distance / GOAL_SCALE, 1).
GOAL_SCALE = 10.0


@dataclass
class RoverConfig:
    """The arguments of the rover environments (see the env docstrings)."""

    terrain_seeds: object = "train"
    preset: str = "lunar"
    size_m: float = 16.0
    resolution: float = 0.125
    map_resolution: float = 0.25
    crop_size: int = 32
    crop_back: int = 8
    sensing: str = "lidar"
    scan_every: int = 8
    scan_distance: float = 2.0
    scan_policy: str = "schedule"
    lookahead: float = 1.5
    scan_plan: ScanPlan | None = None
    cost_method: object = None
    action_type: str = "continuous"
    dt: float = 0.5
    max_steps: int = 120
    goal_distance: tuple = (4.0, 7.0)
    goal_radius: float = 0.5
    profile: RoverProfile = field(default_factory=lambda: K10)
    progress_reward: float = 1.0
    cost_penalty: float = 1.0
    time_penalty: float = 0.05
    goal_reward: float = 10.0
    crash_penalty: float = 10.0
    guidance: str = "none"
    route_lookahead: float = 2.0
    shield: bool = False
    shield_margin: float = SHIELD_MARGIN

    @classmethod
    def from_kwargs(cls, env_name: str, kwargs: dict) -> RoverConfig:
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise InputError(f"{env_name} got unknown argument(s) {', '.join(unknown)}; "
                             f"valid arguments are {', '.join(valid)}")
        cfg = cls(**kwargs)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        if self.sensing not in SENSING:
            raise InputError(f"sensing must be one of {SENSING}, got {self.sensing!r}")
        if self.scan_policy not in SCAN_POLICIES:
            raise InputError(f"scan_policy must be one of {SCAN_POLICIES}, got {self.scan_policy!r}")
        if self.guidance not in GUIDANCE:
            raise InputError(f"guidance must be one of {GUIDANCE}, got {self.guidance!r}")
        if self.action_type not in ACTION_TYPES:
            raise InputError(f"action_type must be one of {ACTION_TYPES}, got {self.action_type!r}")
        if not isinstance(self.profile, RoverProfile):
            raise InputError(f"profile must be a RoverProfile, got {type(self.profile).__name__}")
        if isinstance(self.scan_plan, dict):  # from a YAML config
            try:
                self.scan_plan = ScanPlan(**self.scan_plan)
            except TypeError as exc:
                raise InputError(f"scan_plan takes the ScanPlan fields (lines, tilt_start_deg, tilt_end_deg, "
                                 f"fov_deg, resolution_deg, interlaced, units): {exc}") from None
        check_cost_method(self.cost_method)
        self._validate_shield()
        if self.scan_policy == "learned":
            check_learned_scans(self.action_type, self.sensing)
        if self.scan_plan is not None and not isinstance(self.scan_plan, ScanPlan):
            raise InputError(f"scan_plan must be a ScanPlan or a mapping of its fields, "
                             f"got {type(self.scan_plan).__name__}")
        for name in ("dt", "goal_radius", "scan_distance", "lookahead", "size_m", "resolution", "map_resolution",
                     "route_lookahead"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise InputError(f"{name} must be a positive number, got {value!r}")
        for name in ("max_steps", "scan_every"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise InputError(f"{name} must be a whole number ≥ 1, got {value!r}")
        lo, hi = (float(v) for v in self.goal_distance)
        if not 0 < lo <= hi:
            raise InputError(f"goal_distance must be (low, high) metres with 0 < low ≤ high, got {self.goal_distance}")
        self.goal_distance = (lo, hi)
        self.terrain_seeds = resolve_seeds(self.terrain_seeds)
        preset_for(self.terrain_seeds[0], self.preset)  # an unknown preset is refused here, not at the first reset

    def _validate_shield(self) -> None:
        if not isinstance(self.shield, (bool, np.bool_)):
            raise InputError(f"shield must be true or false, got {self.shield!r}")
        margin = self.shield_margin
        if not isinstance(margin, (int, float)) or not math.isfinite(margin) or margin < 0:
            raise InputError(f"shield_margin is metres ≥ 0 over the rover's inscribed radius, got {margin!r}")
        if self.shield:
            check_shieldable(self.action_type, self.sensing)

    def world_kwargs(self) -> dict:
        return {"preset": self.preset, "size_m": float(self.size_m), "resolution": float(self.resolution),
                "map_resolution": float(self.map_resolution), "profile": self.profile}


def check_learned_scans(action_type: str, sensing: str) -> None:
    """Refuse an env a learned stop cannot act in: the stop is one more discrete action, and it scans."""
    if action_type != "arcs":
        raise InputError(f"scan_policy='learned' adds a 'stop and scan' action after the arcs; action_type is "
                         f"{action_type!r}: make the env with action_type='arcs'")
    if sensing != "lidar":
        raise InputError("scan_policy='learned' lets the policy choose its LIDAR stops; with sensing='oracle' there "
                         "are none: make the env with sensing='lidar'")


def arc_table(profile: RoverProfile) -> np.ndarray:
    """The discrete arc set, (9, 2) of (v, ω): seven curvatures at full speed and two turns on the spot."""
    w = profile.max_turn_rate
    arcs = [(profile.max_speed, k * w) for k in np.linspace(-1.0, 1.0, 7)]
    arcs += [(0.0, -w), (0.0, w)]
    return np.array(arcs, dtype=np.float64)


def scan_action(cfg: RoverConfig) -> int | None:
    """The index of the "stop and scan" action (``scan_policy="learned"``: the one after the arcs), else None."""
    return len(arc_table(cfg.profile)) if cfg.scan_policy == "learned" else None


def action_count(cfg: RoverConfig) -> int:
    """How many discrete actions an arcs env takes: its arcs, and the stop of ``scan_policy="learned"``."""
    return len(arc_table(cfg.profile)) + (cfg.scan_policy == "learned")


def make_spaces(cfg: RoverConfig):
    size = cfg.crop_size
    keys = {
        "map": spaces.Box(0, 255, (3, size, size), dtype=np.uint8),
        "goal": spaces.Box(-1.0, 1.0, (3,), dtype=np.float32),
        "speed": spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
    }
    if cfg.guidance == "route":
        keys["route"] = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    observation = spaces.Dict(keys)
    if cfg.action_type == "arcs":
        action = spaces.Discrete(action_count(cfg))
    else:
        action = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    return observation, action


def goal_features(x, y, yaw, gx, gy):
    """(distance / GOAL_SCALE clipped to 1, sin bearing, cos bearing) of the goal seen from the rover."""
    dx, dy = gx - x, gy - y
    distance = math.hypot(dx, dy)
    bearing = math.atan2(dy, dx) - yaw
    return min(distance / GOAL_SCALE, 1.0), math.sin(bearing), math.cos(bearing), distance


#: The keys ``reset(options=...)`` reads: a terrain, and a start and goal pinned together.
RESET_OPTIONS = ("terrain_seed", "start", "goal")


def check_reset_options(options) -> dict:
    """``options`` of a reset, checked: a mapping of :data:`RESET_OPTIONS` only (a misspelt key would be ignored and
    the episode drawn at random, silently)."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise InputError(f"reset options must be a dict of {', '.join(RESET_OPTIONS)}, got {type(options).__name__}")
    unknown = sorted(str(key) for key in options if key not in RESET_OPTIONS)
    if unknown:
        raise InputError(f"unknown reset option(s) {', '.join(unknown)}; the options are "
                         f"{', '.join(RESET_OPTIONS)}")
    return options


def option_terrain_seed(options: dict):
    """The terrain seed ``options`` pin (a whole number), or None."""
    seed = options.get("terrain_seed")
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise InputError(f"reset option terrain_seed must be a whole number, got {seed!r}")
    return int(seed)


def _arc_index(action) -> int:
    """An arc action that is not a plain integer (a one-element array, SB3's), as one: a fraction would be
    truncated to another arc than the one meant, a second value dropped."""
    try:
        value = np.asarray(action, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        value = np.empty(0)
    if value.size != 1 or not math.isfinite(value[0]) or value[0] != round(value[0]):
        raise InputError(f"an arc action is one whole number (the arc's index), got {action!r}")
    return int(value[0])


def pinned_start_goal(world: World, options: dict) -> tuple[tuple, tuple] | None:
    """The (start (x, y, yaw), goal (x, y)) that reset options pin, validated; None when they pin neither."""
    if "start" not in options and "goal" not in options:
        return None
    if "start" not in options or "goal" not in options:
        raise InputError("reset options pin an episode with both start (x, y, yaw) and goal (x, y); got only "
                         f"{'start' if 'start' in options else 'goal'}")
    try:
        start = tuple(float(v) for v in options["start"])
        goal = tuple(float(v) for v in options["goal"])
    except (TypeError, ValueError):
        raise InputError("options start must be (x, y, yaw) and goal (x, y), numbers in metres/radians") from None
    if len(start) != 3 or len(goal) != 2 or not all(map(math.isfinite, start + goal)):
        raise InputError(f"options start must be (x, y, yaw) and goal (x, y), finite; got {start}, {goal}")
    if not (world.fine.contains(start[0], start[1]) and world.fine.contains(goal[0], goal[1])):
        x0, x1, y0, y1 = world.fine.extent
        raise InputError(f"start and goal must lie on the terrain (x {x0:g} … {x1:g}, y {y0:g} … {y1:g})")
    return start, goal


def scan_plan_for(cfg: RoverConfig) -> ScanPlan | None:
    """The scan plan of a stop: the config's, else the near plan for on-demand and learned stops (None: the
    default)."""
    if cfg.scan_plan is None and cfg.scan_policy in ("on_demand", "learned"):
        return NEAR_SCAN_PLAN
    return cfg.scan_plan


def scan_due(cfg: RoverConfig, sensed: SensedMap, pose, scan_pose, since_steps: int, since_m: float,
             requested: bool = False) -> bool:
    """Whether a rover at ``pose`` (x, y, yaw) stops to scan: every ``scan_every`` steps or ``scan_distance`` m
    (``"schedule"``), when the ground ahead is undecided (``"on_demand"``: :func:`undecided_ahead`), or when the
    policy took the stop action this step (``"learned"``: ``requested``)."""
    if cfg.scan_policy == "schedule":
        return since_steps >= cfg.scan_every or since_m >= cfg.scan_distance
    if cfg.scan_policy == "learned":
        return bool(requested)
    return undecided_ahead(cfg, sensed, pose, scan_pose)


def undecided_ahead(cfg: RoverConfig, sensed: SensedMap, pose, scan_pose) -> bool:
    """The on-demand rule: undecided cells lie in the corridor the rover's front would sweep over the next
    ``lookahead`` m (from its bumper, a rover width wide: ground the scanner sees), and it has moved or turned
    since its last stop at ``scan_pose``."""
    x, y, yaw = pose
    moved = math.hypot(x - scan_pose[0], y - scan_pose[1]) >= RESCAN_MOVE
    turned = abs(math.remainder(yaw - scan_pose[2], 2 * math.pi)) >= RESCAN_TURN
    if not (moved or turned):  # also false before the first stop (NaN)
        return False
    p = cfg.profile
    return sensed.unknown_ahead(x, y, yaw, p.length / 2.0, p.length / 2.0 + cfg.lookahead, p.width / 2.0) > 0


@dataclass
class RoverConfigV1(RoverConfig):
    """The arguments of ``TerrainRL/RoverGrid-v1``: v0's, with the longer missions on larger, mixed terrains,
    and scan-on-demand stops (see :class:`~terrain_rl.envs.rover_grid.RoverGridV1Env`)."""

    preset: str = "mixed"
    size_m: float = 32.0
    scan_policy: str = "on_demand"
    goal_distance: tuple = (8.0, 20.0)
    max_steps: int = 300


class RoverEnvBase(gym.Env):
    """Common machinery; subclasses implement the motion (``_drive``) and their own docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}
    env_name = "RoverEnv"
    config_class = RoverConfig
    #: the rover moves exactly as commanded (the grid's kinematics); a physics rover slips and lags
    kinematic = True

    def __init__(self, render_mode: str | None = None, **kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.cfg = self.config_class.from_kwargs(self.env_name, kwargs)
        self.observation_space, self.action_space = make_spaces(self.cfg)
        self.arcs = arc_table(self.cfg.profile)
        self.cost_method = resolve_cost_method(self.cfg.cost_method, self.cfg.profile)  # a model loads once
        self.world: World | None = None
        self._sampler: CropSampler | None = None
        self._padded = None
        self._flat = None
        self.sensed: SensedMap | None = None
        self.path: list = []
        self._scan_pose = (math.nan, math.nan, math.nan)
        self.route = (RouteGuide(self.cfg.profile, self.cfg.route_lookahead, self.cfg.goal_radius)
                      if self.cfg.guidance == "route" else None)
        self.shield = (ArcShield(self.cfg.profile, self.arcs, self.cfg.dt, self.cfg.shield_margin)
                       if self.cfg.shield else None)
        self.shielded_steps = 0
        self.scan_action = scan_action(self.cfg)
        self._scan_requested = False

    # --- episode set-up
    def _setup_world(self, seed_value: int) -> None:
        world = get_world(seed_value, **self.cfg.world_kwargs())
        if self._sampler is None or self._sampler.grid != world.map_grid:
            self._sampler = CropSampler(world.map_grid, self.cfg.crop_size, self.cfg.crop_back)
            self._padded = self._sampler.pad_channels(np.zeros((3,) + world.map_grid.shape, np.uint8))
            self._flat = self._padded.reshape(3, -1)
        self.world = world
        interior = self._sampler.interior(self._padded)
        if self.cfg.sensing == "oracle":
            interior[:] = world.oracle_channels
            self.sensed = None
        else:
            self.sensed = SensedMap(world, interior, scan_plan_for(self.cfg), self.cost_method, self.np_random)

    def _new_episode(self, options: dict | None) -> None:
        options = check_reset_options(options)
        seeds = self.cfg.terrain_seeds
        terrain_seed = option_terrain_seed(options)
        if terrain_seed is None:
            terrain_seed = seeds[int(self.np_random.integers(len(seeds)))]
        self._setup_world(int(terrain_seed))
        pinned = pinned_start_goal(self.world, options)
        if pinned is None:
            start, goal = sample_episode(self.world, self.np_random, self.cfg.goal_distance)
        else:
            start, goal = pinned
        self.terrain_seed = int(terrain_seed)
        self.x, self.y, self.yaw = start
        self.goal = goal
        self.v = 0.0
        self.omega = 0.0
        self.steps = 0
        self.path = [(self.x, self.y)]
        self.path_cost = 0.0
        self.path_length = 0.0
        self.since_scan_steps = 0
        self.since_scan_m = 0.0
        self.shielded_steps = 0
        self._scan_requested = False
        self.status = "running"
        self._distance = math.hypot(goal[0] - self.x, goal[1] - self.y)
        self._sense(force=True)
        if self.sensed is None:
            self._replan()

    def _replan(self) -> None:
        """The route hint planned again from here (``guidance="route"``): on the sensed map after a stop, on the
        ground truth once per episode with ``sensing="oracle"``."""
        if self.route is None:
            return
        if self.sensed is None:
            self.route.plan(self.world.truth_map, (self.x, self.y), self.goal, unknown="lethal")
        else:
            self.route.plan(self.sensed.cost_map(), (self.x, self.y), self.goal)

    def _sense(self, force: bool = False) -> bool:
        """Scan if a stop is due: every ``scan_every`` steps or ``scan_distance`` metres (``"schedule"``), or
        (``"on_demand"``) whenever undecided cells lie in the corridor ``lookahead`` m ahead, once the rover has
        moved or turned since its last stop."""
        if self.sensed is None:
            return False
        if not force and not self._scan_due():
            return False
        return self._stop()

    def _stop(self, pose=None) -> bool:
        """A LIDAR stop here: a full scan fused into the sensed map (from ``pose``, the scanner's base frame, where
        given; else a level frame at the rover's (x, y, yaw)), and the counters of the stop schedule restarted."""
        self.sensed.scan(self.x, self.y, self.yaw, pose=pose)
        self._scan_pose = (self.x, self.y, self.yaw)
        self.since_scan_steps = 0
        self.since_scan_m = 0.0
        self._scan_requested = False
        self._replan()
        return True

    @property
    def scan_pose(self) -> tuple:
        """(x, y, yaw) of the rover's last LIDAR stop (NaN before the first)."""
        return self._scan_pose

    def _scan_due(self) -> bool:
        return scan_due(self.cfg, self.sensed, (self.x, self.y, self.yaw), self._scan_pose, self.since_scan_steps,
                        self.since_scan_m, self._scan_requested)

    # --- observation, reward, termination
    def _observation(self) -> dict:
        g0, g1, g2, _ = goal_features(self.x, self.y, self.yaw, *self.goal)
        p = self.cfg.profile
        observation = {
            "map": self._sampler.crop(self._flat, self.x, self.y, self.yaw),
            "goal": np.array((g0, g1, g2), dtype=np.float32),
            "speed": np.array((self.v / p.max_speed, self.omega / p.max_turn_rate), dtype=np.float32),
        }
        if self.route is not None:
            observation["route"] = np.array(self.route.features(self.x, self.y, self.yaw), dtype=np.float32)
        return observation

    def _command(self, action) -> tuple[float, float]:
        """(v, ω) of an action: arcs index the table; continuous maps [−1, 1]² to [0, v_max] × [−ω_max, ω_max].
        The stop of ``scan_policy="learned"`` stands still for the step and asks for a scan at its end."""
        p = self.cfg.profile
        if self.cfg.action_type == "arcs":
            a = int(action) if isinstance(action, (int, np.integer)) else _arc_index(action)
            if not 0 <= a < self.action_space.n:
                raise InputError(f"arc index must be in 0 … {self.action_space.n - 1}, got {a}")
            if a == self.scan_action:
                self._scan_requested = True
                return 0.0, 0.0
            if self.shield is not None:
                safe = self.shield.filter_env(self, a)
                self.shielded_steps += safe != a
                a = safe
            v, w = self.arcs[a]
            return float(v), float(w)
        try:
            a0, a1 = (float(v) for v in np.asarray(action).reshape(-1))
        except (TypeError, ValueError):
            raise InputError(f"a continuous action is two numbers (speed, turn) in [−1, 1], got {action!r}") from None
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise InputError(f"a continuous action must be finite, got {action!r}")
        a0 = min(max(a0, -1.0), 1.0)
        a1 = min(max(a1, -1.0), 1.0)
        return (a0 + 1.0) * 0.5 * p.max_speed, a1 * p.max_turn_rate

    def _reward(self, ds: float, mean_cost: float, crashed: bool, reached: bool) -> float:
        cfg = self.cfg
        distance = math.hypot(self.goal[0] - self.x, self.goal[1] - self.y)
        reward = cfg.progress_reward * (self._distance - distance)
        reward -= cfg.cost_penalty * PATH_COST_WEIGHT * mean_cost * ds + cfg.time_penalty
        self._distance = distance
        if crashed:
            reward -= cfg.crash_penalty
        elif reached:
            reward += cfg.goal_reward
        return reward

    def _info(self) -> dict:
        return {"status": self.status, "is_success": self.status == "goal", "terrain_seed": self.terrain_seed,
                "path_cost": self.path_cost, "path_length": self.path_length, "steps": self.steps,
                "scans": 0 if self.sensed is None else self.sensed.scans, "shielded": self.shielded_steps}

    # --- rendering
    def render(self):
        if self.render_mode != "rgb_array" or self.world is None:
            return None
        from .render import draw_episode

        return draw_episode(self)
