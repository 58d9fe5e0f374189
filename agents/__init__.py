"""PPO fixation agents for DIJIT (stable-baselines3): train, save, load, predict.

- `train(config, out_dir)`: SB3's PPO on `Dijit/Fixation-v3` (agents/train.py); `dijit train`.
- `load_policy(path, env)`: a trained agent as a `predict()` policy for the evaluation harness.
- `dijit train --engine rllib`: the same agents trained with Ray RLlib (agents/rllib_train.py, the
  `scale` extra), loaded by `agents.rllib_policy.load_rllib_policy` (`--policy rllib:PATH`).
- `AgentConfig`, `PPOParams`, `preset(agent)`: what a run is, saved as config.json beside the model.

torch and stable-baselines3 (the `rl` extra) are imported only when a model is built or loaded.
"""

from agents.config import AgentConfig, PPOParams
from agents.policy import AgentFileError, TrainedAgentPolicy, load_policy
from agents.presets import preset


def train(config: AgentConfig, out_dir, **kwargs) -> dict:
    """Train `config` into `out_dir`; see `agents.train.train`."""
    from agents.train import train as _train

    return _train(config, out_dir, **kwargs)


__all__ = [
    "AgentConfig",
    "AgentFileError",
    "PPOParams",
    "TrainedAgentPolicy",
    "load_policy",
    "preset",
    "train",
]
