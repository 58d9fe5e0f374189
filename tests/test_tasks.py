"""The Task seam: DijitEnv composes a task's hooks, and tasks reach the head only through its interface."""

from __future__ import annotations

import ast
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import dijit_gym.tasks
from dijit_gym.envs import dijit_env
from dijit_gym.envs.dijit_env import DijitEnv
from dijit_gym.tasks import FixationTask, Task


class CountingTask(Task):
    """A task of the test's own: drives the eyes, adds an observation key, ends after 3 steps."""

    motors = ("left_pan", "right_pan")

    def observation_extras_space(self):
        return {"steps": gym.spaces.Box(0, 10, (1,), np.float32)}

    def observation_extras(self, head):
        return {"steps": np.array([self.steps], np.float32)}

    def reset(self, head, rng, target, start):
        self.steps = 0
        return start, {}, {"amplitude_deg": {}}

    def score(self, head, pixels, step):
        self.steps = step + 1
        return -float(step), self.steps >= 3, {"counted": self.steps}


def test_a_task_of_ones_own_is_composed_into_spaces_observations_and_episodes(monkeypatch):
    monkeypatch.setattr(dijit_env, "_make_task", lambda name, **kwargs: CountingTask())
    env = DijitEnv(control="frame")
    try:
        assert env.action_space.shape == (2,)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs) and obs["steps"][0] == 0
        for step in range(3):
            obs, reward, terminated, _, info = env.step(np.zeros(2, np.float32))
            assert (reward, terminated, info["counted"], obs["steps"][0]) == (-step, step == 2, step + 1, step + 1)
        check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_the_registered_fixation_envs_run_on_the_fixation_task():
    for env_id in ("Dijit/Fixation-v1", "Dijit/FixationFrames-v1"):
        env = gym.make(env_id)
        try:
            assert isinstance(env.unwrapped.task_model, FixationTask)
        finally:
            env.close()


def test_tasks_never_touch_mujoco_or_the_simulator_directly():
    root = Path(dijit_gym.tasks.__file__).parent
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            names += [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            for name in names:
                assert not name.startswith(("mujoco", "dijit_gym.sim")), f"{path.name} imports {name}"
