"""Lean RLlib connectors for the Dijit agents: the same data as RLlib's default pipelines, built in
fewer steps (docs/scaling.md, "The lean connectors" and "Where RLlib's time went").

RLlib's default pipelines are general (multi-agent, recurrent state, any space) and pay for it on
every env step and every train batch; a Dijit agent is single-agent, stateless, with a dict of
Box observations and a Box action. Each class here replaces a default pipeline, one for one:

| replaces | class | what it skips |
|---|---|---|
| env-to-module defaults | `ObsToModule` | per-item batching, time rank, states, five timed pieces |
| module-to-env defaults | `ActionsToEnv` | per-item unbatching and listifying, four more timed pieces |
| PPO's learner connector | `PPOTrainBatch` | the extra artificial step per episode (below) |

PPO's default learner pipeline elongates every episode chunk by one artificial step (its
bootstrap value) and masks it out of the loss; a Dijit fixation episode is two saccades, so that
is half again the rows: every minibatch carries a third of masked rows, an epoch takes 1.5 times
SB3's minibatches, and the artificial rows enter the advantage normalisation. `PPOTrainBatch`
computes the same GAE (`gamma`, `lambda_`, bootstrapping truncated chunks from V of their last
observation, none after a termination) from one value pass over every observation and keeps only the
real steps, so a train batch is n_steps x n_envs rows, as in SB3. Advantages are normalised over
the train batch, as RLlib does.
"""

from __future__ import annotations

import numpy as np
import torch
from ray.rllib.connectors.connector_v2 import ConnectorV2
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.rl_module import DEFAULT_MODULE_ID
from ray.rllib.evaluation.postprocessing import Postprocessing
from ray.rllib.utils.spaces.space_utils import unsquash_action


def _stack(items: list) -> dict | np.ndarray:
    """Per-env observations (dicts of arrays, or arrays) -> one batch (dict of arrays, or array)."""
    if isinstance(items[0], dict):
        return {k: np.stack([item[k] for item in items]) for k in items[0]}
    return np.stack(items)


def _to_tensor(value, device):
    if isinstance(value, dict):
        return {k: torch.from_numpy(np.ascontiguousarray(v)).to(device) for k, v in value.items()}
    return torch.from_numpy(np.ascontiguousarray(value)).to(device)


def _device(module) -> torch.device:
    return next(module.parameters()).device


class ObsToModule(ConnectorV2):
    """Env-to-module: the latest observation of each sub-env, batched, as torch tensors."""

    def __call__(self, *, rl_module, batch, episodes, explore=None, shared_data=None, **kwargs):
        observations = kwargs.get(Columns.OBS)
        if observations is None:
            observations = [episode.get_observations(-1) for episode in episodes]
        batch[Columns.OBS] = _to_tensor(_stack(list(observations)), _device(rl_module))
        return batch


class ActionsToEnv(ConnectorV2):
    """Module-to-env: actions drawn from the module's action distribution (its mean when not
    exploring), with their log-probability, as numpy rows per sub-env; the env gets them mapped
    from [-1, 1] onto its action box and clipped there (RLlib's `normalize_actions`)."""

    def __call__(self, *, rl_module, batch, episodes, explore=None, shared_data=None, **kwargs):
        if explore:
            dist = rl_module.get_exploration_action_dist_cls().from_logits(batch[Columns.ACTION_DIST_INPUTS])
        else:
            dist = rl_module.get_inference_action_dist_cls().from_logits(batch[Columns.ACTION_DIST_INPUTS])
            dist = dist.to_deterministic()
        actions = dist.sample()
        out = {
            Columns.ACTIONS: actions.numpy(force=True),
            Columns.ACTION_LOGP: dist.logp(actions).numpy(force=True),
            Columns.ACTION_DIST_INPUTS: batch[Columns.ACTION_DIST_INPUTS].numpy(force=True),
        }
        out[Columns.ACTIONS_FOR_ENV] = unsquash_action(out[Columns.ACTIONS], rl_module.action_space)
        return out


def gae(values, next_values, rewards, terminated, chunk_end, gamma: float, lambda_: float):
    """GAE advantages and value targets over episode chunks laid end to end (float32 arrays).

    terminated[t]: step t ends its episode (no value after it); chunk_end[t]: step t is the last of
    its chunk (the advantage does not run across it). next_values[t] is V of the observation after step t.
    """
    deltas = rewards + gamma * (1.0 - terminated) * next_values - values
    carry = gamma * lambda_ * (1.0 - chunk_end)
    if not carry.any():
        advantages = deltas
    else:
        advantages, running = np.empty_like(deltas), 0.0
        for t in range(len(deltas) - 1, -1, -1):
            running = deltas[t] + carry[t] * running
            advantages[t] = running
    return advantages.astype(np.float32), (advantages + values).astype(np.float32)


class PPOTrainBatch(ConnectorV2):
    """Learner connector: episodes -> PPO's train batch of real steps only (see the module docstring)."""

    def __init__(self, input_observation_space=None, input_action_space=None, *, gamma: float, lambda_: float, **kw):
        super().__init__(input_observation_space, input_action_space, **kw)
        self.gamma, self.lambda_ = float(gamma), float(lambda_)

    def __call__(self, *, rl_module, batch, episodes, explore=None, shared_data=None, **kwargs):
        module = rl_module[DEFAULT_MODULE_ID]
        device = _device(module)
        lengths = np.array([len(e) for e in episodes])
        obs = _concat([e.get_observations() for e in episodes])  # each chunk: its steps' and the one after
        with torch.no_grad():
            all_values = module.compute_values({Columns.OBS: _to_tensor(obs, device)}).numpy(force=True)
        starts = np.concatenate([[0], np.cumsum(lengths + 1)[:-1]])
        rows = np.concatenate([s + np.arange(n) for s, n in zip(starts, lengths)])
        ends = np.cumsum(lengths) - 1
        terminated, chunk_end = np.zeros(len(rows), np.float32), np.zeros(len(rows), np.float32)
        chunk_end[ends] = 1.0
        terminated[ends] = [float(e.is_terminated) for e in episodes]
        rewards = np.concatenate([e.get_rewards() for e in episodes]).astype(np.float32)
        advantages, targets = gae(
            all_values[rows], all_values[rows + 1], rewards, terminated, chunk_end, self.gamma, self.lambda_
        )
        advantages = (advantages - advantages.mean()) / max(1e-4, float(advantages.std()))
        columns = {
            Columns.OBS: _take(obs, rows),
            Columns.ACTIONS: np.concatenate([e.get_actions() for e in episodes]),
            Columns.ACTION_LOGP: _extra(episodes, Columns.ACTION_LOGP),
            Columns.ACTION_DIST_INPUTS: _extra(episodes, Columns.ACTION_DIST_INPUTS),
            Postprocessing.ADVANTAGES: advantages,
            Postprocessing.VALUE_TARGETS: targets,
        }
        batch[DEFAULT_MODULE_ID] = {k: _to_tensor(v, device) for k, v in columns.items()}
        return batch


def _concat(parts: list):
    if isinstance(parts[0], dict):
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return np.concatenate(parts)


def _take(value, rows):
    return {k: v[rows] for k, v in value.items()} if isinstance(value, dict) else value[rows]


def _extra(episodes, key: str) -> np.ndarray:
    return np.concatenate([e.get_extra_model_outputs(key) for e in episodes]).astype(np.float32)
