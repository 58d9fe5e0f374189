"""Environment throughput beside its floors, measured side by side in the same run.

Floors: bare `mj_step` for the same simulated time (features mode), plus a bare reused
`mujoco.Renderer` drawing the same frames (pixels mode). The ratio env time / floor time is the
overhead the environment adds. This machine's speed drifts within a second, so the floor work is
interleaved with the env's: in features mode each env step is followed at once by the floor
physics for the ticks it simulated; in pixels mode (where switching GL contexts every step would
slow both) env and floor alternate in short rounds. Reported: totals and the median round.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import gymnasium as gym
import mujoco
import numpy as np

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.sim.render import HEAD_BODY_GROUP
from dijit_gym.sim.tick_loop import c_kernel_available

TARGETS = {"features_overhead_ratio_max": 1.5, "pixels_env_steps_per_s_min": 400}


class _EnvRunner:
    """One env taking random saccades (drawn beforehand: the policy's time is not the env's)."""

    def __init__(self, obs_mode: str, seed: int = 0):
        self.env = gym.make("Dijit/Fixation-v0", obs_mode=obs_mode, build=1)
        self.head = self.env.unwrapped.head
        self.pixels = obs_mode != "features"
        self.env.reset(seed=seed)
        self.actions = np.random.default_rng(seed).uniform(-1, 1, (4096, *self.env.action_space.shape))
        self.actions = self.actions.astype(np.float32)
        self.steps = 0
        self.run(0.2)  # warm up: renderer creation, caches

    def step(self) -> tuple[float, int, int]:
        """One step (and the reset that follows an episode's end): seconds, ticks, frames."""
        ticks0 = self.head.state.tick  # unseeded resets keep the head's clock running
        start = time.perf_counter()
        _, _, term, trunc, _ = self.env.step(self.actions[self.steps % len(self.actions)])
        observations = 1
        if term or trunc:
            self.env.reset()
            observations += 1
        elapsed = time.perf_counter() - start
        self.steps += 1
        # Every observation (after each step and each reset) renders both eyes in pixels mode.
        return elapsed, self.head.state.tick - ticks0, 2 * observations if self.pixels else 0

    def run(self, seconds: float, after_each_step=None) -> dict:
        """Steps for `seconds` of env time; `after_each_step(ticks, frames)` returns floor seconds."""
        total = {"steps": 0, "ticks": 0, "frames": 0, "s": 0.0, "floor_s": 0.0}
        while total["s"] < seconds:
            elapsed, ticks, frames = self.step()
            total["steps"] += 1
            total["ticks"] += ticks
            total["frames"] += frames
            total["s"] += elapsed
            if after_each_step is not None:
                total["floor_s"] += after_each_step(ticks, frames)
        return total

    def close(self) -> None:
        self.env.close()


class _Floors:
    """Bare MuJoCo doing the same physics and drawing the same frames, with nothing around it."""

    def __init__(self, model: mujoco.MjModel, size=(84, 84)):
        self.model = model
        self.data = mujoco.MjData(model)
        self.data.ctrl[:] = 0.3
        self.substeps = round(1 / 60 / model.opt.timestep)
        self._renderer = None
        self._size = size

    def physics(self, ticks: int) -> float:
        data, start = self.data, time.perf_counter()
        for i in range(ticks):
            if i % 20 == 0:
                data.ctrl[:] = -data.ctrl  # keep the servos moving, as saccades do
            mujoco.mj_step(self.model, data, nstep=self.substeps)
        return time.perf_counter() - start

    def render(self, frames: int) -> float:
        if self._renderer is None:
            mujoco.mj_forward(self.model, self.data)
            self._renderer = mujoco.Renderer(self.model, height=self._size[1], width=self._size[0])
            self._option = mujoco.MjvOption()
            self._option.geomgroup[HEAD_BODY_GROUP] = 0  # the eye views leave out the head's own body too
            self._renderer.update_scene(self.data, camera="left", scene_option=self._option)
            self._renderer.render()
        renderer, start = self._renderer, time.perf_counter()
        for i in range(frames):
            renderer.update_scene(self.data, camera="left" if i % 2 == 0 else "right", scene_option=self._option)
            renderer.render()
        return time.perf_counter() - start

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()


def _measure(obs_mode: str, seconds: float, rounds: int) -> dict:
    runner = _EnvRunner(obs_mode)
    floors = _Floors(runner.head.model)
    per_round = []
    for _ in range(rounds):
        if runner.pixels:
            run = runner.run(seconds / rounds)
            run["physics_s"], run["render_s"] = floors.physics(run["ticks"]), floors.render(run["frames"])
        else:
            run = runner.run(seconds / rounds, after_each_step=lambda ticks, _frames: floors.physics(ticks))
            run["physics_s"], run["render_s"] = run["floor_s"], 0.0
        run["ratio"] = run["s"] / (run["physics_s"] + run["render_s"])
        per_round.append(run)
    runner.close()
    floors.close()
    steps, env_s = sum(r["steps"] for r in per_round), sum(r["s"] for r in per_round)
    physics_s, render_s = sum(r["physics_s"] for r in per_round), sum(r["render_s"] for r in per_round)
    return {
        "env_steps_per_s": steps / env_s,
        "floor_steps_per_s": steps / (physics_s + render_s),
        "overhead_ratio": env_s / (physics_s + render_s),
        "overhead_ratio_median_round": statistics.median(r["ratio"] for r in per_round),
        "overhead_ratio_rounds": [round(r["ratio"], 3) for r in per_round],
        "env_steps_per_s_median_round": statistics.median(r["steps"] / r["s"] for r in per_round),
        "ticks_per_step": sum(r["ticks"] for r in per_round) / steps,
        "frames_per_step": sum(r["frames"] for r in per_round) / steps,
        "physics_floor_s": physics_s,
        "render_floor_s": render_s,
        "env_s": env_s,
        "steps": steps,
    }


def run_env_benchmark(seconds: float = 3.0, rounds: int = 7) -> dict:
    """Env steps per second in features and pixels modes, each beside its floor."""
    out = {
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__},
        "tick_loop": "c" if c_kernel_available() and os.environ.get("DIJIT_TICK_LOOP") != "python" else "python",
    }
    for mode in ("features", "pixels"):
        out[mode] = _measure(mode, seconds, rounds)
    out["targets"] = TARGETS
    out["pass"] = {
        "features_overhead": out["features"]["overhead_ratio"] <= TARGETS["features_overhead_ratio_max"],
        "pixels_rate": out["pixels"]["env_steps_per_s_median_round"] >= TARGETS["pixels_env_steps_per_s_min"],
    }
    return out
