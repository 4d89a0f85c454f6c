"""The rover policy: its features extractor, and loading a saved one.

This is the one module of :mod:`terrain_rl.rl` that imports torch when it is imported; config, train, evaluate
and report import it on first use, so reading a config or a report needs no torch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from ..errors import FileFormatError, InputError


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


def check_compatible(model, observation_space, action_space, what: str) -> None:
    """Raise :class:`InputError` if a loaded model's spaces are not the env's."""
    if model.observation_space != observation_space:
        raise InputError(f"{what} was trained on a different observation space ({model.observation_space}); this "
                         f"env has {observation_space}. Use the env_kwargs it was trained with (crop_size …)")
    if model.action_space != action_space:
        raise InputError(f"{what} was trained on a different action space ({model.action_space}); this env has "
                         f"{action_space}. Use the same action_type")


def load_model(path, env=None, hyperparameters: dict | None = None):
    """Load a PPO model; with ``env`` check its spaces and attach it; ``hyperparameters`` (PPO arguments)
    replace the saved ones (a resumed run trains under its config's settings)."""
    from stable_baselines3 import PPO

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such model file (a .zip saved by stable-baselines3)")
    try:
        model = PPO.load(path, device="cpu", custom_objects=dict(hyperparameters or {}) or None)
    except (ValueError, KeyError, OSError, EOFError) as exc:
        raise FileFormatError(f"{path}: not a readable stable-baselines3 PPO model ({exc})") from None
    if env is not None:
        check_compatible(model, env.observation_space, env.action_space, str(path))
        model.set_env(env)
    return model
