"""Tasks `DijitEnv(task=NAME)` composes with a head (see `base.Task`), registered by name as
`base.TaskSpec` objects through the `dijit_gym.tasks` entry points (pyproject.toml): `fixation`
(the paper's saccade to an ArUco marker), `pursuit` (a moving marker at 60 Hz, with visual
latency), `stabilize` (a still marker while the neck swings), `search` (a marker out of view,
found with the neck) and `none` (no target, no reward: the base of `Dijit/Head-v3`). docs/tasks.md says how
to add one."""

from __future__ import annotations

from dijit_gym import registry
from dijit_gym.tasks.base import EnvSettings, Metric, Task, TaskSpec
from dijit_gym.tasks.fixation import FixationTask


def task_names() -> tuple[str, ...]:
    """The registered task names, sorted."""
    return registry.names(registry.TASKS)


def get_task(name: str) -> TaskSpec:
    """The registered `TaskSpec` called `name`; ValueError listing the registered ones otherwise."""
    ep, _ = registry.find(registry.TASKS, name, "task")
    spec = registry.load(ep, "task")
    if not isinstance(spec, TaskSpec) or spec.name != name:
        raise TypeError(f"entry point {ep.value} for task {name!r} is not a TaskSpec named {name!r}")
    return spec


__all__ = ["EnvSettings", "FixationTask", "Metric", "Task", "TaskSpec", "get_task", "task_names"]
