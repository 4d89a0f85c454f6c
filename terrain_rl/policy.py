"""The features extractor of the rover policies (imports torch; loaded by :mod:`terrain_rl.train` on use)."""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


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
