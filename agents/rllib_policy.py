"""An RLlib-trained agent as a `predict()` policy: `--policy rllib:PATH` in `dijit evaluate`.

`load_rllib_policy(path, env)` reads a `dijit train --engine rllib` run folder (`policy.pt`,
`config.json`), refuses a run that did not finish, or one that does not fit `env` (the same checks
as `agents.policy.load_policy`: observations, actions, image size, twin version), and rebuilds
the `agents.nets.ActorCritic` in plain torch: acting needs neither Ray nor a cluster.
policy.pt is read with `torch.load(weights_only=True)`: tensors and plain values only.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from agents.config import AgentConfig, read_config_file
from agents.policy import AgentFileError, agent_view, check_env_matches, check_run_done, check_twin_version
from agents.rllib_train import POLICY_FORMAT, POLICY_FORMAT_VERSION, POLICY_NAME
from agents.train import CONFIG_NAME


class RLlibAgentPolicy:
    """SB3-style `predict(obs, state, episode_start, deterministic)` over the env's raw observation
    (one, or a batch): the Gaussian's mean, or a sample of it, clipped to the action box as RLlib
    clips what it sends the env. `observes_view`: the observations are already the agent's view,
    batched (a training env's, as `agents.envs.make_eval_env` gives them)."""

    def __init__(
        self, net, config: AgentConfig, summary: dict | None = None, seed: int = 0, observes_view: bool = False
    ):
        self.net, self.config, self.summary = net.eval(), config, dict(summary or {})
        self.observes_view = observes_view
        self._rng = np.random.default_rng(seed)

    @property
    def obs_mode(self) -> str:
        return self.config.obs_mode

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        import torch

        if self.observes_view:
            obs, single = observation, False
        else:
            obs = agent_view(self.config, observation)
            single = np.asarray(obs["motors"]).ndim == 1
        batch = {k: torch.as_tensor(np.asarray(v)[None] if single else np.asarray(v)) for k, v in obs.items()}
        with torch.no_grad():
            mean, log_std, _ = self.net(batch)
        action = mean.numpy()
        if not deterministic:
            action = action + np.exp(log_std.numpy()) * self._rng.standard_normal(action.shape)
        action = np.clip(action, -1.0, 1.0).astype(np.float32)
        return (action[0] if single else action), state


def _files(path: Path) -> tuple[Path, Path]:
    folder = path if path.is_dir() else path.parent
    policy, config = (path if path.is_file() else folder / POLICY_NAME), folder / CONFIG_NAME
    if not path.exists():
        raise AgentFileError(f"no trained agent at {path}: expected a `dijit train --engine rllib` run folder")
    for p in (policy, config):
        if not p.is_file():
            raise AgentFileError(
                f"{p} is missing: an rllib agent is a folder with {POLICY_NAME} and {CONFIG_NAME} "
                "written by `dijit train --engine rllib`"
            )
    return policy, config


def load_rllib_policy(path: str | os.PathLike, env=None, *, seed: int = 0) -> RLlibAgentPolicy:
    """The rllib agent saved at `path` (run folder or its policy.pt), checked against `env` if given."""
    import pickle

    import torch
    from gymnasium import spaces

    from agents.nets import ActorCritic

    policy_path, config_path = _files(Path(path))
    try:
        config, summary = read_config_file(config_path)
    except ValueError as exc:
        raise AgentFileError(str(exc)) from None
    if config.engine != "rllib":
        raise AgentFileError(f"{config_path} is a {config.engine} agent's: load it with --policy ppo:PATH")
    check_run_done(config_path, summary)
    if env is not None:
        check_twin_version(config_path, summary, env)
        check_env_matches(config, env)
    try:
        payload = torch.load(policy_path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError) as exc:
        raise AgentFileError(f"{policy_path} is not an rllib agent's {POLICY_NAME} ({exc})") from None
    if not isinstance(payload, dict) or payload.get("format") != POLICY_FORMAT:
        raise AgentFileError(f"{policy_path} is not a {POLICY_FORMAT} file")
    if payload.get("format_version") != POLICY_FORMAT_VERSION:
        raise AgentFileError(
            f"{policy_path} is {POLICY_FORMAT} version {payload.get('format_version')!r}, "
            f"this dijit-gym reads version {POLICY_FORMAT_VERSION}"
        )
    if payload.get("agent") != config.agent:
        raise AgentFileError(f"{policy_path} holds a {payload.get('agent')} agent, its config says {config.agent}")
    obs_space = spaces.Dict(
        {k: spaces.Box(-np.inf, np.inf, tuple(shape), np.float32) for k, shape in payload["observation_shapes"].items()}
    )
    net = ActorCritic(config.agent, obs_space, int(payload["action_dim"]), config.ppo)
    try:
        net.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        raise AgentFileError(
            f"{policy_path}: the weights do not fit the network its config describes ({exc})"
        ) from None
    return RLlibAgentPolicy(net, config, summary, seed=seed)


def rllib_policy(env, path: str | None, *, seed: int = 0, **_) -> RLlibAgentPolicy:
    """The `rllib:PATH` entry point of `dijit_gym.policies` (pyproject.toml)."""
    if not path:
        raise ValueError("--policy rllib:PATH needs the run folder of an rllib agent, e.g. rllib:runs/features_rllib")
    return load_rllib_policy(path, env, seed=seed)
