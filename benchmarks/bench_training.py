"""PPO training throughput (env steps/s) for both agents, beside the env's own stepping rate. JSON out.

Each agent is trained with its preset (agents/presets.py) for a fixed number of timesteps, with
no evaluation or checkpoints; the env rate is the same env (same obs mode, build and kwargs)
stepped in this process just before, with random actions of full and of one-tenth scale (a
step is a settled saccade: its cost grows with the amplitude, and PPO's saccades shrink as it
learns). `--variants` adds torch 2 threads and
subprocess vector envs, the two settings docs/agents.md compares.

    python benchmarks/bench_training.py [--features-steps 8192] [--pixels-steps 2048] [--variants]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

from machine_info import machine_info  # noqa: E402  (benchmarks/machine_info.py)


def env_rate(config, seconds: float, scale: float = 1.0) -> dict:
    """Single-env steps/s with random actions times `scale` (resets included), as the agent's env is
    built. A step is one settled saccade, so its cost grows with the amplitude: scale 1 (saccades up
    to max_delta_deg) is the slow end, scale 0.1 (a few degrees, like a trained agent's corrective
    saccades) the fast end."""
    import numpy as np

    from agents.envs import make_env

    env = make_env(config, config.build_seeds[0])
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = env.action_space.shape

    def act():
        return (scale * rng.uniform(-1, 1, shape)).astype(np.float32)

    for _ in range(10):  # warm-up: renderer, caches
        if any(env.step(act())[2:4]):
            env.reset()
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        steps += 1
        if any(env.step(act())[2:4]):
            env.reset()
    wall = time.perf_counter() - t0
    env.close()
    return {"steps_per_s": round(steps / wall, 1), "steps": steps, "seconds": round(wall, 2)}


def train_rate(config, timesteps: int) -> dict:
    """PPO.learn steps/s, split into rollout (env + policy forward) and update time."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.envs import make_vec_env
    from agents.train import make_model

    class Timer(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rollout_s = 0.0

        def _on_rollout_start(self):
            self._t = time.perf_counter()

        def _on_rollout_end(self):
            self.rollout_s += time.perf_counter() - self._t

        def _on_step(self):
            return True

    torch.set_num_threads(config.torch_threads)
    venv = make_vec_env(config)
    try:
        model = make_model(config, venv)
        model.learn(config.rollout_size)  # warm-up: one rollout and update, not timed
        timer = Timer()
        t0 = time.perf_counter()
        model.learn(timesteps, callback=timer, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
        done = model.num_timesteps - config.rollout_size
    finally:
        venv.close()
    return {
        "steps_per_s": round(done / wall, 1),
        "timesteps": int(done),
        "seconds": round(wall, 2),
        "rollout_share": round(timer.rollout_s / wall, 3),
        "n_envs": config.n_envs,
        "vec_env": config.vec_env,
        "torch_threads": config.torch_threads,
        "device": str(model.device),
    }


def main(argv=None) -> dict:
    import torch

    from agents.presets import preset

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--features-steps", type=int, default=8192)
    p.add_argument("--pixels-steps", type=int, default=2048)
    p.add_argument("--env-seconds", type=float, default=4.0)
    p.add_argument("--variants", action="store_true", help="also torch 2 threads and subprocess envs")
    args = p.parse_args(argv)
    out = {
        "machine": machine_info(torch=torch.__version__, cuda=torch.cuda.is_available()),
    }
    for agent, steps in (("features", args.features_steps), ("pixels", args.pixels_steps)):
        config = dataclasses.replace(preset(agent), eval_freq=0, checkpoint_freq=0)
        if agent == "pixels" and not torch.cuda.is_available():
            config = dataclasses.replace(config, device="cpu")
        row = {
            "env_random_actions": env_rate(config, args.env_seconds),
            "env_small_actions": env_rate(config, args.env_seconds, scale=0.1),
            "train": train_rate(config, steps),
        }
        for key in ("env_random_actions", "env_small_actions"):
            row[f"train_over_{key}"] = round(row["train"]["steps_per_s"] / row[key]["steps_per_s"], 3)
        if args.variants:
            row["train_torch_2_threads"] = train_rate(dataclasses.replace(config, torch_threads=2), steps)
            row["train_subproc"] = train_rate(dataclasses.replace(config, vec_env="subproc"), steps)
        out[agent] = row
    out["machine"]["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
