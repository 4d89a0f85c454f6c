"""A thin adapter of :class:`~terrain_rl.envs.vector.RoverGridVectorEnv` to stable-baselines3's ``VecEnv``.

SB3 has its own vectorised API (``step_async``/``step_wait``, ``dones``, a list of info dicts with
``terminal_observation``); the batched env already resets in the same step, so the adapter only reshapes.
Imports stable-baselines3, so it is loaded on first use.
"""

from __future__ import annotations

import time

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .vector import STATUS, RoverGridVectorEnv


class SB3VecEnvAdapter(VecEnv):
    """SB3 ``VecEnv`` over a :class:`RoverGridVectorEnv` (or the arguments to build one)."""

    def __init__(self, env: RoverGridVectorEnv | None = None, num_envs: int = 8, **kwargs):
        self.venv = RoverGridVectorEnv(num_envs=num_envs, **kwargs) if env is None else env
        super().__init__(self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self.render_mode = self.venv.render_mode
        self._actions = None
        self._seed = None
        #: Seconds spent inside the env (resets and steps): a training run's env share of its time.
        self.env_seconds = 0.0

    def reset(self):
        began = time.perf_counter()
        obs, _ = self.venv.reset(seed=self._seed)
        self.env_seconds += time.perf_counter() - began
        self._seed = None
        return obs

    def seed(self, seed=None):
        self._seed = seed
        return [seed] * self.num_envs

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        began = time.perf_counter()
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        self.env_seconds += time.perf_counter() - began
        dones = terminated | truncated
        out = [{} for _ in range(self.num_envs)]
        if dones.any():
            final, fin = infos["final_obs"], infos["final_info"]
            for i in np.nonzero(dones)[0]:
                out[i] = {
                    "terminal_observation": {k: v[i] for k, v in final.items()},
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                    "is_success": bool(fin["is_success"][i]),
                    "status": STATUS[int(fin["status"][i])],
                    "path_cost": float(fin["path_cost"][i]),
                    "path_length": float(fin["path_length"][i]),
                    "terrain_seed": int(fin["terrain_seed"][i]),
                }
        return obs, rewards.astype(np.float32), dones, out

    def close(self):
        self.venv.close()

    def get_images(self):
        return [self.venv.render()]

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))
