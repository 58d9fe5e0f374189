"""The `Task` seam: what an episode asks of the head, apart from how the head is driven.

`DijitEnv` composes a head (simulated or real), a task, an observation mode and an action
mapping; dm_control's Physics/Task split is the model. A task owns target placement, what is
detected for the observation, reward, termination, its extra observation keys and its info; it
never touches MuJoCo directly, only the `Head` interface and, where the head offers it, the
simulation-access protocol (`dijit_gym.head.simulation_access`).

Call order, per episode: `reset` once (after the env has chosen the start and homed the head),
then per step `adjust_command` before the command is sent, `detect` after it settled (or ticked),
and `score` on those detections.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from dijit_gym.head import MOTOR_NAMES, Head


class Task:
    """A task's hooks, each with the do-nothing default: no target, no reward, no termination."""

    #: the motors the policy drives, by name (dijit_gym.head.MOTOR_INDEX)
    motors: tuple[str, ...] = ()
    #: the policy also sets both cameras' optics (a Dict action of motors and optics)
    drives_optics: bool = False
    #: whether reset(options={"target": ...}) applies
    takes_target_option: bool = False

    def observation_extras_space(self) -> dict[str, spaces.Space]:
        """Observation keys this task adds to the observation mode's (none by default)."""
        return {}

    def observation_extras(self, head: Head) -> dict[str, np.ndarray]:
        return {}

    def reset(self, head: Head, rng: np.random.Generator, target: dict | None, start: str) -> tuple[str, dict, dict]:
        """Set up an episode; returns (start, detections {camera: pixel or None}, reset info)."""
        return start, {}, {"amplitude_deg": {}}

    def adjust_command(self, values: np.ndarray, current: np.ndarray, step: int) -> np.ndarray:
        """The motor values to send for the policy's `values` at step `step` (0-based)."""
        return values

    def detect(self, head: Head) -> dict:
        """What the observation's detections hold after a step: {camera: pixel or None}."""
        return {}

    def score(self, head: Head, pixels: dict, step: int) -> tuple[float, bool, dict]:
        """(reward, terminated, info) for step `step` (0-based) from its detections."""
        return 0.0, False, {}


class NoTask(Task):
    """`task="none"` (`Dijit/Head-v1`): the policy drives every motor and both cameras' optics."""

    motors = MOTOR_NAMES
    drives_optics = True
