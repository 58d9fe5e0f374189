"""The RLlib agents' networks in plain torch: the same shapes as SB3's MultiInputPolicy.

Separate policy and value MLPs (`net_arch_pi`, `net_arch_vf`) over one encoder: the features
agent's scaled features flattened in key order, as SB3's CombinedExtractor does, or the pixels
agent's `EyesExtractor` (the same CNN class the SB3 agent uses). The action is a diagonal Gaussian
with a state-independent log std starting at `log_std_init`; weights are initialised
orthogonally as SB3 does (gain sqrt 2 for hidden layers, 0.01 for the action, 1 for the value).
Plain torch, so a trained policy acts without Ray (`agents.rllib_policy`).
"""

from __future__ import annotations

import math

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

from agents.config import PPOParams
from agents.extractors import EYE_KEYS, EyesExtractor
from agents.wrappers import motor_scale

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}


def _mlp(n_in: int, sizes: tuple[int, ...], activation: str) -> tuple[nn.Sequential, int]:
    layers = []
    for n_out in sizes:
        layers += [nn.Linear(n_in, n_out), ACTIVATIONS[activation]()]
        n_in = n_out
    return nn.Sequential(*layers), n_in


def _init(module: nn.Module, gain: float) -> None:
    for layer in module.modules():
        if isinstance(layer, (nn.Linear, nn.Conv2d)):
            nn.init.orthogonal_(layer.weight, gain=gain)
            nn.init.zeros_(layer.bias)


class PixelsEncoder(nn.Module):
    """Eye images (N, H, W, 3) uint8 and raw motor degrees -> `EyesExtractor` features.

    Images are scaled to [0, 1] and made channel-first, motors scaled over their ranges, in the
    network itself, so the env's raw pixels observation is all it needs.
    """

    def __init__(self, observation_space: spaces.Dict, p: PPOParams):
        super().__init__()
        h, w, c = observation_space["left"].shape
        image = spaces.Box(0, 255, (c, h, w), np.uint8)
        motors = observation_space["motors"]
        chw = spaces.Dict({"left": image, "right": image, "motors": motors})
        self.eyes = EyesExtractor(chw, channels=p.cnn_channels, features_dim=p.cnn_features_dim)
        centre, half = motor_scale()
        self.register_buffer("motor_centre", th.as_tensor(centre), persistent=False)
        self.register_buffer("motor_half", th.as_tensor(half), persistent=False)
        self.features_dim = p.cnn_features_dim

    def forward(self, obs: dict) -> th.Tensor:
        scaled = {k: obs[k].permute(0, 3, 1, 2).float() / 255.0 for k in EYE_KEYS}
        scaled["motors"] = (obs["motors"].float() - self.motor_centre) / self.motor_half
        return self.eyes(scaled)


class FeaturesEncoder(nn.Module):
    """The scaled features (`agents.wrappers.ScaledFeatures`) flattened and concatenated by key."""

    def __init__(self, observation_space: spaces.Dict):
        super().__init__()
        self.keys = tuple(sorted(observation_space.spaces))
        self.features_dim = sum(int(np.prod(observation_space[k].shape)) for k in self.keys)

    def forward(self, obs: dict) -> th.Tensor:
        return th.cat([obs[k].float().flatten(1) for k in self.keys], dim=1)


class ActorCritic(nn.Module):
    """obs dict -> (action mean, log std, encoder features); `value(features)` -> V(obs)."""

    def __init__(self, agent: str, observation_space: spaces.Dict, action_dim: int, p: PPOParams):
        super().__init__()
        self.encoder = PixelsEncoder(observation_space, p) if agent == "pixels" else FeaturesEncoder(observation_space)
        n = self.encoder.features_dim
        self.pi, n_pi = _mlp(n, p.net_arch_pi, p.activation)
        self.vf, n_vf = _mlp(n, p.net_arch_vf, p.activation)
        self.mean = nn.Linear(n_pi, action_dim)
        self.value_head = nn.Linear(n_vf, 1)
        self.log_std = nn.Parameter(th.full((action_dim,), float(p.log_std_init)))
        _init(self.encoder, math.sqrt(2))
        _init(self.pi, math.sqrt(2))
        _init(self.vf, math.sqrt(2))
        _init(self.mean, 0.01)
        _init(self.value_head, 1.0)

    def forward(self, obs: dict) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        features = self.encoder(obs)
        mean = self.mean(self.pi(features))
        return mean, self.log_std.expand_as(mean), features

    def value(self, features: th.Tensor) -> th.Tensor:
        return self.value_head(self.vf(features)).squeeze(-1)
