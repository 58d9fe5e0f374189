"""The Task seam: DijitEnv composes a task's hooks, and tasks reach the head only through its interface."""

from __future__ import annotations

import ast
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dijit_gym.tasks
from dijit_gym.envs import dijit_env
from dijit_gym.envs.dijit_env import DijitEnv
from dijit_gym.tasks import FixationTask, Task, TaskSpec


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
    monkeypatch.setattr(dijit_env, "_make_task", lambda spec, settings, kwargs: CountingTask())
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
    for env_id in ("Dijit/Fixation-v3", "Dijit/FixationFrames-v3"):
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


COUNTING_SPEC = TaskSpec(name="counting", task=CountingTask, env_name="Dijit/Counting", kwargs={"limit": 3})


def test_a_task_registered_through_an_entry_point_is_made_by_name_with_its_own_kwargs(monkeypatch):
    from importlib.metadata import EntryPoint

    from dijit_gym import registry

    real = registry.entry_points
    ours = EntryPoint(name="counting", value="test_tasks:COUNTING_SPEC", group=registry.TASKS)
    monkeypatch.setattr(
        registry, "entry_points", lambda group: [*real(group=group), *([ours] if group == registry.TASKS else [])]
    )
    seen = []
    monkeypatch.setattr(CountingTask, "from_env", classmethod(lambda cls, settings, **kw: seen.append(kw) or cls()))
    assert "counting" in dijit_gym.tasks.task_names()
    env = DijitEnv(task="counting", control="frame", limit=5)
    try:
        assert isinstance(env.task_model, CountingTask) and seen == [{"limit": 5}]
    finally:
        env.close()
    with pytest.raises(
        TypeError, match=r"unexpected keyword arguments \['limits'\]; task 'counting' takes its own: limit"
    ):
        DijitEnv(task="counting", limits=5)
    with pytest.raises(ValueError, match="corrective is not a kwarg of task 'counting'"):
        DijitEnv(task="counting", corrective="never")
    with pytest.raises(ValueError, match="task must be one of"):
        DijitEnv(task="countin")


def test_fixation_declares_its_metrics_and_computes_them_from_the_step_infos():
    env = gym.make(dijit_gym.tasks.get_task("fixation").env_id, corrective="always")
    try:
        task = env.unwrapped.task_model
        env.reset(seed=3)
        infos = [env.step(env.action_space.sample() * 0.1)[4] for _ in range(2)]
        metrics = task.episode_metrics(infos)
        assert set(metrics) == {key for m in task.metrics for key in m.keys()}
        assert metrics["left_primary_error_deg"] == infos[0]["left_error_deg"]
        assert metrics["right_final_error_deg"] == infos[1]["right_error_deg"]
        assert task.baseline_policy == "homography" and task.main_metric == "primary_error_deg"
    finally:
        env.close()
