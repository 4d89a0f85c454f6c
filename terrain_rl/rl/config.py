"""Training configs: RL-Baselines3-Zoo-style YAML, read and validated.

A config has one top-level key, the env id, holding ``n_envs``, ``n_timesteps``, ``policy``
(``MultiInputPolicy``), ``policy_kwargs`` (a ``dict(...)`` string as in the Zoo, or a mapping), ``env_kwargs``,
every PPO argument by its SB3 name, and the trainer's own keys (:data:`OWN_KEYS`). A key that is neither raises
:class:`~terrain_rl.errors.InputError` naming it and the valid ones. ``policy_kwargs`` are rebuilt for every
model, because SB3 mutates the dict it is given.
"""

from __future__ import annotations

import ast
import copy
import inspect
from dataclasses import dataclass
from pathlib import Path

from ..errors import FileFormatError, InputError

ENV_ID = "TerrainRL/RoverGrid-v0"
MUJOCO_ENV_ID = "TerrainRL/RoverMujoco-v0"
#: The envs a config may train in: the grid envs, v0 (the reproduction task) and v1 (the realistic one), and the
#: MuJoCo rover (fine-tuning a grid-trained policy in physics: one process per env, ``vec_env: subproc``).
TRAIN_ENV_IDS = (ENV_ID, "TerrainRL/RoverGrid-v1", MUJOCO_ENV_ID)

#: Keys of a config that are not PPO arguments.
OWN_KEYS = ("n_envs", "n_timesteps", "policy", "policy_kwargs", "env_kwargs", "vec_env", "eval_freq",
            "eval_episodes", "eval_envs", "checkpoint_freq", "torch_threads", "seed", "env_workers")
VEC_ENVS = ("native", "subproc")
#: PPO arguments the config may not set (the trainer owns them).
RESERVED = ("self", "policy", "env", "tensorboard_log", "policy_kwargs", "verbose", "seed", "device",
            "_init_setup_model")


#: PPO arguments that may be a Zoo-style linear schedule ``lin_<initial value>``.
SCHEDULED = ("learning_rate", "clip_range")


def _schedule(value):
    if isinstance(value, str):
        if not value.startswith("lin_"):
            raise InputError(f"a schedule is written lin_<initial value> (e.g. lin_3e-4), got {value!r}")
        try:
            initial = float(value[4:])
        except ValueError:
            raise InputError(f"a schedule is written lin_<initial value> (e.g. lin_3e-4), got {value!r}") from None
        return _Linear(initial)
    return value


class _Linear:
    """``initial × progress_remaining`` (1 → 0 over training), as the Zoo's ``lin_`` schedules."""

    def __init__(self, initial: float):
        self.initial = initial

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


def ppo_keys() -> tuple[str, ...]:
    from stable_baselines3 import PPO

    return tuple(k for k in inspect.signature(PPO.__init__).parameters if k not in RESERVED)


def small_cnn_class():
    """:class:`terrain_rl.rl.policy.SmallCNN`, imported on first use so that reading a config needs no torch."""
    from .policy import SmallCNN

    return SmallCNN


# ---------------------------------------------------------------------------------------------------------
# policy_kwargs: the Zoo's dict(...) strings

_ACTIVATIONS = {"nn.ReLU": "ReLU", "nn.Tanh": "Tanh", "nn.ELU": "ELU", "nn.LeakyReLU": "LeakyReLU"}


def _literal(node):
    """A restricted evaluation of a Zoo ``policy_kwargs`` string: literals, dict(...) and nn activations."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_literal(e) for e in node.elts]
    if isinstance(node, ast.Dict):
        return {_literal(k): _literal(v) for k, v in zip(node.keys, node.values, strict=True)}
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
        return {kw.arg: _literal(kw.value) for kw in node.keywords}
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        name = f"{node.value.id}.{node.attr}"
        if name in _ACTIVATIONS:
            return ("activation", _ACTIVATIONS[name])
    raise InputError(f"policy_kwargs may hold only numbers, strings, lists, dict(...) and {sorted(_ACTIVATIONS)}; "
                     f"cannot read {ast.unparse(node)!r}")


def parse_policy_kwargs(value) -> dict:
    if value is None:
        return {}
    if isinstance(value, str):
        try:
            tree = ast.parse(value, mode="eval")
        except SyntaxError as exc:
            raise InputError(f"policy_kwargs is not a valid dict(...) expression: {exc.msg}") from None
        value = _literal(tree.body)
    if not isinstance(value, dict):
        raise InputError(f"policy_kwargs must be a mapping or a dict(...) string, got {type(value).__name__}")
    return value


def _materialise(value):
    from torch import nn

    if isinstance(value, tuple) and len(value) == 2 and value[0] == "activation":
        return getattr(nn, value[1])
    if isinstance(value, dict):
        return {k: _materialise(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_materialise(v) for v in value]
    return value


# ---------------------------------------------------------------------------------------------------------
# The config


@dataclass
class TrainConfig:
    """A validated config: the env id, the trainer's own keys, PPO's keyword arguments."""

    env_id: str
    own: dict
    ppo: dict
    source: str = ""

    def policy_kwargs(self) -> dict:
        """A fresh ``policy_kwargs`` dict (SB3 mutates the one it is given), with the small CNN."""
        kwargs = _materialise(copy.deepcopy(parse_policy_kwargs(self.own.get("policy_kwargs"))))
        kwargs.setdefault("features_extractor_class", small_cnn_class())
        return kwargs

    def env_kwargs(self) -> dict:
        return copy.deepcopy(dict(self.own.get("env_kwargs") or {}))

    def decision_period(self) -> float:
        """Seconds each of the policy's actions was held in training: its env's ``dt``."""
        given = self.own.get("env_kwargs") or {}
        if "dt" in given:
            return float(given["dt"])
        from ..envs import config_class

        return float(config_class(self.env_id).dt)

    def env_kwargs_for(self, env_id: str) -> dict:
        """The env arguments that run this config's policy in ``env_id``: its own and, in an env other than the
        one it trained in, the period it learned to act at (``dt``). RoverMujoco-v0's own step is one 10 Hz
        control tick; a grid policy (0.5 s) queried five times as often turns back and forth on the spot."""
        kwargs = self.env_kwargs()
        if env_id != self.env_id:
            kwargs.setdefault("dt", self.decision_period())
        return kwargs

    def ppo_kwargs(self) -> dict:
        """PPO's keyword arguments, with the Zoo's ``lin_<value>`` schedules as functions of progress."""
        return {k: _schedule(v) if k in SCHEDULED else v for k, v in self.ppo.items()}

    def to_dict(self) -> dict:
        return {self.env_id: {**self.own, **self.ppo}}

    def to_yaml(self) -> str:
        """The config as YAML that :func:`load_config` reads back to the same config."""
        import yaml

        return yaml.safe_dump(self.to_dict(), sort_keys=False)


def read_yaml(path, what: str = "config file"):
    """A YAML file's content (safe loader); a missing file or bad YAML names the file."""
    import yaml

    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: no such {what}") from None
    except yaml.YAMLError as exc:
        raise FileFormatError(f"{path}: not valid YAML ({exc})") from None


def load_config(path) -> TrainConfig:
    """Read and validate a Zoo-style YAML config (see the module docstring)."""
    return config_from_dict(read_yaml(path), source=str(path))


def _check_env_kwargs(env_id: str, env_kwargs: dict, source: str) -> None:
    """Refuse env arguments the env does not take (or values it refuses) when the config is read, not an hour
    into a sweep; the terrain seeds are the trainer's (it sets the training and validation sets)."""
    from ..envs import config_class

    kwargs = {k: v for k, v in env_kwargs.items() if k != "terrain_seeds"}
    try:
        config_class(env_id).from_kwargs(env_id, kwargs)
    except InputError as exc:
        raise InputError(f"{source}: env_kwargs: {exc}") from None


def config_from_dict(data, source: str = "config") -> TrainConfig:
    if not isinstance(data, dict) or len(data) != 1:
        raise InputError(f"{source}: a config has one top-level key, the env id (e.g. {ENV_ID}:), holding the "
                         "hyperparameters")
    (env_id, params), = data.items()
    from gymnasium.envs.registration import registry

    import terrain_rl.envs  # noqa: F401  (registers the ids)

    if env_id not in registry:
        known = sorted(k for k in registry if k.startswith("TerrainRL/"))
        raise InputError(f"{source}: unknown env id {env_id!r}; terrain_rl registers {', '.join(known)}")
    if env_id not in TRAIN_ENV_IDS:
        raise InputError(f"{source}: training is supported on {', '.join(TRAIN_ENV_IDS)}, got {env_id!r}")
    params = dict(params or {})
    valid = set(OWN_KEYS) | set(ppo_keys())
    unknown = sorted(set(params) - valid)
    if unknown:
        raise InputError(f"{source}: unknown config key(s) {', '.join(unknown)}; stable-baselines3 PPO and the "
                         f"trainer accept {', '.join(sorted(valid))}")
    own = {k: params.pop(k) for k in list(params) if k in OWN_KEYS}
    own.setdefault("n_envs", 16)
    own.setdefault("n_timesteps", 100_000)
    own.setdefault("policy", "MultiInputPolicy")
    own.setdefault("vec_env", "native")
    own.setdefault("eval_freq", 20_000)
    own.setdefault("eval_episodes", 50)
    own.setdefault("eval_envs", 10)
    own.setdefault("checkpoint_freq", 50_000)
    own.setdefault("torch_threads", 1)
    own.setdefault("env_workers", 1)
    own.setdefault("seed", 0)
    if own["policy"] != "MultiInputPolicy":
        raise InputError(f"{source}: policy must be MultiInputPolicy (the observation is a Dict), got "
                         f"{own['policy']!r}")
    if own["vec_env"] not in VEC_ENVS:
        raise InputError(f"{source}: vec_env must be one of {VEC_ENVS}, got {own['vec_env']!r}")
    for key in ("n_envs", "n_timesteps", "eval_freq", "eval_episodes", "eval_envs", "checkpoint_freq",
                "torch_threads", "env_workers"):
        value = own[key]
        if not isinstance(value, (int, float)) or int(value) != value or value < 1:
            raise InputError(f"{source}: {key} must be a whole number ≥ 1, got {value!r}")
        own[key] = int(value)
    if own["env_workers"] != 1 and (own["vec_env"] != "native" or own["env_workers"] > own["n_envs"]):
        raise InputError(f"{source}: env_workers ({own['env_workers']}) splits the native batched env's n_envs "
                         f"({own['n_envs']}) rovers over processes: it needs vec_env: native and at most n_envs "
                         "workers")
    if not isinstance(own.get("env_kwargs") or {}, dict):
        raise InputError(f"{source}: env_kwargs must be a mapping of env arguments")
    if env_id == MUJOCO_ENV_ID and own["vec_env"] != "subproc":
        raise InputError(f"{source}: {env_id} has no batched env (each rover is its own physics model): set "
                         "vec_env: subproc, one process per env")
    _check_env_kwargs(env_id, own.get("env_kwargs") or {}, source)
    parse_policy_kwargs(own.get("policy_kwargs"))
    for key in SCHEDULED:
        if key in params:
            _schedule(params[key])
    return TrainConfig(env_id=env_id, own=own, ppo=params, source=source)


def config_for_model(model_path, config_path=None) -> TrainConfig | None:
    """The config a model was trained with: from ``config_path``; else, for a policy weights ``.npz``, the
    config in its header; else ``MODEL.yaml`` or the run's ``config.yaml`` beside the model; None if none."""
    model_path = Path(model_path)
    if not config_path and model_path.suffix.lower() == ".npz" and model_path.is_file():
        from .policy import read_policy_config

        return read_policy_config(model_path)
    candidates = [Path(config_path)] if config_path else [model_path.with_suffix(".yaml"),
                                                          model_path.parent / "config.yaml"]
    for path in candidates:
        if path.is_file():
            return load_config(path)
    if config_path:
        raise InputError(f"{config_path}: no such config file")
    return None
