"""Tasks `DijitEnv(task=NAME)` composes with a head (see `base.Task`): `fixation` (the paper's
saccade to an ArUco marker) and `none` (no target, no reward: the base of `Dijit/Head-v1`)."""

from dijit_gym.tasks.base import Task
from dijit_gym.tasks.fixation import FixationTask

TASKS = ("fixation", "none")

__all__ = ["TASKS", "FixationTask", "Task"]
