"""Environment throughput beside its floors, measured side by side in the same run.

Floors: bare `mj_step` for the same simulated time (features mode), plus a bare reused
`mujoco.Renderer` drawing the same frames (pixels mode). The ratio env time / floor time is the
overhead the environment adds. A floor only means something if it does the same work under the
same settings, so the render floor takes the env renderer's own (`floor_renderer`): no
multisampling, shadows and reflections off, the head's own body hidden, a framebuffer of exactly
one image of the env's frame size (with a distorting lens, the frame the env draws before it
remaps it to the observation: its margin included, so the remap counts as the env's own work, like
the sensor model), the backdrop sampled as the env samples it, and the same llvmpipe
threading (Mesa fixes it per process; both are chosen by `dijit_gym.sim.render` for this width).
It draws one image per pass, where the env draws both eyes in one stereo pass.

This machine's speed drifts within a second, so the floor work is interleaved with the env's: in
features mode each env step is followed at once by the floor physics for the ticks it simulated;
in pixels mode (where switching GL contexts every step would slow both) env and floor alternate
in short rounds. Reported: totals and the median round.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time

import gymnasium as gym
import mujoco
import numpy as np

from dijit_gym import FIXATION_ID  # importing dijit_gym registers the ids
from dijit_gym.sim.render import (
    HEAD_BODY_GROUP,
    _choose_rasterizer_threads,
    _sample_scenery_from_nearest_mipmap,
)
from dijit_gym.sim.tick_loop import c_kernel_available

TARGETS = {"features_overhead_ratio_max": 1.5, "pixels_env_steps_per_s_min": 400, "task_vs_fixation_frames_min": 0.8}
# The reference the tasks scored by episodes are measured against: the frame-level fixation env.
FIXATION_FRAMES = "Dijit/FixationFrames"
MAX_SECONDS = 3600.0  # per measurement; more is a typo, not a benchmark


def check_seconds(seconds) -> float:
    """`seconds` as a float in (0, MAX_SECONDS]; ValueError naming the range otherwise."""
    ok = isinstance(seconds, (int, float)) and not isinstance(seconds, bool)
    if not ok or not math.isfinite(seconds) or not 0 < seconds <= MAX_SECONDS:
        raise ValueError(f"seconds must be a number in (0, {MAX_SECONDS:g}], got {seconds!r}")
    return float(seconds)


def missed_targets(result: dict) -> list[str]:
    """The names of the targets a `run_env_benchmark` result missed (empty: all met)."""
    return [name for name, met in result["pass"].items() if not met]


class _EnvRunner:
    """One env taking random saccades (drawn beforehand: the policy's time is not the env's)."""

    def __init__(self, obs_mode: str, seed: int = 0, env_id: str = FIXATION_ID, **make_kwargs):
        self.env = gym.make(env_id, obs_mode=obs_mode, build=1, **make_kwargs)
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


def floor_renderer(model: mujoco.MjModel, width: int, height: int) -> tuple[mujoco.Renderer, mujoco.MjvOption]:
    """A bare `mujoco.Renderer` for (width, height) images with the env renderer's settings.

    Returns the renderer and the scene option to pass to its `update_scene`. The model's
    multisampling and framebuffer size are changed only while the GL context is made.
    """
    saved_samples = model.vis.quality.offsamples
    saved_size = (model.vis.global_.offwidth, model.vis.global_.offheight)
    model.vis.quality.offsamples = 0
    model.vis.global_.offwidth, model.vis.global_.offheight = int(width), int(height)
    _choose_rasterizer_threads(int(width))  # the same decision the env's renderer makes for this width
    try:
        renderer = mujoco.Renderer(model, height=int(height), width=int(width))
    finally:
        model.vis.quality.offsamples = saved_samples
        model.vis.global_.offwidth, model.vis.global_.offheight = saved_size
    _sample_scenery_from_nearest_mipmap(model, renderer._mjr_context)  # its context is current
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    option = mujoco.MjvOption()
    option.geomgroup[HEAD_BODY_GROUP] = 0  # the eye views leave out the head's own body
    return renderer, option


def renderer_settings(context: mujoco.MjrContext, scene: mujoco.MjvScene, option: mujoco.MjvOption) -> dict:
    """What decides a render's cost and content, as plain values (to compare two renderers).

    Shadows and reflections count as on only where the flag is on and the model has something
    to draw with them (a shadow-casting light and a shadow map; a reflective material).
    """
    model_shadows = context.shadowSize > 0 and any(scene.lights[i].castshadow for i in range(scene.nlight))
    return {
        "offsamples": int(context.offSamples),
        "framebuffer": [int(context.offWidth), int(context.offHeight)],
        "shadows": bool(scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW]) and model_shadows,
        "reflections": bool(scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION]) and _any_reflective(scene),
        "hidden_geom_groups": [i for i, shown in enumerate(option.geomgroup) if not shown],
        "llvmpipe_threads": os.environ.get("LP_NUM_THREADS", "default"),
    }


def _any_reflective(scene: mujoco.MjvScene) -> bool:
    return any(scene.geoms[i].reflectance > 0 for i in range(scene.ngeom))


def render_frame_size(head, size: tuple[int, int]) -> tuple[int, int]:
    """The size of each eye's frame the env draws for images of `size`: larger by the lens's
    margin where the build's lens distorts (the frame is then remapped to `size`)."""
    mx, my = head._lens(tuple(size)).margin
    return (int(size[0]) + 2 * mx, int(size[1]) + 2 * my)


class _Floors:
    """Bare MuJoCo doing the same physics and drawing the same frames, with nothing around it."""

    def __init__(self, model: mujoco.MjModel, size=(84, 84)):
        self.model = model
        self.data = mujoco.MjData(model)
        self.data.ctrl[:] = 0.3
        self.substeps = round(1 / 60 / model.opt.timestep)
        self._renderer = None
        self._size = size
        self.settings = None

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
            self._renderer, self._option = floor_renderer(self.model, *self._size)
            self._renderer.update_scene(self.data, camera="left", scene_option=self._option)
            self._renderer.render()
            r = self._renderer
            self.settings = renderer_settings(r._mjr_context, r.scene, self._option)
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
    floors = _Floors(runner.head.model, render_frame_size(runner.head, runner.env.unwrapped.obs_image_size))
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
    frames = sum(r["frames"] for r in per_round)
    physics_s, render_s = sum(r["physics_s"] for r in per_round), sum(r["render_s"] for r in per_round)
    return {
        "env_steps_per_s": steps / env_s,
        "floor_steps_per_s": steps / (physics_s + render_s),
        "overhead_ratio": env_s / (physics_s + render_s),
        "overhead_ratio_median_round": statistics.median(r["ratio"] for r in per_round),
        "overhead_ratio_rounds": [round(r["ratio"], 3) for r in per_round],
        "env_steps_per_s_median_round": statistics.median(r["steps"] / r["s"] for r in per_round),
        "ticks_per_step": sum(r["ticks"] for r in per_round) / steps,
        "frames_per_step": frames / steps,
        "physics_floor_s": physics_s,
        "render_floor_s": render_s,
        "render_floor_ms_per_image": 1e3 * render_s / frames if frames else None,
        "floor_renderer": floors.settings,
        "env_s": env_s,
        "steps": steps,
    }


def task_env_ids() -> dict[str, str]:
    """The tasks scored by episodes (name -> newest registered env id): pursuit and its kin."""
    from dijit_gym.tasks import get_task, task_names

    specs = [get_task(name) for name in task_names()]
    return {spec.name: spec.env_id for spec in specs if not spec.paper_protocol and spec.task.metrics}


def task_unit(env_id: str) -> str:
    """What a task env is measured in: "steps" at 60 Hz frame control (one tick each), "ticks" for
    saccade-level envs (a step settles a saccade: many ticks), so both compare with the frame-level
    fixation env, whose steps are ticks."""
    return "ticks" if gym.spec(env_id).kwargs.get("control") == "saccade" else "steps"


def _measure_tasks(seconds: float, rounds: int) -> dict:
    """Each task env beside the frame-level fixation env, features mode, the fast (projection)
    detector, random actions: in alternating rounds, so both see the same machine."""
    from dijit_gym.tasks.base import latest_env_id

    reference = latest_env_id(FIXATION_FRAMES)
    ids = {"fixation_frames": reference, **task_env_ids()}
    units = {name: "steps" if name == "fixation_frames" else task_unit(env_id) for name, env_id in ids.items()}
    fast = {"head_kwargs": {"target_detector": "projection"}}
    runners = {name: _EnvRunner("features", env_id=env_id, **fast) for name, env_id in ids.items()}
    rates: dict[str, list[float]] = {name: [] for name in runners}
    totals = {name: [0, 0.0] for name in runners}
    for _ in range(rounds):
        for name, runner in runners.items():
            run = runner.run(seconds / rounds)
            rates[name].append(run[units[name]] / run["s"])
            totals[name][0] += run[units[name]]
            totals[name][1] += run["s"]
    for runner in runners.values():
        runner.close()
    out = {"reference": reference, "detector": "projection", "obs_mode": "features"}
    for name, env_id in ids.items():
        unit = units[name]
        entry = {
            "env_id": env_id,
            "unit": unit,
            f"env_{unit}_per_s": totals[name][0] / totals[name][1],
            f"env_{unit}_per_s_median_round": statistics.median(rates[name]),
        }
        if name != "fixation_frames":
            ratios = [a / b for a, b in zip(rates[name], rates["fixation_frames"])]
            entry["vs_fixation_frames"] = entry[f"env_{unit}_per_s"] / out["fixation_frames"]["env_steps_per_s"]
            entry["vs_fixation_frames_median_round"] = statistics.median(ratios)
            entry["vs_fixation_frames_rounds"] = [round(r, 3) for r in ratios]
        out[name] = entry
    return out


def run_env_benchmark(seconds: float = 3.0, rounds: int = 7) -> dict:
    """Env steps per second in features and pixels modes, each beside its floor; and each task
    env scored by episodes beside the frame-level fixation env (`tasks`: steps per second, or
    simulated ticks per second for saccade-level envs, `task_unit`)."""
    seconds = check_seconds(seconds)
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise ValueError(f"rounds must be a positive integer, got {rounds!r}")
    out = {
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__},
        "tick_loop": "c" if c_kernel_available() and os.environ.get("DIJIT_TICK_LOOP") != "python" else "python",
    }
    for mode in ("features", "pixels"):
        out[mode] = _measure(mode, seconds, rounds)
    out["tasks"] = _measure_tasks(seconds, rounds)
    out["targets"] = TARGETS
    out["pass"] = {
        "features_overhead": out["features"]["overhead_ratio"] <= TARGETS["features_overhead_ratio_max"],
        "pixels_rate": out["pixels"]["env_steps_per_s_median_round"] >= TARGETS["pixels_env_steps_per_s_min"],
    }
    for name in task_env_ids():
        ratio = out["tasks"][name]["vs_fixation_frames_median_round"]
        out["pass"][f"{name}_vs_fixation_frames"] = ratio >= TARGETS["task_vs_fixation_frames_min"]
    return out
