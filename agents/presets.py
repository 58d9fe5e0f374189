"""Starting configurations for the two agents, tuned on the 2-core CPU machine (docs/agents.md)."""

from __future__ import annotations

import dataclasses

from agents.config import AgentConfig, PPOParams

# A distribution of heads: 16 training units; evaluations use seeds outside this range.
DISTRIBUTION_BUILDS = tuple(range(1, 17))


PRESET_TASKS = ("fixation", "pursuit", "stabilize", "search")


def preset(agent: str = "features", *, builds: str = "single", task: str = "fixation") -> AgentConfig:
    """The default config of `agent` ("features" | "pixels") over one build (seed 0) or the
    distribution `DISTRIBUTION_BUILDS` (`builds="distribution"`), for `task` (one of `PRESET_TASKS`)."""
    if builds not in ("single", "distribution"):
        raise ValueError(f"builds must be 'single' or 'distribution', got {builds!r}")
    if task not in PRESET_TASKS:
        raise ValueError(f"task must be one of {PRESET_TASKS} (the tasks with a preset), got {task!r}")
    build_seeds = (0,) if builds == "single" else DISTRIBUTION_BUILDS
    if task == "pursuit":
        return pursuit_preset(agent, build_seeds)
    if task == "stabilize":
        return stabilize_preset(agent, build_seeds)
    if task == "search":
        return search_preset(agent, build_seeds)
    if agent == "features":
        return AgentConfig(agent="features", build_seeds=build_seeds, device="cpu")
    if agent == "pixels":
        ppo = PPOParams(
            learning_rate=5e-4,
            n_steps=64,
            # minibatches of 32: eight times the gradient steps of 256 for the same compute per
            # sample; learned faster within the 100k saccades (docs/agents.md, the pixels ablation)
            batch_size=32,
            n_epochs=4,
            net_arch_pi=(128, 128),
            net_arch_vf=(128, 128),
            activation="tanh",
            cnn_channels=(8, 16, 16),
            cnn_features_dim=128,
        )
        return AgentConfig(
            agent="pixels",
            total_timesteps=100_000,
            n_envs=max(8, len(build_seeds)),  # one env per build: over the distribution, each of its heads
            build_seeds=build_seeds,
            ppo=ppo,
            eval_freq=20_000,
            checkpoint_freq=50_000,
            device="auto",
        )
    raise ValueError(f"agent must be 'features' or 'pixels', got {agent!r}")


def pursuit_preset(agent: str, build_seeds: tuple, task: str = "pursuit") -> AgentConfig:
    """`Dijit/Pursuit-v3`'s features agent (an untuned starting point: docs/agents.md). It sees its
    last 8 observations (133 ms), since detections arrive late and a velocity needs more than one
    frame; gamma 0.9 since an action shows in the error only after the visual latency; small
    action noise (exp(-2) of 10 deg per tick) for sub-degree tracking."""
    if agent != "features":
        raise ValueError(f"task {task!r} has a preset for the features agent only, got {agent!r}")
    ppo = PPOParams(
        learning_rate=3e-4,
        n_steps=180,  # one whole episode per env and rollout
        batch_size=720,
        n_epochs=10,
        gamma=0.9,
        gae_lambda=0.95,
        log_std_init=-2.0,
        net_arch_pi=(256, 256),
        net_arch_vf=(256, 256),
    )
    return AgentConfig(
        agent="features",
        task=task,
        history=8,
        total_timesteps=1_000_000,
        n_envs=8,
        build_seeds=build_seeds,
        env_kwargs={"max_delta_deg": 10.0},
        wide_amplitude_prob=0.0,
        ppo=ppo,
        eval_freq=0,
        checkpoint_freq=200_000,
        device="cpu",
    )


def stabilize_preset(agent: str, build_seeds: tuple) -> AgentConfig:
    """`Dijit/Stabilize-v3`'s features agent: pursuit's (an untuned starting point), since the task
    has the same shape: 60 Hz, 3 s episodes, late detections. The 8 stacked observations give it
    the neck's commanded velocity (neck motors in `motors`) and the IMUs' rates beside them."""
    return pursuit_preset(agent, build_seeds, task="stabilize")


def search_preset(agent: str, build_seeds: tuple) -> AgentConfig:
    """`Dijit/Search-v3`'s features agent (an untuned starting point): saccade-level steps of the
    neck and the eyes, at most 30 deg each; the last 4 observations, so that it can tell where it
    has already looked; gamma 0.95 over episodes of up to 24 saccades."""
    if agent != "features":
        raise ValueError(f"task 'search' has a preset for the features agent only, got {agent!r}")
    ppo = PPOParams(learning_rate=3e-4, n_steps=96, batch_size=384, n_epochs=10, gamma=0.95, gae_lambda=0.95)
    return AgentConfig(
        agent="features",
        task="search",
        history=4,
        total_timesteps=300_000,
        n_envs=8,
        build_seeds=build_seeds,
        env_kwargs={"max_delta_deg": 30.0},
        wide_amplitude_prob=0.0,
        ppo=ppo,
        eval_freq=0,
        checkpoint_freq=100_000,
        device="cpu",
    )


def tiny(config: AgentConfig, timesteps: int = 64) -> AgentConfig:
    """A few-second version of `config` for tests: small nets, tiny rollouts, no evaluation."""
    ppo = dataclasses.replace(
        config.ppo,
        n_steps=16,
        batch_size=32,
        n_epochs=1,
        net_arch_pi=(16,),
        net_arch_vf=(16,),
        cnn_channels=(4, 4),
        cnn_features_dim=16,
    )
    return dataclasses.replace(
        config, total_timesteps=timesteps, n_envs=2, ppo=ppo, eval_freq=0, checkpoint_freq=0, device="cpu"
    )
