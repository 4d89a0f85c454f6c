"""The rover policy: its features extractor, and saving and loading it.

This is the one module of :mod:`terrain_rl.rl` that imports torch when it is imported; config, train, evaluate
and report import it on first use, so reading a config or a report needs no torch.

**Two file formats.** A *policy weights file* (``.npz``, :func:`save_policy` / :func:`load_policy`) holds the
policy network's tensors as plain arrays and a JSON header with the training config's YAML and the spaces; it
is read with ``allow_pickle=False`` and the network is rebuilt from the config, so loading it cannot run code.
It is what ``terrain-rl train`` writes beside its checkpoints (``best_policy.npz``, ``final_policy.npz``), what
``evaluate-policy`` and :func:`load_agent` load by default, and the format the shipped policy comes in.
Stable-baselines3's own ``.zip`` (needed to resume training with the optimiser's state) is unpickled when
loaded, so a crafted file can run code: :func:`load_model` refuses it unless ``trust_pickle=True``
(``--trust-pickle``), and then warns.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from ..errors import FileFormatError, InputError
from .spaces import describe_space


class SmallCNN(BaseFeaturesExtractor):
    """Three strided 3 × 3 convolutions over the (3, 32, 32) map crop, concatenated with goal and speed.

    SB3's NatureCNN needs crops of 36 × 36 or more (its 8 × 8 stride-4 first layer); this one works from 8 × 8
    up and has about 80 k parameters at the default sizes.

    Args:
        observation_space: the env's ``Dict`` space (``"map"`` plus flat vectors).
        features_dim: width of the map embedding; the output adds the flat vectors' sizes.
        channels: output channels of the three convolutions.
    """

    def __init__(self, observation_space, features_dim: int = 128, channels=(16, 32, 32)):
        image = observation_space["map"]
        extra = sum(int(np.prod(observation_space[k].shape)) for k in observation_space.spaces if k != "map")
        super().__init__(observation_space, features_dim + extra)
        layers, c_in = [], image.shape[0]
        for c_out in channels:
            layers += [nn.Conv2d(c_in, c_out, 3, stride=2, padding=1), nn.ReLU()]
            c_in = c_out
        layers.append(nn.Flatten())
        self.cnn = nn.Sequential(*layers)
        with torch.no_grad():
            n_flat = self.cnn(torch.zeros((1,) + image.shape)).shape[1]
        self.linear = nn.Sequential(nn.Linear(n_flat, features_dim), nn.ReLU())
        self.keys = [k for k in observation_space.spaces if k != "map"]

    def forward(self, observations):
        parts = [self.linear(self.cnn(observations["map"]))]
        parts += [observations[k].flatten(1) for k in self.keys]
        return torch.cat(parts, dim=1)


class DeterministicActor(nn.Module):
    """The deterministic action of an SB3 actor-critic policy as one traceable module (what the ONNX export
    traces): SB3's preprocessing, the features extractor, the actor's MLP and action head, then the arg-max
    (discrete actions) or the mean clipped to the action box; returns ``(action, scores)``."""

    def __init__(self, policy):
        super().__init__()
        from gymnasium import spaces

        self.policy = policy
        self.discrete = isinstance(policy.action_space, spaces.Discrete)
        if not self.discrete:
            self.register_buffer("low", torch.as_tensor(policy.action_space.low, dtype=torch.float32))
            self.register_buffer("high", torch.as_tensor(policy.action_space.high, dtype=torch.float32))

    def forward(self, map, goal, speed, route=None):  # noqa: A002 (the observation's own key)
        observation = {"map": map, "goal": goal, "speed": speed}
        if route is not None:  # the envs' route hint (guidance="route")
            observation["route"] = route
        features = self.policy.extract_features(observation, self.policy.pi_features_extractor)
        scores = self.policy.action_net(self.policy.mlp_extractor.forward_actor(features))
        if self.discrete:
            return torch.argmax(scores, dim=1), scores
        return torch.maximum(torch.minimum(scores, self.high), self.low), scores


def check_compatible(model, observation_space, action_space, what: str) -> None:
    """Raise :class:`InputError` if a loaded model's spaces are not the env's."""
    if model.observation_space != observation_space:
        raise InputError(f"{what} was trained on a different observation space ({model.observation_space}); this "
                         f"env has {observation_space}. Use the env_kwargs it was trained with (crop_size …)")
    if model.action_space != action_space:
        raise InputError(f"{what} was trained on a different action space ({model.action_space}); this env has "
                         f"{action_space}. Use the same action_type")


POLICY_FORMAT = "terrain_rl.policy-weights"
POLICY_VERSION = 1
_PARAM = "param:"


def save_policy(model, path, config) -> Path:
    """Write ``model``'s policy network as a weights-only ``.npz`` (see the module docstring); atomic."""
    import stable_baselines3

    from .._atomic import save_npz_atomic

    state = {name: tensor.detach().cpu().numpy() for name, tensor in model.policy.state_dict().items()}
    header = {"policy": config.own["policy"], "config": config.to_yaml(),
              "observation_space": describe_space(model.observation_space),
              "action_space": describe_space(model.action_space), "parameters": sorted(state),
              "num_timesteps": int(model.num_timesteps), "stable_baselines3": stable_baselines3.__version__,
              "torch": torch.__version__}
    arrays = {"__format__": np.array(POLICY_FORMAT), "__version__": np.array(POLICY_VERSION),
              "__header__": np.array(json.dumps(header))}
    arrays.update({_PARAM + name: value for name, value in state.items()})
    return save_npz_atomic(path, arrays)


def read_policy_header(path) -> dict:
    """The JSON header of a policy weights file (its config YAML, spaces, parameter names)."""
    return _read_policy(path)[0]


def read_policy_config(path):
    """The training config (:class:`~terrain_rl.rl.config.TrainConfig`) in a policy weights file's header."""
    return _header_config(read_policy_header(path), Path(path))


def _header_config(header: dict, path: Path):
    import yaml

    from .config import config_from_dict

    try:
        return config_from_dict(yaml.safe_load(header["config"]), source=f"{path} (its training config)")
    except yaml.YAMLError as exc:
        raise FileFormatError(f"{path}: the training config in the header is not valid YAML ({exc})") from None


def _read_policy(path):
    from .._npz import read_versioned_npz

    with read_versioned_npz(path, format_key="__format__", version_key="__version__", expected_format=POLICY_FORMAT,
                            max_version=POLICY_VERSION, kind="policy weights file",
                            writer="terrain-rl train (best_policy.npz) or rl.policy.save_policy") as data:
        header = json.loads(str(data["__header__"]))
        params = {name[len(_PARAM):]: np.asarray(data[name]) for name in data.files if name.startswith(_PARAM)}
    if not isinstance(header, dict) or not isinstance(header.get("config"), str):
        raise FileFormatError(f"{path}: the policy weights file has no training config in its header")
    return header, params


def load_policy(path, observation_space=None, action_space=None):
    """Rebuild the policy network of a weights file (see the module docstring) and load its tensors.

    With the env's spaces, refuses a policy trained on other spaces. The network is built from the training
    config in the file's header; a missing, extra or differently shaped tensor is a :class:`FileFormatError`.
    Returns an SB3 policy: ``predict(obs, deterministic=True)`` works as on a PPO model.
    """
    from stable_baselines3.common.policies import MultiInputActorCriticPolicy

    path = Path(path)
    header, params = _read_policy(path)
    config = _header_config(header, path)
    for name, space in (("observation", observation_space), ("action", action_space)):
        if space is not None and describe_space(space) != header.get(f"{name}_space"):
            raise InputError(f"{path} was trained on a different {name} space ({header.get(f'{name}_space')}); "
                             f"this env has {describe_space(space)}. Use the env_kwargs it was trained with "
                             "(its config beside it, or --config)")
    if observation_space is None or action_space is None:
        from ..envs.rover_grid import RoverGridEnv

        env = RoverGridEnv(**config.env_kwargs())
        observation_space, action_space = env.observation_space, env.action_space
    policy = MultiInputActorCriticPolicy(observation_space, action_space, lr_schedule=lambda _: 0.0,
                                         **config.policy_kwargs())
    expected = policy.state_dict()
    missing, extra = sorted(set(expected) - set(params)), sorted(set(params) - set(expected))
    if missing or extra:
        raise FileFormatError(f"{path}: the weights do not fit the network its config builds (missing "
                              f"{', '.join(missing[:3]) or 'none'}; unexpected {', '.join(extra[:3]) or 'none'})")
    for name, tensor in expected.items():
        if tuple(params[name].shape) != tuple(tensor.shape) or params[name].dtype.kind != "f":
            raise FileFormatError(f"{path}: tensor {name} has shape {params[name].shape} ({params[name].dtype}), "
                                  f"the network needs {tuple(tensor.shape)} floats")
    policy.load_state_dict({name: torch.as_tensor(value) for name, value in params.items()}, strict=True)
    policy.set_training_mode(False)
    return policy


def load_agent(path, observation_space=None, action_space=None, *, trust_pickle: bool = False):
    """What acts in an env, from a file: a policy weights ``.npz`` (safe), an exported ``.onnx``
    (:class:`~terrain_rl.rl.onnx_policy.OnnxPolicy`, safe), or an SB3 ``.zip`` only with ``trust_pickle`` (see
    :func:`load_model`). Each has ``predict(obs, deterministic=...)``."""
    path = Path(path)
    if path.suffix.lower() == ".onnx":
        from .onnx_policy import OnnxPolicy

        return OnnxPolicy(path, observation_space, action_space)
    if path.suffix.lower() == ".zip":
        model = load_model(path, trust_pickle=trust_pickle)
        if observation_space is not None:
            check_compatible(model, observation_space, action_space, str(path))
        return model
    return load_policy(path, observation_space, action_space)


def load_model(path, env=None, hyperparameters: dict | None = None, *, trust_pickle: bool = False):
    """Load a PPO model ``.zip``; with ``env`` check its spaces and attach it; ``hyperparameters`` (PPO
    arguments) replace the saved ones (a resumed run trains under its config's settings).

    SB3 unpickles parts of the file, which can run code hidden in it: refused unless ``trust_pickle``, and then
    with a warning. For evaluation, load the weights-only file instead (:func:`load_policy`).
    """
    from stable_baselines3 import PPO

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such model file (a .zip saved by stable-baselines3)")
    if not trust_pickle:
        raise InputError(f"{path}: a stable-baselines3 .zip is unpickled when loaded, which can run code hidden in "
                         "the file; load the weights-only policy terrain-rl train writes beside it "
                         "(best_policy.npz), or for a file you made yourself pass --trust-pickle "
                         "(trust_pickle=True)")
    warnings.warn(f"loading {path} with pickle (trust_pickle): only do this for files you trust", stacklevel=2)
    try:
        model = PPO.load(path, device="cpu", custom_objects=dict(hyperparameters or {}) or None)
    except (ValueError, KeyError, OSError, EOFError) as exc:
        raise FileFormatError(f"{path}: not a readable stable-baselines3 PPO model ({exc})") from None
    if env is not None:
        check_compatible(model, env.observation_space, env.action_space, str(path))
        model.set_env(env)
    return model
