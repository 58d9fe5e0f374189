"""A trained agent as a `predict()` policy on a plain `Dijit/Fixation-v3` env's observations.

`load_policy(path, env)` reads the run folder (`model.zip`, `vecnormalize.pkl`, `config.json`),
refuses a run whose config.json does not say status "done", checks that the agent fits `env`
(observation mode, action space and scale, image size, and the twin version it was trained on,
where `env` is simulated: an agent trained in the twin is not refused on the real head) and
returns a `TrainedAgentPolicy` that applies the saved observation scaling and statistics before
SB3's own `predict`. Errors name what was expected.

vecnormalize.pkl is a Python pickle (SB3's own format for VecNormalize): load only agents you trust.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path

import numpy as np

from agents.config import FORMAT, FORMAT_VERSION, POLICY_PREFIX, AgentConfig, read_config_file
from agents.train import CONFIG_NAME, MODEL_NAME, VECNORM_NAME
from agents.wrappers import HistoryStack, scale_features


class AgentFileError(ValueError):
    """A trained-agent file is missing, of another format or version, or does not fit the env."""


def resolve_agent_paths(path: str | os.PathLike) -> dict[str, Path]:
    """The run folder's files from the folder or its model.zip; AgentFileError if one is missing."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    model = path if path.suffix == ".zip" else folder / MODEL_NAME
    if not path.exists():
        raise AgentFileError(
            f"no trained agent at {path}: expected a run folder from `dijit train` holding "
            f"{MODEL_NAME}, {CONFIG_NAME} and {VECNORM_NAME}, or the path of its {MODEL_NAME}"
        )
    files = {"model": model, "config": folder / CONFIG_NAME, "vecnormalize": folder / VECNORM_NAME}
    for what, p in files.items():
        if what != "vecnormalize" and not p.is_file():
            if what == "model" and (folder / "policy.pt").is_file():
                raise AgentFileError(f"{folder} holds an rllib agent (policy.pt): load it with --policy rllib:PATH")
            raise AgentFileError(
                f"{p} is missing: a trained agent is a folder with {MODEL_NAME} and {CONFIG_NAME} "
                f"(format {FORMAT} v{FORMAT_VERSION}) written by `dijit train`"
            )
    if not zipfile.is_zipfile(model):
        raise AgentFileError(f"{model} is not a stable-baselines3 model (expected the zip `PPO.save` writes)")
    return files


def agent_view(config: AgentConfig, observation: dict) -> dict:
    """What the agent sees of the env's raw observation (one or a batch): its scaled features, or
    its eye images and motors."""
    obs = {k: np.asarray(v) for k, v in observation.items()}
    if config.agent == "features":
        return scale_features(obs, config.image_size, config.observe)
    return {k: obs[k] for k in ("left", "right", "motors")}


class TrainedAgentPolicy:
    """SB3's `predict(obs, state, episode_start, deterministic)` over the env's raw observation.

    Accepts one observation (dict of arrays, as `env.step` returns) or a batch; applies the agent's
    feature scaling (features agent) and frozen VecNormalize statistics, then PPO's predict.
    """

    def __init__(self, model, config: AgentConfig, obs_normalizer=None, summary: dict | None = None):
        self.model, self.config, self.summary = model, config, dict(summary or {})
        self.obs_normalizer = obs_normalizer
        if obs_normalizer is not None:
            obs_normalizer.training = False  # statistics stay as saved

    @property
    def obs_mode(self) -> str:
        return self.config.obs_mode

    def preprocess(self, observation: dict, episode_start=None) -> dict:
        obs = agent_view(self.config, observation)
        if self.config.agent == "features" and self.config.history > 1:
            obs = self._stacked(obs, episode_start)
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs)
        return obs

    def _stacked(self, obs: dict, episode_start) -> dict:
        """The agent's observation history, one stack per env of a batch (as in training:
        `agents.wrappers.FeatureHistory`); `episode_start` (or a new batch size) restarts it."""
        batched = obs["target_visible"].ndim == 2
        n = len(obs["target_visible"]) if batched else 1
        starts = np.zeros(n, bool) if episode_start is None else np.asarray(episode_start, bool).copy().reshape(n)
        stacks = getattr(self, "_stacks", None)
        if stacks is None or len(stacks) != n:
            stacks = self._stacks = [HistoryStack(self.config.history) for _ in range(n)]
            starts[:] = True
        rows = [
            stacks[b].push({k: (v[b] if batched else v) for k, v in obs.items()}, bool(starts[b])) for b in range(n)
        ]
        return {k: np.stack([r[k] for r in rows]) if batched else rows[0][k] for k in obs}

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        action, _ = self.model.predict(self.preprocess(observation, episode_start), deterministic=deterministic)
        return action.astype(np.float32), state


def load_policy(path: str | os.PathLike, env=None, *, device: str = "cpu") -> TrainedAgentPolicy:
    """The agent saved at `path` (run folder or its model.zip), checked against `env` if given."""
    files = resolve_agent_paths(path)
    try:
        config, summary = read_config_file(files["config"])
    except ValueError as exc:
        raise AgentFileError(str(exc)) from None
    if config.engine != "sb3":
        raise AgentFileError(
            f"{files['config']} is a {config.engine} agent's: load it with --policy {POLICY_PREFIX[config.engine]}:PATH"
        )
    check_run_done(files["config"], summary)
    if env is not None:
        check_twin_version(files["config"], summary, env)
        check_env_matches(config, env)
    normalizer = None
    if config.norm_obs:
        if not files["vecnormalize"].is_file():
            raise AgentFileError(
                f"{files['vecnormalize']} is missing: this agent was trained with normalised "
                "observations and needs the VecNormalize statistics saved beside its model"
            )
        try:
            with open(files["vecnormalize"], "rb") as f:
                normalizer = pickle.load(f)
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as exc:
            raise AgentFileError(f"{files['vecnormalize']} is not SB3 VecNormalize statistics ({exc})") from None
        if not hasattr(normalizer, "normalize_obs"):
            raise AgentFileError(f"{files['vecnormalize']} does not hold SB3 VecNormalize statistics")
    try:
        from stable_baselines3 import PPO
    except ImportError as exc:
        raise ImportError(f"loading a PPO agent needs the rl extra: pip install -e '.[rl]' ({exc})") from exc
    # Training-only schedules are not needed to act; constants avoid unpickling them.
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.2}
    try:
        model = PPO.load(files["model"], device=device, custom_objects=custom)
    except (AssertionError, KeyError, ValueError, RuntimeError, pickle.UnpicklingError) as exc:
        raise AgentFileError(f"{files['model']} could not be loaded as a PPO model: {exc}") from None
    expected_keys = set(config.observe) if config.agent == "features" else {"left", "right", "motors"}
    model_keys = set(getattr(model.observation_space, "spaces", {}))
    if model_keys != expected_keys:
        raise AgentFileError(
            f"{files['model']} observes {sorted(model_keys)}, but its config says a {config.agent} "
            f"agent, which observes {sorted(expected_keys)}"
        )
    return TrainedAgentPolicy(model, config, normalizer, summary)


def check_run_done(config_path: Path, summary: dict) -> None:
    """AgentFileError unless the run's config.json says its training finished."""
    status = summary.get("status")
    if status != "done":
        raise AgentFileError(
            f"{config_path} says the run's status is {status!r}, not 'done': its training did not finish, "
            "so its model is not that run's agent; train it again (`dijit train --overwrite`)"
        )


def ppo_policy(env, path: str | None, **_) -> TrainedAgentPolicy:
    """The `ppo:PATH` entry point of `dijit_gym.policies` (pyproject.toml): `load_policy(path, env)`."""
    if not path:
        raise ValueError("--policy ppo:PATH needs the path of a trained agent, e.g. ppo:runs/agent.zip")
    return load_policy(path, env)


def check_twin_version(config_path: Path, summary: dict, env) -> None:
    """AgentFileError when the agent was trained on another twin version than `env`'s simulated head."""
    from dijit_gym.sim import twin_version_of

    trained, current = summary.get("twin_version"), twin_version_of(env.unwrapped.head)
    if trained is not None and current is not None and trained != current:
        raise AgentFileError(
            f"{config_path} says the agent was trained on twin version {trained}, this env's head is twin "
            f"version {current}; retrain it on this twin (`dijit train`)"
        )
    # An agent trained on an identified twin: that build file's twin version too.
    for path, record in (summary.get("build_files") or {}).items():
        record = record if isinstance(record, dict) else {}
        identified = record.get("twin_version")
        if current is not None and identified != current:
            raise AgentFileError(
                f"{config_path} says the agent was trained on build file {path} (build {record.get('build_id')!r}), "
                f"identified on twin version {identified!r}; this env's head is twin version {current}: identify "
                "the unit again (`dijit identify`) and retrain on it (`dijit train --build FILE`)"
            )


def _action_count(config: AgentConfig) -> int:
    """How many motors the agent's task drives: the task's own (search: 7), or fixation's eyes
    (4) and, with `neck=True`, the neck (3)."""
    from dijit_gym.tasks import get_task

    motors = get_task(config.task).task.motors
    return len(motors) if motors else 4 + 3 * bool(config.env_kwargs.get("neck", False))


def check_env_matches(config: AgentConfig, env) -> None:
    """AgentFileError unless `env` offers the observations and actions the agent was trained on."""
    base = env.unwrapped
    problems = []
    task = getattr(base, "task", None)
    if task is not None and task != config.task:
        problems.append(f"task {config.task!r} (the env has {task!r}; `dijit evaluate` takes --task {config.task})")
    obs_mode = getattr(base, "obs_mode", None)
    needed = {
        "features": {"target_px", "target_visible", "motors", "imu"},
        "pixels": {"left", "right", "motors"},
    }[config.agent]
    have = set(getattr(env.observation_space, "spaces", {}))
    if not needed <= have:
        problems.append(
            f"obs_mode {config.obs_mode!r} (the env has {obs_mode!r}; `dijit evaluate` takes "
            f"--obs-mode {config.obs_mode})"
        )
    mapping = getattr(base, "action_mapping", None)
    shape = getattr(env.action_space, "shape", None)
    n_actions = _action_count(config)
    if shape != (n_actions,):
        problems.append(f"action space Box(-1, 1, ({n_actions},)) (the env has {env.action_space})")
    want_delta = float(config.env_kwargs.get("max_delta_deg", 30.0))
    if mapping is not None and (mapping.mode != "relative" or not np.isclose(mapping.max_delta_deg, want_delta)):
        problems.append(
            f"relative actions of max_delta_deg={want_delta} (the env has {mapping.mode}, "
            f"max_delta_deg={mapping.max_delta_deg})"
        )
    head = getattr(base, "head", None)
    if config.agent == "features" and head is not None and tuple(head.image_size) != config.image_size:
        problems.append(f"image_size {config.image_size} (the env has {tuple(head.image_size)})")
    if config.agent == "pixels" and "left" in have:
        want = (*reversed(config.env_kwargs.get("obs_image_size", (84, 84))), 3)
        if tuple(env.observation_space["left"].shape) != tuple(want):
            problems.append(f"eye images of shape {want} (the env has {env.observation_space['left'].shape})")
    if problems:
        raise AgentFileError("this agent does not fit the env: it needs " + "; ".join(problems))
