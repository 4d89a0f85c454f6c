"""Gymnasium rover environments on the cost map; importing this module registers them.

    import gymnasium as gym
    import terrain_rl.envs  # noqa: F401  (registers the ids)
    env = gym.make("TerrainRL/RoverGrid-v0", sensing="lidar", action_type="arcs")

* ``TerrainRL/RoverGrid-v0`` (:class:`RoverGridEnv`): unicycle kinematics, numpy steps between LIDAR stops;
* ``TerrainRL/RoverMujoco-v0`` (:class:`RoverMujocoEnv`): the simulator's MuJoCo rover on its heightfield;
* :class:`RoverGridVectorEnv`: N rovers stepped in one numpy call (a Gymnasium 1.x ``VectorEnv``), also what
  ``gym.make_vec("TerrainRL/RoverGrid-v0", num_envs=N, vectorization_mode="vector_entry_point")`` builds;
  :class:`SB3VecEnvAdapter` presents it to stable-baselines3.

Terrain seeds are split into :data:`POLICY_TRAIN_SEEDS`, ``POLICY_VALIDATION_SEEDS`` (model selection during
training) and :data:`POLICY_HELDOUT_SEEDS` (the reported evaluation); the three never overlap.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from .rover_grid import RoverGridEnv
from .world import POLICY_HELDOUT_SEEDS, POLICY_TRAIN_SEEDS, World, get_world, path_cost

GRID_ID = "TerrainRL/RoverGrid-v0"
MUJOCO_ID = "TerrainRL/RoverMujoco-v0"

if GRID_ID not in registry:
    register(id=GRID_ID, entry_point="terrain_rl.envs.rover_grid:RoverGridEnv",
             vector_entry_point="terrain_rl.envs.vector:RoverGridVectorEnv")
if MUJOCO_ID not in registry:
    register(id=MUJOCO_ID, entry_point="terrain_rl.envs.rover_mujoco:RoverMujocoEnv")


def __getattr__(name):
    # the vector env and the MuJoCo env load on first use (MuJoCo is a heavy import)
    if name == "RoverGridVectorEnv":
        from .vector import RoverGridVectorEnv

        return RoverGridVectorEnv
    if name == "SB3VecEnvAdapter":
        from .sb3 import SB3VecEnvAdapter

        return SB3VecEnvAdapter
    if name == "RoverMujocoEnv":
        from .rover_mujoco import RoverMujocoEnv

        return RoverMujocoEnv
    raise AttributeError(name)


__all__ = ["GRID_ID", "MUJOCO_ID", "POLICY_HELDOUT_SEEDS", "POLICY_TRAIN_SEEDS", "RoverGridEnv",
           "RoverGridVectorEnv", "RoverMujocoEnv", "SB3VecEnvAdapter", "World", "get_world", "path_cost"]
