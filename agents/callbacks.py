"""In-training evaluation on a slice of the paper's protocol (error per eye, primary and after correction):
SB3's EvalCallback for SB3 runs, `evaluate_on_protocol` for rllib runs (agents/rllib_train.py)."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.callbacks import EvalCallback


class ProtocolErrors:
    """Each eye's mean error on a protocol slice, gathered step by step from the `info` that
    SB3's `evaluate_policy` hands its callback: after the primary saccade, and at the end of the
    trial (after the corrective one where the env made it)."""

    KEYS = tuple(f"{c}_{s}_deg" for c in ("left", "right") for s in ("primary", "final"))

    def __init__(self):
        self.errors: dict[str, list[float]] = {key: [] for key in self.KEYS}
        self.episodes = 0

    def __call__(self, locals_: dict, globals_: dict | None = None) -> None:
        info = locals_["info"]
        for cam in ("left", "right"):
            if info.get("saccade_index") == 0 and f"{cam}_error_deg" in info:
                self.errors[f"{cam}_primary_deg"].append(float(info[f"{cam}_error_deg"]))
        if locals_["done"]:
            for cam in ("left", "right"):
                if f"{cam}_error_deg" in info:
                    self.errors[f"{cam}_final_deg"].append(float(info[f"{cam}_error_deg"]))
            self.episodes += 1

    def means(self) -> dict[str, float]:
        return {key: float(np.mean(v)) if v else float("nan") for key, v in self.errors.items()}


def evaluate_on_protocol(policy, eval_env, n_episodes: int) -> dict:
    """`policy` (anything with SB3's `predict`) on `eval_env` (`agents.envs.make_eval_env`) from its
    first trial: mean reward and `ProtocolErrors.means`. The same trials at every call."""
    from stable_baselines3.common.evaluation import evaluate_policy

    eval_env.env_method("restart")
    errors = ProtocolErrors()
    rewards, _ = evaluate_policy(
        policy, eval_env, n_eval_episodes=n_episodes, deterministic=True, callback=errors, return_episode_rewards=True
    )
    return {"mean_reward": float(np.mean(rewards)), **errors.means()}


class ProtocolEvalCallback(EvalCallback):
    """EvalCallback on a slice of the protocol (`agents.envs.make_eval_env`).

    Besides SB3's eval/mean_reward it logs eval/{left,right}_{primary,final}_deg (`ProtocolErrors`).
    `history` keeps (timesteps, those four means) for the learning curve.
    """

    def __init__(self, eval_env, **kwargs):
        super().__init__(eval_env, **kwargs)
        self.history: list[dict] = []
        self._errors = ProtocolErrors()

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self._errors = ProtocolErrors()
            self.eval_env.env_method("restart")  # the same trials at every evaluation
        return super()._on_step()

    def _log_success_callback(self, locals_: dict, globals_: dict) -> None:
        super()._log_success_callback(locals_, globals_)
        self._errors(locals_, globals_)
        if locals_["done"] and self._errors.episodes == self.n_eval_episodes:  # before EvalCallback dumps the logger
            row = {"timesteps": int(self.num_timesteps), **self._errors.means()}
            for key in ProtocolErrors.KEYS:
                self.logger.record(f"eval/{key}", row[key])
            self.history.append(row)
