"""Gymnasium rover environments on the cost map; importing this module registers them.

    import gymnasium as gym
    import terrain_rl.envs  # noqa: F401  (registers the ids)
    env = gym.make("TerrainRL/RoverGrid-v0", sensing="lidar", action_type="arcs")

* ``TerrainRL/RoverGrid-v0`` (:class:`RoverGridEnv`): unicycle kinematics, numpy steps between LIDAR stops;
* ``TerrainRL/RoverGrid-v1`` (:class:`RoverGridV1Env`): the same rover on the realistic task, 8 … 20 m missions on
  32 m terrains, lunar and field mixed, scan-on-demand stops (v0 stays for reproduction);
* ``TerrainRL/RoverMujoco-v0`` (:class:`RoverMujocoEnv`): the simulator's MuJoCo rover on its heightfield;
* :class:`RoverGridVectorEnv`: N rovers stepped in one numpy call (a Gymnasium 1.x ``VectorEnv``), also what
  ``gym.make_vec("TerrainRL/RoverGrid-v0", num_envs=N, vectorization_mode="vector_entry_point")`` builds;
  :class:`SB3VecEnvAdapter` presents it to stable-baselines3.

Terrain seeds are split into :data:`POLICY_TRAIN_SEEDS`, ``POLICY_VALIDATION_SEEDS`` (model selection during
training) and :data:`POLICY_HELDOUT_SEEDS` (the reported evaluation); the three never overlap.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from .rover_grid import RoverGridEnv, RoverGridV1Env
from .world import POLICY_HELDOUT_SEEDS, POLICY_TRAIN_SEEDS, World, get_world, path_cost

GRID_ID = "TerrainRL/RoverGrid-v0"
GRID_V1_ID = "TerrainRL/RoverGrid-v1"
#: The grid envs, which policies train in.
GRID_IDS = (GRID_ID, GRID_V1_ID)
MUJOCO_ID = "TerrainRL/RoverMujoco-v0"

if GRID_ID not in registry:
    register(id=GRID_ID, entry_point="terrain_rl.envs.rover_grid:RoverGridEnv",
             vector_entry_point="terrain_rl.envs.vector:RoverGridVectorEnv")
if GRID_V1_ID not in registry:
    register(id=GRID_V1_ID, entry_point="terrain_rl.envs.rover_grid:RoverGridV1Env",
             vector_entry_point="terrain_rl.envs.vector:RoverGridV1VectorEnv")
if MUJOCO_ID not in registry:
    register(id=MUJOCO_ID, entry_point="terrain_rl.envs.rover_mujoco:RoverMujocoEnv")


def make_env(env_id: str, **kwargs):
    """``gym.make(env_id, **kwargs)``, without Gymnasium's warning that v0 is out of date: v0 stays on purpose,
    for the published v0 figures and the policies trained there."""
    import warnings

    import gymnasium as gym

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*is out of date.*")
        return gym.make(env_id, **kwargs)


def config_class(env_id: str):
    """The arguments' dataclass of an env id: v1's own defaults (:class:`~terrain_rl.envs.base.RoverConfigV1`),
    the MuJoCo env's (:class:`~terrain_rl.envs.rover_mujoco.RoverMujocoConfig`: v0's with its own step), else
    v0's (:class:`~terrain_rl.envs.base.RoverConfig`)."""
    if env_id == MUJOCO_ID:
        from .rover_mujoco import RoverMujocoConfig  # not at import: it loads the MuJoCo scene's module

        return RoverMujocoConfig
    return RoverGridV1Env.config_class if env_id == GRID_V1_ID else RoverGridEnv.config_class


def make_vector_env(env_id: str, num_envs: int, workers: int = 1, **kwargs):
    """The batched env of a grid env id (:data:`GRID_IDS`): ``num_envs`` rovers in one ``VectorEnv``, stepped in
    this process, or with ``workers`` > 1 split over that many processes
    (:class:`~terrain_rl.envs.shards.ShardedVectorEnv`: the LIDAR stops on every core)."""
    from ..errors import InputError
    from .vector import RoverGridV1VectorEnv, RoverGridVectorEnv

    classes = {GRID_ID: RoverGridVectorEnv, GRID_V1_ID: RoverGridV1VectorEnv}
    if env_id not in classes:
        raise InputError(f"a batched env is made for {', '.join(classes)}, got {env_id!r}")
    if int(workers) != workers or workers < 1:
        raise InputError(f"workers must be a whole number ≥ 1, got {workers!r}")
    if workers > 1:
        from .shards import ShardedVectorEnv

        return ShardedVectorEnv(env_id, num_envs, int(workers), **kwargs)
    return classes[env_id](num_envs=num_envs, **kwargs)


def __getattr__(name):
    # the vector env and the MuJoCo env load on first use (MuJoCo is a heavy import)
    if name == "RoverGridVectorEnv":
        from .vector import RoverGridVectorEnv

        return RoverGridVectorEnv
    if name == "RoverGridV1VectorEnv":
        from .vector import RoverGridV1VectorEnv

        return RoverGridV1VectorEnv
    if name == "SB3VecEnvAdapter":
        from .sb3 import SB3VecEnvAdapter

        return SB3VecEnvAdapter
    if name == "RoverMujocoEnv":
        from .rover_mujoco import RoverMujocoEnv

        return RoverMujocoEnv
    raise AttributeError(name)


__all__ = ["GRID_ID", "GRID_IDS", "GRID_V1_ID", "MUJOCO_ID", "POLICY_HELDOUT_SEEDS", "POLICY_TRAIN_SEEDS",
           "RoverGridEnv", "RoverGridV1Env", "RoverGridV1VectorEnv", "RoverGridVectorEnv", "RoverMujocoEnv",
           "SB3VecEnvAdapter", "World", "config_class", "get_world", "make_env", "make_vector_env", "path_cost"]
