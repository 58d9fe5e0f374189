"""Environment throughput beside its floors, measured in the same run.

Floors: bare `mj_step` for the same simulated time (features mode), plus a bare reused
`mujoco.Renderer` drawing the same frames (pixels mode). The ratio env time / floor time is the
overhead the environment adds; absolute rates on a shared 2-core machine are noisy.
"""

from __future__ import annotations

import platform
import time

import gymnasium as gym
import mujoco
import numpy as np

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.sim.render import HEAD_BODY_GROUP


def _run_env(obs_mode: str, seconds: float, seed: int = 0) -> dict:
    env = gym.make("Dijit/Fixation-v0", obs_mode=obs_mode, build=1)
    head = env.unwrapped.head
    env.reset(seed=seed)
    # Random saccades, drawn beforehand: the policy's time is not the environment's.
    actions = np.random.default_rng(seed).uniform(-1, 1, (4096, *env.action_space.shape)).astype(np.float32)
    for i in range(20):  # warm up: renderer creation, caches
        _, _, term, trunc, _ = env.step(actions[i])
        if term or trunc:
            env.reset()
    ticks0 = head.state.tick  # unseeded resets keep the head's clock running
    resets = steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, term, trunc, _ = env.step(actions[steps % len(actions)])
        steps += 1
        if term or trunc:
            env.reset()
            resets += 1
    elapsed = time.perf_counter() - start
    # Every observation (after each step and each reset) renders both eyes in pixels mode.
    frames = 2 * (steps + resets) if obs_mode != "features" else 0
    model = head.model
    ticks = head.state.tick - ticks0
    env.close()
    return {
        "steps": steps,
        "resets": resets,
        "ticks": ticks,
        "frames": frames,
        "seconds": elapsed,
        "model": model,
    }


def _physics_floor(model: mujoco.MjModel, ticks: int) -> float:
    data = mujoco.MjData(model)
    substeps = round(1 / 60 / model.opt.timestep)
    data.ctrl[:] = 0.3
    start = time.perf_counter()
    for i in range(ticks):
        if i % 20 == 0:
            data.ctrl[:] = -data.ctrl  # keep the servos moving, as saccades do
        mujoco.mj_step(model, data, nstep=substeps)
    return time.perf_counter() - start


def _render_floor(model: mujoco.MjModel, frames: int, size=(84, 84)) -> float:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, height=size[1], width=size[0])
    option = mujoco.MjvOption()
    option.geomgroup[HEAD_BODY_GROUP] = 0  # the eye views leave out the head's own body too
    renderer.update_scene(data, camera="left", scene_option=option)
    renderer.render()
    start = time.perf_counter()
    for i in range(frames):
        renderer.update_scene(data, camera="left" if i % 2 == 0 else "right", scene_option=option)
        renderer.render()
    elapsed = time.perf_counter() - start
    renderer.close()
    return elapsed


def run_env_benchmark(seconds: float = 3.0) -> dict:
    """Env steps per second in features and pixels modes, each beside its floor."""
    out = {
        "machine": {
            "cpu_count": __import__("os").cpu_count(),
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
        }
    }
    for mode in ("features", "pixels"):
        run = _run_env(mode, seconds)
        physics = _physics_floor(run["model"], run["ticks"])
        render = _render_floor(run["model"], run["frames"]) if run["frames"] else 0.0
        floor = physics + render
        out[mode] = {
            "env_steps_per_s": run["steps"] / run["seconds"],
            "floor_steps_per_s": run["steps"] / floor,
            "overhead_ratio": run["seconds"] / floor,
            "ticks_per_step": run["ticks"] / run["steps"],
            "physics_floor_s": physics,
            "render_floor_s": render,
            "env_s": run["seconds"],
            "steps": run["steps"],
            "resets": run["resets"],
        }
    out["targets"] = {"features_overhead_ratio_max": 1.5, "pixels_env_steps_per_s_min": 400}
    out["pass"] = {
        "features_overhead": out["features"]["overhead_ratio"] <= 1.5,
        "pixels_rate": out["pixels"]["env_steps_per_s"] >= 400,
    }
    return out
