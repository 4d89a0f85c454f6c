"""``TerrainRL/RoverMujoco-v0``: the simulator's MuJoCo rover on its heightfield, one LMS200 line per 10 Hz tick."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..planning import PATH_COST_WEIGHT
from ..rangeimage import Pose, Reason, sensor_rays
from ..sim.lidar import SimulatedLidar
from ..sim.scene import ACTUATORS, WHEELS, wheel_offsets
from .base import RoverConfig, RoverEnvBase

#: Physics time step (s) and control rate (Hz): 50 physics steps per control tick (an env step holds dt / 0.1 s).
PHYSICS_DT = 0.002
CONTROL_HZ = 10.0
PHYSICS_STEPS = int(round(1.0 / (CONTROL_HZ * PHYSICS_DT)))
#: Tip-over when the chassis' up axis leans more than this from vertical.
TIP_ANGLE = math.radians(45.0)
#: Stuck: commanded speed above STUCK_SPEED for STUCK_STEPS steps with less than STUCK_DISTANCE of motion.
STUCK_STEPS = 20
STUCK_SPEED = 0.3
STUCK_DISTANCE = 0.1
#: Index of the first steering servo in ``data.ctrl`` (``sim.scene.ACTUATORS``: the wheels, the tilt, the knuckles).
STEER_CTRL = ACTUATORS.index(f"{WHEELS[0]}_steer")
#: An episode's time limit (s) when ``max_steps`` is not given: 600 steps at 10 Hz, 120 at the grid's 0.5 s.
EPISODE_SECONDS = 60.0
#: Scenes kept per env (compiling one takes a few ms, but the LIDAR caster and contacts warm up per scene).
SCENE_CACHE = 8


def control_ticks(dt) -> int:
    """How many 10 Hz control ticks one env step of ``dt`` seconds holds its command for (``dt`` a whole multiple
    of the control period: 0.1 s, or a policy's decision period such as RoverGrid's 0.5 s)."""
    try:
        ticks = float(dt) * CONTROL_HZ
    except (TypeError, ValueError):
        ticks = math.nan
    if not math.isfinite(ticks) or ticks < 0.5 or abs(ticks - round(ticks)) > 1e-9:
        raise InputError(f"RoverMujoco-v0's wheels are controlled at {CONTROL_HZ:g} Hz, so dt (how long a step "
                         f"holds its command) must be a whole multiple of {1 / CONTROL_HZ:g} s, e.g. 0.1 or the "
                         f"grid policy's 0.5; got {dt!r}")
    return int(round(ticks))


@dataclass
class RoverMujocoConfig(RoverConfig):
    """RoverGrid-v0's arguments with the physics env's step: ``dt`` whole control ticks (default one, 0.1 s) and,
    unless given, ``max_steps`` the steps of a 60 s episode at that ``dt``."""

    dt: float = 1.0 / CONTROL_HZ
    max_steps: int | None = None

    def validate(self) -> None:
        ticks = control_ticks(self.dt)
        self.dt = ticks / CONTROL_HZ
        if self.max_steps is None:
            self.max_steps = int(round(EPISODE_SECONDS * CONTROL_HZ / ticks))
        if self.scan_policy == "learned":
            raise InputError("the physics rover stops on its schedule (its nodding lines) or on demand; "
                             "scan_policy='learned' is a RoverGrid option: use 'schedule' or 'on_demand'")
        super().validate()

    @property
    def ticks(self) -> int:
        """Control ticks a step holds its command for."""
        return int(round(self.dt * CONTROL_HZ))


def wheel_commands(v: float, omega: float, profile, headings_now) -> tuple[np.ndarray, np.ndarray]:
    """(wheel angular velocities in rad/s, wheel headings in rad) that drive the chassis centre at ``v`` m/s and
    turn it at ``omega`` rad/s, for the wheels in ``sim.scene.WHEELS`` order: each wheel steered along the velocity
    its contact point has on the wanted motion, (v − ω·y, ω·x) from the centre. A heading beyond ±90° is turned
    round and the wheel driven backwards, so no knuckle turns more than a quarter; a wheel asked for no motion
    keeps its heading (``headings_now``) rather than swinging to an arbitrary one."""
    speeds, headings = np.zeros(4), np.array(headings_now, dtype=np.float64)
    for k, (x, y) in enumerate(wheel_offsets(profile)):
        vx, vy = v - omega * y, omega * x
        speed = math.hypot(vx, vy)
        if speed < 1e-6:
            continue
        heading = math.atan2(vy, vx)
        if heading > math.pi / 2:
            heading, speed = heading - math.pi, -speed
        elif heading < -math.pi / 2:
            heading, speed = heading + math.pi, -speed
        speeds[k], headings[k] = speed / profile.wheel_radius, heading
    return speeds, headings


class RoverMujocoEnv(RoverEnvBase):
    """Drive the simulator's MuJoCo rover (``sim.scene``) on the terrain's heightfield to a goal.

    ## Description
    The terrain, the goal, the sensed map and the observation are those of ``TerrainRL/RoverGrid-v0``; the motion is
    physics: a 100 kg K10-like rover with four velocity-servo wheels, each steered (the K10's all-wheel steering),
    and a tilting scanner on a free joint, MuJoCo at a 2 ms step, controlled at 10 Hz (50 physics steps per control
    tick; an env step holds its command for ``dt``, one tick by default). The scanner nods through the lines of the
    scan plan, **one simulated LMS200 line per tick** at the tilt joint's actual angle and the rover's pose of that
    tick; when a sweep completes its points (world frame, each
    line with its own pose) are fused into the sensed map with ``build_costmap``. The episode starts with a full
    scan at rest. The simulated scanner casts from the chassis body's own frame as MuJoCo has it at that step
    (origin on the ground below the mounting face), pitch and roll included: a rover tilted by a rock or a slope
    sees the ground where a tilted scanner would.

    ## Action space
    As ``RoverGrid-v0`` (continuous (speed, turn) or ``action_type="arcs"``); the (v, ω) command becomes, for
    each wheel, a heading and an angular velocity (:func:`wheel_commands`): the wheel steered along the velocity
    its contact point has on that motion, so an arc, a straight run and a turn on the spot are all rolled, not
    scrubbed.

    ## Observation space
    As ``RoverGrid-v0``: ``Dict(map=(3, H, W) uint8 [cost, lethal, unknown], goal=(3,), speed=(2,))`` with the
    measured forward speed and yaw rate. The pose is the chassis centre.

    ## Rewards
    As ``RoverGrid-v0``; tip-over, stuck and collision count as crashes.

    ## Episode end
    Terminated on the goal, a ground-truth crash cell, leaving the map, **tip-over** (chassis tilted over 45°),
    **stuck** (commanded over 0.3 m/s for 2 s but moved under 0.1 m), or **collision** (a chassis, mast or
    scanner geom touching anything, or any rover geom touching an obstacle primitive); ``info["status"]`` says
    which (``"tipped"``, ``"stuck"``, ``"collision"``). Each is checked at every tick, and a step ends at the tick
    that ends the episode. Truncated after ``max_steps`` (default 60 s: 600 steps of 0.1 s, 120 of 0.5 s).

    ## Arguments
    Those of ``RoverGrid-v0``, and ``render_mode="rgb_array"`` (the map panels). With ``scan_policy="on_demand"``
    the rover also stops to scan as RoverGrid's does, whenever undecided cells lie in the corridor ``lookahead`` m
    ahead of its bumper (checked at every tick): a full scan of the near plan from the chassis' true pose, taking
    no simulated time, as RoverGrid's stops take none. On the default schedule the nodding lines are its only scans
    after the first. ``dt`` (s) is how long a step
    holds its (v, ω) command: a whole multiple of the 0.1 s control tick, default one tick. A policy trained on the
    grid acts every 0.5 s there and should here too (``dt=0.5``, what ``evaluate-policy --env`` and
    experiments/mujoco_transfer.py pass): queried every tick instead, the grid policy turns back and forth on the
    spot until it times out. The wheels are re-steered and the scanner nods a line at every tick either way.
    ``shield=True`` puts each arc through the arc shield as on the grid, swept with the grid's kinematics from the
    chassis' pose at the step's start (the physics rover follows an arc with some slip).

    ## Seeding
    ``reset(seed=s)``: the same seed gives the same terrain, start, goal, scanner noise and physics.

    ## Version history
    * v0: the first release. Until 2026-12-18 its scanner cast from a level frame at the rover's (x, y, yaw);
      it now casts from the chassis' true pose (no policy has been trained or evaluated on v0, so its id stays).
      Until 2026-12-24 its wheels were fixed (skid steering): a turn on the spot reached 4–20 % of the commanded
      rate, and the planner on the ground truth timed out in a third of the transfer episodes; the wheels are
      now steered. Only the transfer table had been measured on the skid-steered rover, and it was measured again.
      Until 2026-12-24 (later that day) ``dt`` was fixed at one tick; it may now be a whole number of ticks (the
      default, and so every earlier figure, unchanged). Until 2026-12-24 (a later session) ``scan_policy=
      "on_demand"`` was accepted and ignored: no stop came, and the planner agent, whose guard waits for the stop
      that decides the ground ahead, timed out in 7 of 10 validation episodes. It now stops; the default
      schedule, and every figure measured on it, is unchanged.
    """

    env_name = "TerrainRL/RoverMujoco-v0"
    config_class = RoverMujocoConfig
    kinematic = False

    def __init__(self, render_mode: str | None = None, **kwargs):
        super().__init__(render_mode=render_mode, **kwargs)
        self._scenes: dict = {}
        self.scene = None

    # --- scene
    def _scene(self):
        import mujoco

        from ..sim.scene import build_scene

        key = self.terrain_seed
        scene = self._scenes.get(key)
        if scene is None:
            scene = build_scene(self.world.terrain, self.cfg.profile, timestep=PHYSICS_DT)
            if len(self._scenes) >= SCENE_CACHE:
                self._scenes.pop(next(iter(self._scenes)))
            self._scenes[key] = scene
            m = scene.model
            scene.ids = {
                "root_q": m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rover_root")],
                "root_v": m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rover_root")],
                "tilt_q": m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "tilt")],
                "body": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "rover"),
                "tyres": {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{w}_tyre") for w in WHEELS},
            }
            # per geom id: the rover's own, an obstacle primitive's, a tyre's (the contact test reads them by index)
            scene.is_rover, scene.is_obstacle, scene.is_tyre = (np.zeros(m.ngeom, bool) for _ in range(3))
            scene.is_rover[list(scene.rover_geoms)] = True
            scene.is_obstacle[list(scene.obstacle_geoms)] = True
            scene.is_tyre[list(scene.ids["tyres"])] = True
        return scene

    def _place(self, scene) -> None:
        import mujoco

        m, d = scene.model, scene.data
        mujoco.mj_resetData(m, d)
        half = self.cfg.profile.length / 2.0
        bx, by = self.x + half * math.cos(self.yaw), self.y + half * math.sin(self.yaw)
        ground = float(self.world.terrain.height_at(bx, by))
        q = scene.ids["root_q"]
        d.qpos[q:q + 3] = (bx, by, ground + 0.03)
        d.qpos[q + 3:q + 7] = (math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2))
        d.ctrl[:] = 0.0
        d.ctrl[4] = math.radians(self._tilts[0])
        d.qpos[scene.ids["tilt_q"]] = math.radians(self._tilts[0])
        mujoco.mj_forward(m, d)
        for _ in range(100):  # settle on the wheels
            mujoco.mj_step(m, d)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._new_episode(options)
        plan = self.cfg.scan_plan or _default_plan()
        self._tilts = np.concatenate([plan.tilt_angles_deg(), plan.tilt_angles_deg()[::-1]])
        self._beams = np.radians(plan.beam_angles_deg())
        self._line = 0
        self.scene = self._scene()
        self._place(self.scene)
        self._sync_pose()
        self._recent = deque(maxlen=STUCK_STEPS)
        return self._observation(), self._info()

    def _sync_pose(self) -> None:
        d = self.scene.data
        body = self.scene.ids["body"]
        mat = d.xmat[body].reshape(3, 3)
        yaw = math.atan2(mat[1, 0], mat[0, 0])
        half = self.cfg.profile.length / 2.0
        bx, by = float(d.xpos[body][0]), float(d.xpos[body][1])
        self.x, self.y, self.yaw = bx - half * math.cos(yaw), by - half * math.sin(yaw), yaw
        self._up = float(mat[2, 2])

    # --- sensing: one line per tick, and with scan_policy="on_demand" a stop whenever the ground ahead is undecided
    def _sense(self, force: bool = False) -> bool:
        """The reset's full scan (``force``: from a level frame at the start, before the rover is placed), or, with
        ``scan_policy="on_demand"``, a stop when one is due (:func:`~terrain_rl.envs.base.scan_due`): a full scan
        of the stop's plan from the chassis' true pose. Like RoverGrid's stops it takes no simulated time. On the
        schedule the nodding lines are the only scans."""
        if force:
            return super()._sense(force=True)
        if self.cfg.scan_policy != "on_demand" or self.sensed is None or not self._scan_due():
            return False
        pose = self._scanner_pose()
        return pose is not None and self._stop(pose)

    def _scanner_pose(self) -> Pose | None:
        """The scanner's base frame: the chassis body's own (origin on the ground below the mounting face), as MuJoCo
        has it now, pitched and rolled by the ground under the wheels; None where that origin is off the terrain."""
        d = self.scene.data
        body = self.scene.ids["body"]
        pose = Pose.from_matrix(d.xmat[body], d.xpos[body])
        # It rides half a rover length ahead: at the terrain's edge it is past the ground the simulator can place
        # it on while the rover itself is still on the map. It sees nothing there.
        return pose if math.isfinite(float(self.world.terrain.height_at(pose.x, pose.y))) else None

    def _measure_line(self) -> None:
        if self.sensed is None:
            return
        d = self.scene.data
        tilt = float(d.qpos[self.scene.ids["tilt_q"]])
        tilt = min(max(tilt, math.radians(-75.0)), math.radians(15.0))
        pose = self._scanner_pose()
        ok = np.zeros(0, dtype=bool)
        if pose is not None:
            lidar = SimulatedLidar(self.world.terrain, pose=pose, seed=self.sensed.rng)
            ranges, reasons, _ = lidar.measure_line(tilt, self._beams)
            ok = reasons == Reason.OK
        if ok.any():  # each line goes into the world map as it comes; the map decides once per half sweep
            origins, directions = sensor_rays(lidar.mount, self._beams[ok], np.array([tilt]))
            points = origins[0] + ranges[ok][:, None] * directions[0]
            self.sensed.fuse_points(lidar.pose.to_world(points), lidar.pose.to_world(origins[:1])[0], decide=False)
        self._line += 1
        if self._line % (len(self._tilts) // 2) == 0:
            self.sensed.fuse_points(np.zeros((0, 3)), None)
        next_tilt = self._tilts[self._line % len(self._tilts)]
        d.ctrl[4] = math.radians(next_tilt)

    # --- step
    def step(self, action):
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        v, w = self._command(action)
        driven = cost_driven = 0.0
        failed = reached = False
        for _ in range(self.cfg.ticks):
            ds, mean_cost, failed, reached = self._tick(v, w)
            driven += ds
            cost_driven += ds * mean_cost
            if failed or reached:
                break
        self.steps += 1
        # the reward of the whole step, as the grid scores its arc: progress, the cost along it, one time penalty
        reward = self._reward(driven, cost_driven / driven if driven > 0 else 0.0, failed, reached)
        terminated = failed or reached
        truncated = not terminated and self.steps >= self.cfg.max_steps
        if truncated:
            self.status = "timeout"
        return self._observation(), reward, terminated, truncated, self._info()

    def _tick(self, v: float, w: float) -> tuple[float, float, bool, bool]:
        """One 10 Hz control period under the command (v, ω): the wheels re-steered from their headings now, 50
        physics steps, the checks of the episode's end, and (unless it ended) the next LIDAR line. Returns (metres
        moved, mean cost under them, failed, reached); ``status`` says why a tick ended the episode."""
        import mujoco

        p = self.cfg.profile
        scene = self.scene
        m, d = scene.model, scene.data
        speeds, headings = wheel_commands(v, w, p, d.ctrl[STEER_CTRL:STEER_CTRL + 4])
        d.ctrl[:4] = speeds
        d.ctrl[STEER_CTRL:STEER_CTRL + 4] = headings
        x_prev, y_prev = self.x, self.y
        mujoco.mj_step(m, d, PHYSICS_STEPS)
        collided = self._collided()
        self._sync_pose()
        ds = math.hypot(self.x - x_prev, self.y - y_prev)
        vel = d.qvel[scene.ids["root_v"]:scene.ids["root_v"] + 6]
        self.v = float(vel[0] * math.cos(self.yaw) + vel[1] * math.sin(self.yaw))
        self.omega = float(vel[5])
        self.v = min(max(self.v, -p.max_speed), p.max_speed)
        self.omega = min(max(self.omega, -p.max_turn_rate), p.max_turn_rate)
        # Off the map where the world grid ends or the terrain's heightfield does (its edge lies half a cell
        # inside the grid's): beyond it there is no ground to stand on, scan or score.
        world = self.world
        cell = world.fine.cell_of(self.x, self.y)
        off_map = cell is None or not math.isfinite(world.terrain.height_at(self.x, self.y))
        crashed = not off_map and bool(world.blocked[cell])
        middle = world.fine.cell_of((self.x + x_prev) / 2, (self.y + y_prev) / 2)
        mean_cost = 1.0 if off_map or middle is None else float(world.cost[middle])
        self.path_cost += ds * (1.0 + PATH_COST_WEIGHT * mean_cost)
        self.path_length += ds
        self.path.append((self.x, self.y))
        self._recent.append((v, self.x, self.y))
        tipped = self._up < math.cos(TIP_ANGLE)
        stuck = (len(self._recent) == STUCK_STEPS and all(c > STUCK_SPEED for c, _, _ in self._recent)
                 and math.hypot(self._recent[-1][1] - self._recent[0][1],
                                self._recent[-1][2] - self._recent[0][2]) < STUCK_DISTANCE)
        failed = off_map or crashed or tipped or stuck or collided
        reached = not failed and math.hypot(self.goal[0] - self.x, self.goal[1] - self.y) <= self.cfg.goal_radius
        for flag, name in ((reached, "goal"), (stuck, "stuck"), (collided, "collision"), (tipped, "tipped"),
                           (crashed, "crash"), (off_map, "off_map")):
            if flag:
                self.status = name
        if not (failed or reached):
            self._measure_line()
            self._sense()
        return ds, mean_cost, failed, reached

    def _collided(self) -> bool:
        """Does a rover geom touch something it may not: anything but a tyre touching the outside world, or any
        rover geom touching an obstacle primitive?"""
        scene = self.scene
        if scene.data.ncon == 0:
            return False
        pairs = scene.data.contact.geom
        rover, obstacle, tyre = scene.is_rover, scene.is_obstacle, scene.is_tyre
        for a, b in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
            if np.any(rover[a] & ~rover[b] & (~tyre[a] | obstacle[b])):
                return True
        return False


def _default_plan():
    from .sensing import ENV_SCAN_PLAN

    return ENV_SCAN_PLAN
