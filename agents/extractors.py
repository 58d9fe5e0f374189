"""The pixels agent's encoder: one small CNN shared by both eyes, ending in a spatial soft-argmax.

A saccade needs *where* the marker is, to a fraction of a pixel, more than what it looks like:
stride-free pooling would blur that, so each feature map is reduced to the expected (x, y) of its
softmax (Levine et al. 2016, "End-to-end training of deep visuomotor policies"), which is
differentiable and sub-pixel. Both eyes go through the same weights (twice the data per weight);
the policy head tells them apart by their place in the concatenation.
"""

from __future__ import annotations

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

EYE_KEYS = ("left", "right")


class SpatialSoftArgmax(nn.Module):
    """(N, C, H, W) feature maps -> (N, 2C) expected x, y in [-1, 1] under each map's softmax."""

    def __init__(self, height: int, width: int):
        super().__init__()
        ys, xs = th.meshgrid(th.linspace(-1, 1, height), th.linspace(-1, 1, width), indexing="ij")
        self.register_buffer("xs", xs.reshape(-1), persistent=False)
        self.register_buffer("ys", ys.reshape(-1), persistent=False)
        self.log_temperature = nn.Parameter(th.zeros(()))

    def forward(self, maps: th.Tensor) -> th.Tensor:
        n, c = maps.shape[:2]
        weights = th.softmax(maps.reshape(n, c, -1) / self.log_temperature.exp(), dim=-1)
        return th.cat([(weights * self.xs).sum(-1), (weights * self.ys).sum(-1)], dim=1)


class EyesExtractor(BaseFeaturesExtractor):
    """Both eye images (channel-first, scaled to [0, 1] by SB3) and the motor vector -> features."""

    def __init__(self, observation_space: spaces.Dict, channels=(16, 32, 32), features_dim: int = 128):
        keys = set(observation_space.spaces)
        if not set(EYE_KEYS) <= keys or "motors" not in keys:
            raise ValueError(f"EyesExtractor needs keys {EYE_KEYS} and 'motors', got {sorted(keys)}")
        image = observation_space.spaces["left"]
        n_motors = int(observation_space.spaces["motors"].shape[0])
        super().__init__(observation_space, features_dim)
        layers, c_in = [], image.shape[0]
        for i, c_out in enumerate(channels):
            # The first two layers halve the resolution, the rest keep it (the marker is a few pixels).
            layers += [nn.Conv2d(c_in, c_out, 5 if i == 0 else 3, stride=2 if i < 2 else 1), nn.ReLU()]
            c_in = c_out
        self.cnn = nn.Sequential(*layers)
        with th.no_grad():
            h, w = self.cnn(th.zeros(1, *image.shape)).shape[-2:]
        self.keypoints = SpatialSoftArgmax(int(h), int(w))
        n_in = 2 * (2 * c_in) + n_motors
        self.head = nn.Sequential(nn.Linear(n_in, features_dim), nn.ReLU())

    def forward(self, observations: dict) -> th.Tensor:
        # One pass per eye: on the CPU, training on both eyes stacked into one batch cost 1.7-1.9x
        # as much per minibatch (measured at batch 256, one thread; the same outputs).
        points = [self.keypoints(self.cnn(observations[k])) for k in EYE_KEYS]
        return self.head(th.cat([*points, observations["motors"]], dim=1))
