"""A MuJoCo model of a :class:`~terrain_rl.sim.terrain.Terrain`: heightfield, obstacle geoms and a rover.

Built programmatically with ``mujoco.MjSpec``. Layout of the model (names are stable; the Gymnasium env and
the benchmarks code against them):

* geom ``terrain`` (group 0): the heightfield, MuJoCo's copy of ``Terrain.heightfield``;
* geoms ``obstacle_<i>`` (group 1) for primitive ``i`` of ``Terrain.primitives``; vegetation is group 2 and
  does not collide (grass gives way), everything else collides;
* body ``rover`` with a free joint ``rover_root``. Its frame *is* the REP-103 base frame of the sensor
  geometry: origin on the ground below the front mounting face, x forward, y left, z up. The chassis is a box
  behind the face (x from −length to 0) with its underside ``clearance`` above the ground; four wheels on hinge
  joints, each on its own steering knuckle (a vertical hinge ``<wheel>_steer``: the K10's all-wheel steering); a
  mast; and body ``lidar`` on hinge joint ``tilt`` about the lateral axis at the paper's pivot
  (``Mount().pivot``: 8.3 in forward of the face, 4.0 in below the 1 m top), positive = tilting up.
  Sites: ``base`` (base-frame origin), ``lidar`` (the tilt pivot, scan origin), ``lidar_top`` (1 m high).
  Every rover geom is in group 3, so ray casts exclude the rover with ``geomgroup=[1, 1, 1, 0, 1, 1]``
  (``bodyexclude`` excludes one body only).
* actuators, in this order (``ACTUATORS``): ``wheel_front_left``, ``wheel_front_right``, ``wheel_rear_left``,
  ``wheel_rear_right`` (velocity servos, ctrl = wheel angular velocity in rad/s, positive drives forward),
  then ``tilt`` (position servo, ctrl = tilt angle in rad, −75° … +15°), then the four steering servos
  ``<wheel>_steer`` (position servos, ctrl = the wheel's heading from the chassis' x axis in rad, ±95°).
  Skid steering (fixed wheels) was the first model: with this footprint's wheelbase about its track and grippy
  tyres, the lateral scrub of four fixed wheels held a turn on the spot to 4–20 % of the commanded rate.

Masses: the rover's total mass is ``RoverProfile.mass`` (the scanner 4.5 kg, wheels 5 kg and knuckles 0.5 kg
each, the rest the chassis and mast).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..rangeimage import TILT_MAX_DEG, TILT_MIN_DEG, Mount
from ..rover import K10, RoverProfile
from .terrain import Terrain

ROVER_GROUP = 3
OBSTACLE_GROUP = 1
VEGETATION_GROUP = 2
#: geomgroup for ray casts that must not see the rover.
RAY_GROUPS = np.array([1, 1, 1, 0, 1, 1], dtype=np.uint8)

WHEELS = ("wheel_front_left", "wheel_front_right", "wheel_rear_left", "wheel_rear_right")
ACTUATORS = (*WHEELS, "tilt", *(f"{w}_steer" for w in WHEELS))

SCANNER_MASS = 4.5
WHEEL_MASS = 5.0
#: Each wheel's steering knuckle (kg) and how far it turns either way (a little past the ±90° the commands use).
STEER_MASS = 0.5
STEER_LIMIT = math.radians(95.0)
#: LMS200 housing, m: width (lateral), depth (forward), height.
SCANNER_BOX = (0.155, 0.156, 0.210)


def wheel_half_width(rover: RoverProfile) -> float:
    """Half a tyre's width (m)."""
    return min(0.08, rover.width / 6)


def wheel_offsets(rover: RoverProfile) -> tuple[tuple[float, float], ...]:
    """Each wheel's contact point (x forward, y left, m) from the chassis centre, in :data:`WHEELS` order: the
    wheels a radius in from the footprint's front and back, a tyre's half width in from its sides."""
    x, y = rover.length / 2 - rover.wheel_radius, rover.width / 2 - wheel_half_width(rover)
    return tuple(((x if "front" in name else -x), (y if "left" in name else -y)) for name in WHEELS)

_SHAPE_TYPES = {"sphere": "mjGEOM_SPHERE", "capsule": "mjGEOM_CAPSULE", "cylinder": "mjGEOM_CYLINDER",
                "box": "mjGEOM_BOX"}


@dataclass
class Scene:
    """A compiled model and its data, plus the ids that map MuJoCo geoms back to the terrain."""

    model: object
    data: object
    terrain: Terrain
    rover: RoverProfile
    mount: Mount
    terrain_geom: int
    obstacle_geoms: np.ndarray  # geom id of primitive i
    rover_geoms: np.ndarray
    actuators: tuple = ACTUATORS
    _geom_to_target: np.ndarray = field(default=None, repr=False)

    def target_of_geom(self, geom_ids) -> np.ndarray:
        """Map MuJoCo geom ids to ray-caster targets: −1 none, 0 heightfield, i + 1 primitive i, −2 rover."""
        ids = np.asarray(geom_ids)
        out = np.full(ids.shape, -1, dtype=np.int32)
        valid = ids >= 0
        out[valid] = self._geom_to_target[ids[valid]]
        return out

    def site_pos(self, name: str) -> np.ndarray:
        import mujoco

        return self.data.site_xpos[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)].copy()

    def rover_pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) of the base frame in the world."""
        import mujoco

        body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "rover")
        pos = self.data.xpos[body]
        mat = self.data.xmat[body].reshape(3, 3)
        return float(pos[0]), float(pos[1]), math.atan2(mat[1, 0], mat[0, 0])

    def multi_ray(self, origin, directions, cutoff: float = 1e6):
        """``mj_multiRay`` from one point with the rover excluded: (distance, geom id), −1 where missed."""
        import mujoco

        dirs = np.ascontiguousarray(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
        n = dirs.shape[0]
        geomid = np.zeros(n, dtype=np.int32)
        dist = np.zeros(n, dtype=np.float64)
        mujoco.mj_multiRay(self.model, self.data, np.asarray(origin, dtype=np.float64), dirs.ravel(),
                           RAY_GROUPS, 1, -1, geomid, dist, None, n, cutoff)
        return dist, geomid


def build_scene(terrain: Terrain, rover: RoverProfile = K10, mount: Mount | None = None, pose=None,
                timestep: float = 0.004) -> Scene:
    """Compile the terrain and a rover into a MuJoCo model; ``mj_forward`` has been called.

    Args:
        terrain: the :class:`Terrain`.
        rover: the :class:`RoverProfile` (footprint, clearance, mass, wheel radius).
        mount: the scanner mount geometry (default the paper's).
        pose: (x, y, yaw) of the base frame; default ``terrain.start``.
        timestep: physics step, s.
    """
    import mujoco

    if not isinstance(terrain, Terrain):
        raise InputError(f"build_scene needs a Terrain, got {type(terrain).__name__}")
    if not isinstance(rover, RoverProfile):
        raise InputError(f"rover must be a RoverProfile, got {type(rover).__name__}")
    mount = Mount() if mount is None else mount
    x, y, yaw = terrain.start if pose is None else pose
    ground = terrain.height_at(x, y)
    if not np.isfinite(ground):
        raise InputError(f"the rover pose ({x:g}, {y:g}) is outside the terrain")

    spec = mujoco.MjSpec()
    spec.modelname = f"terrain_rl_{terrain.preset or 'terrain'}"
    spec.option.timestep = timestep
    spec.compiler.degree = False  # every angle below is in radians
    hf = terrain.heightfield
    spec.add_hfield(name="terrain", nrow=hf.nrow, ncol=hf.ncol, size=list(hf.size),
                    userdata=hf.data.ravel().astype(float).tolist())
    world = spec.worldbody
    world.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain", pos=list(hf.pos),
                   group=0, rgba=[0.6, 0.58, 0.55, 1], friction=[1.0, 0.01, 0.001])
    world.add_light(pos=[0, 0, 20], dir=[0, 0, -1])
    for i, prim in enumerate(terrain.primitives):
        vegetation = prim.name == "vegetation"
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(prim.mat, dtype=float))
        size = list(prim.size)
        world.add_geom(name=f"obstacle_{i}", type=getattr(mujoco.mjtGeom, _SHAPE_TYPES[prim.shape]),
                       pos=list(prim.pos), quat=quat.tolist(), size=size,
                       group=VEGETATION_GROUP if vegetation else OBSTACLE_GROUP,
                       contype=0 if vegetation else 1, conaffinity=0 if vegetation else 1,
                       rgba=[0.2, 0.6, 0.2, 1] if vegetation else [0.5, 0.45, 0.4, 1])

    body = world.add_body(name="rover", pos=[x, y, ground + 0.01], quat=[math.cos(yaw / 2), 0, 0,
                                                                           math.sin(yaw / 2)])
    body.add_freejoint(name="rover_root")
    length, width, r = rover.length, rover.width, rover.wheel_radius
    tyre_half_width = wheel_half_width(rover)
    chassis_mass = rover.mass - SCANNER_MASS - 4 * (WHEEL_MASS + STEER_MASS)
    if chassis_mass <= 0:
        raise InputError(f"RoverProfile.mass {rover.mass:g} kg is too small for a scanner and four steered wheels "
                         f"({SCANNER_MASS + 4 * (WHEEL_MASS + STEER_MASS):g} kg)")
    chassis_half = [length / 2, width / 2 - 2 * tyre_half_width, 0.08]
    chassis_z = rover.clearance + chassis_half[2]
    common = {"group": ROVER_GROUP, "rgba": [0.8, 0.8, 0.85, 1]}
    body.add_geom(name="chassis", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[-length / 2, 0, chassis_z],
                  size=chassis_half, mass=chassis_mass * 0.9 - 0.5, **common)
    top = mount.top_height
    pivot = mount.pivot
    mast_top = max(pivot[2] - SCANNER_BOX[2] / 2, chassis_z + 0.1)
    body.add_geom(name="mast", type=mujoco.mjtGeom.mjGEOM_BOX,
                  pos=[-0.04, 0, (chassis_z + chassis_half[2] + mast_top) / 2],
                  size=[0.03, 0.05, max((mast_top - chassis_z - chassis_half[2]) / 2, 0.01)],
                  mass=chassis_mass * 0.1, **common)
    body.add_geom(name="mount_arm", type=mujoco.mjtGeom.mjGEOM_BOX,
                  pos=[pivot[0] / 2 - 0.02, 0, mast_top - 0.02], size=[pivot[0] / 2 + 0.02, 0.04, 0.015],
                  mass=0.5, **common)
    body.add_site(name="base", pos=[0, 0, 0])
    body.add_site(name="chassis_center", pos=[-length / 2, 0, chassis_z])
    body.add_site(name="lidar_top", pos=[pivot[0], 0, top])
    wheel_quat = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0]  # cylinder axis z → y
    for name, (wx, wy) in zip(WHEELS, wheel_offsets(rover), strict=True):
        steer = body.add_body(name=f"{name}_steer", pos=[-length / 2 + wx, wy, r])
        steer.mass = STEER_MASS
        steer.inertia = [0.01, 0.01, 0.01]
        steer.explicitinertial = True
        steer.add_joint(name=f"{name}_steer", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], damping=2.0,
                        range=[-STEER_LIMIT, STEER_LIMIT], limited=True)
        wheel = steer.add_body(name=name, pos=[0, 0, 0])
        wheel.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0], damping=0.5)
        spec.add_exclude(bodyname1="rover", bodyname2=name)  # the tyre runs beside the chassis, not through it
        wheel.add_geom(name=f"{name}_tyre", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, tyre_half_width, 0],
                       quat=wheel_quat, mass=WHEEL_MASS, friction=[1.2, 0.02, 0.001], group=ROVER_GROUP,
                       rgba=[0.15, 0.15, 0.15, 1])
    lidar = body.add_body(name="lidar", pos=list(pivot))
    # axis −y: a positive angle pitches the scan plane up, as the paper's φ
    lidar.add_joint(name="tilt", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, -1, 0], damping=2.0,
                    range=[math.radians(TILT_MIN_DEG), math.radians(TILT_MAX_DEG)], limited=True)
    lidar.add_geom(name="lidar_housing", type=mujoco.mjtGeom.mjGEOM_BOX,
                   size=[SCANNER_BOX[1] / 2, SCANNER_BOX[0] / 2, SCANNER_BOX[2] / 2], mass=SCANNER_MASS,
                   group=ROVER_GROUP, rgba=[0.9, 0.8, 0.2, 1])
    lidar.add_site(name="lidar", pos=[0, 0, 0])

    wheel_torque = 60.0
    for name in WHEELS:
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_velocity(kv=40.0)
        act.forcerange = [-wheel_torque, wheel_torque]
        act.forcelimited = True
        act.ctrlrange = [-rover.max_speed / r * 1.5, rover.max_speed / r * 1.5]
        act.ctrllimited = True
    tilt = spec.add_actuator(name="tilt", target="tilt", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    tilt.set_to_position(kp=200.0, kv=10.0)
    tilt.ctrlrange = [math.radians(TILT_MIN_DEG), math.radians(TILT_MAX_DEG)]
    tilt.ctrllimited = True
    for name in WHEELS:
        act = spec.add_actuator(name=f"{name}_steer", target=f"{name}_steer", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=300.0, kv=10.0)
        act.ctrlrange = [-STEER_LIMIT, STEER_LIMIT]
        act.ctrllimited = True

    model = spec.compile()
    if not np.array_equal(np.asarray(model.hfield_data, dtype=np.float32), hf.data.ravel()):
        raise RuntimeError("MuJoCo changed the heightfield data while compiling; the ray caster would disagree")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)

    def gid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

    obstacle = np.array([gid(f"obstacle_{i}") for i in range(len(terrain.primitives))], dtype=np.int64)
    rover_geoms = np.nonzero(np.asarray(model.geom_group) == ROVER_GROUP)[0]
    mapping = np.full(model.ngeom, -1, dtype=np.int32)
    mapping[gid("terrain")] = 0
    mapping[obstacle] = np.arange(1, len(obstacle) + 1)
    mapping[rover_geoms] = -2
    return Scene(model=model, data=data, terrain=terrain, rover=rover, mount=mount, terrain_geom=gid("terrain"),
                 obstacle_geoms=obstacle, rover_geoms=rover_geoms, _geom_to_target=mapping)
