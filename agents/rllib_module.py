"""The RLlib RLModule of a Dijit agent (new API stack): `agents.nets.ActorCritic` inside.

`model_config` carries the agent kind and its `PPOParams` (as a dict); the action distribution
is RLlib's default for a Box space, a diagonal Gaussian fed [mean, log std].
"""

from __future__ import annotations

from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis import ValueFunctionAPI
from ray.rllib.core.rl_module.torch import TorchRLModule

from agents.config import PPOParams
from agents.nets import ActorCritic


class DijitRLModule(TorchRLModule, ValueFunctionAPI):
    """PPO's policy and value function for a features or pixels agent."""

    def setup(self):
        params = PPOParams(**self.model_config["ppo"])
        action_dim = int(self.action_space.shape[0])
        self.net = ActorCritic(self.model_config["agent"], self.observation_space, action_dim, params)
        if self.inference_only:
            # An env runner's copy: in eval mode once, so that RLlib's forward_exploration does not
            # switch every submodule to eval and back on every env step (the net has no dropout or
            # batch norm: the modes compute the same).
            self.eval()

    def _dist_inputs(self, batch) -> tuple:
        import torch

        mean, log_std, features = self.net(batch[Columns.OBS])
        return torch.cat([mean, log_std], dim=-1), features

    def _forward(self, batch, **kwargs):
        inputs, _ = self._dist_inputs(batch)
        return {Columns.ACTION_DIST_INPUTS: inputs}

    def _forward_train(self, batch, **kwargs):
        inputs, features = self._dist_inputs(batch)
        return {Columns.ACTION_DIST_INPUTS: inputs, Columns.EMBEDDINGS: features}

    def compute_values(self, batch, embeddings=None):
        if embeddings is None:
            embeddings = self.net(batch[Columns.OBS])[2]
        return self.net.value(embeddings)
