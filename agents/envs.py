"""Training and evaluation envs from SB3's own parts: Monitor, DummyVecEnv | SubprocVecEnv, VecNormalize.

Each training env is one simulated unit: env i gets `config.build_seeds[i % len(build_seeds)]`, so
a list of seeds trains over a distribution of heads; with `build_spread`, env i gets its own build
drawn around that build file's (`env_build`).
"""

from __future__ import annotations

import os

from agents.config import AgentConfig
from agents.wrappers import FEATURE_NORM_KEYS, FeatureHistory, ProtocolResets, ScaledFeatures, WideAmplitudes
from dijit_gym import FIXATION_ID

ENV_ID = FIXATION_ID
MONITOR_INFO_KEYS = ("left_error_deg", "right_error_deg")  # the last step's, per episode (both tasks have them)


def build_kwargs(build) -> dict:
    from dijit_gym.sim.build import BuildParams

    return {"build": build} if isinstance(build, (str, BuildParams)) else {"build_seed": int(build)}


def env_build(config: AgentConfig, rank: int):
    """The build of training env `rank`: `build_seeds` cycled; with `build_spread`, a build drawn
    around that build file's (with `servo_spread`, its servos too), seeded by the training seed and
    the rank."""
    build = config.build_seeds[rank % len(config.build_seeds)]
    if config.build_spread > 0:
        from dijit_gym.identify.spread import build_around

        return build_around(build, config.build_spread, [config.seed, rank], servos=config.servo_spread)
    return build


def make_env(
    config: AgentConfig,
    build,
    *,
    env_kwargs: dict | None = None,
    monitor_path: str | None = None,
    training: bool = False,
):
    """One wrapped env: gym.make -> Monitor -> [WideAmplitudes when training] -> the agent's view."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    import dijit_gym  # noqa: F401  (registers the ids)

    kwargs = {**config.env_kwargs, **(env_kwargs or {})}
    env_id = config.env_id or (ENV_ID if config.task == "fixation" else task_env_id(config.task))
    env = gym.make(env_id, obs_mode=config.obs_mode, image_size=config.image_size, **build_kwargs(build), **kwargs)
    env = Monitor(env, monitor_path, info_keywords=MONITOR_INFO_KEYS)
    if training and config.wide_amplitude_prob > 0:
        env = WideAmplitudes(env, config.wide_amplitude_prob)
    if config.agent == "features":
        env = ScaledFeatures(env, config.observe)
        if config.history > 1:
            env = FeatureHistory(env, config.history)
    return env


def task_env_id(task: str) -> str:
    """The newest registered env id of `task`."""
    from dijit_gym.tasks import get_task

    return get_task(task).env_id


def _env_fn(config: AgentConfig, build, rank: int, log_dir: str | None, env_kwargs: dict | None = None):
    def thunk():
        os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported in a worker process
        path = None if log_dir is None else os.path.join(log_dir, f"env{rank}")
        return make_env(config, build, env_kwargs=env_kwargs, monitor_path=path, training=True)

    return thunk


def norm_obs_keys(config: AgentConfig) -> list[str]:
    """What VecNormalize scales: the features (not the visibility flags), or the motors beside images."""
    if config.agent == "features":
        return [k for k in FEATURE_NORM_KEYS if k in config.observe]
    return ["motors"]


def make_vec_env(config: AgentConfig, log_dir: str | None = None):
    """The training VecEnv: n_envs envs over the builds, in-process or subprocess, VecNormalize'd
    (then VecTransposeImage'd for the pixels agent)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    fns = [_env_fn(config, env_build(config, i), i, log_dir) for i in range(config.n_envs)]
    if config.vec_env == "subproc" and config.n_envs > 1:
        venv = SubprocVecEnv(fns, start_method="forkserver")
    else:
        venv = DummyVecEnv(fns)
    venv.seed(config.seed)
    venv = VecNormalize(
        venv,
        norm_obs=config.norm_obs,
        norm_reward=config.norm_reward,
        clip_obs=config.clip_obs,
        gamma=max(config.ppo.gamma, 1e-6),
        norm_obs_keys=norm_obs_keys(config) if config.norm_obs else None,
    )
    return _channels_first(config, venv)


def _channels_first(config: AgentConfig, venv):
    """Eye images channel-first, as SB3 would wrap them itself; done here so that the training and
    evaluation stacks match wrapper for wrapper (EvalCallback syncs VecNormalize by walking both)."""
    if config.agent != "pixels":
        return venv
    from stable_baselines3.common.vec_env import VecTransposeImage

    return VecTransposeImage(venv)


def make_eval_env(
    config: AgentConfig,
    build=None,
    *,
    seed: int | None = None,
    corrective: str = "if_needed",
    channels_first: bool = True,
):
    """A one-env VecNormalize'd VecEnv whose resets follow a slice of the paper's protocol.

    The corrective step is the paper's (only where the primary error exceeds 1 deg), whatever the
    training env used; the VecNormalize is frozen (training=False) and synced by EvalCallback.
    `channels_first=False` leaves the pixels agent's images as the env gives them (the rllib
    agent's network takes them so).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from dijit_gym.evaluation.protocol import ProtocolConfig, plan_trials

    build = config.build_seeds[0] if build is None else build
    seed = config.seed + 10_000 if seed is None else seed
    n_home, n_previous = config.eval_trials
    protocol = ProtocolConfig(n_home=n_home, n_previous=n_previous, seed=seed)
    plan = plan_trials(protocol)

    def thunk():
        env = make_env(config, build, env_kwargs={"corrective": corrective})
        return ProtocolResets(env, plan, seed=seed, config=protocol)

    venv = DummyVecEnv([thunk])
    venv.seed(seed)
    venv = VecNormalize(
        venv,
        training=False,
        norm_obs=config.norm_obs,
        norm_reward=False,
        clip_obs=config.clip_obs,
        norm_obs_keys=norm_obs_keys(config) if config.norm_obs else None,
    )
    return _channels_first(config, venv) if channels_first else venv
