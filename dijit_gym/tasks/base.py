"""The `Task` seam: what an episode asks of the head, apart from how the head is driven.

`DijitEnv` composes a head (simulated or real), a task, an observation mode and an action
mapping; dm_control's Physics/Task split is the model. A task owns target placement, what is
detected for the observation, reward, termination, its extra observation keys and its info; it
never touches MuJoCo directly, only the `Head` interface and, where the head offers it, the
simulation-access protocol (`dijit_gym.head.simulation_access`).

Call order, per episode: `reset` once (after the env has chosen the start and homed the head),
then per step `adjust_command` before the command is sent, `detect` after it settled (or ticked),
and `score` on those detections; `visual_observation` sees every observation before the policy
does (a task that models visual latency hands back older detections and images there).

A task also declares what it is scored by (`metrics`, computed per episode by
`episode_metrics` from the episode's step infos, with `main_metric` first among them) and which
registered policy is its baseline (`baseline_policy`). Tasks register by name through the
`dijit_gym.tasks` entry points as a `TaskSpec` (docs/tasks.md shows how to add one).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np
from gymnasium import spaces

from dijit_gym.envs.targets import TargetDistribution, gaze_basis
from dijit_gym.envs.validation import check_target_spec
from dijit_gym.head import CAMERAS, MOTOR_NAMES, Head, simulation_access

PER = ("episode", "trial")
BETTER = ("lower", "higher")


@dataclasses.dataclass(frozen=True)
class Metric:
    """One number a task is scored by.

    `per`: "episode" (one value per episode) or "trial" (per trial of a protocol: fixation's
    saccades); `per_eye`: one value per camera, named `{camera}_{name}` in `episode_metrics`.
    """

    name: str
    unit: str
    description: str
    per: str = "episode"
    per_eye: bool = True
    better: str = "lower"

    def __post_init__(self):
        if self.per not in PER or self.better not in BETTER:
            raise ValueError(f"metric {self.name}: per must be one of {PER}, better one of {BETTER}")

    def keys(self) -> tuple[str, ...]:
        """The names this metric has in `episode_metrics`' result."""
        return tuple(f"{cam}_{self.name}" for cam in CAMERAS) if self.per_eye else (self.name,)


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """A task's registration (an entry point of group `dijit_gym.tasks` names one).

    `task`: the Task class, built by `task.from_env(settings, **kwargs)`; `kwargs`: the task's
    own env kwargs with their defaults (`gym.make(id, name=value)` passes them through `DijitEnv`);
    `env_name`: the registered id without its version (`dijit evaluate --task` runs the latest
    version); `paper_protocol`: scored by the paper's protocol (fixation), not by episodes.
    """

    name: str
    task: type[Task]
    env_name: str
    kwargs: Mapping[str, object] = dataclasses.field(default_factory=dict)
    paper_protocol: bool = False

    @property
    def env_id(self) -> str:
        """The newest registered version of `env_name` (e.g. Dijit/Pursuit-v3)."""
        return latest_env_id(self.env_name)


def require_simulation(head: Head, task: str, why: str):
    """The head's simulation access, or RuntimeError naming what `task` needs it for (`why`)."""
    access = simulation_access(head)
    if access is None:
        raise RuntimeError(
            f"task {task!r} {why}, which needs simulation access (the simulated head, or a hardware head "
            "on `dijit emulator`); on a real head use task 'fixation'"
        )
    return access


def check_target_keys(task: str, spec, keys: Sequence[str]) -> dict:
    """A copy of a task's `target` reset option; TypeError unless a dict, ValueError on keys not in `keys`."""
    if not isinstance(spec, dict):
        raise TypeError(f"reset option 'target' for task {task!r} must be a dict with keys from {tuple(keys)}")
    unknown = sorted(set(map(str, spec)) - set(keys))
    if unknown:
        raise ValueError(f"unknown target keys {unknown} for task {task!r}; allowed: {', '.join(keys)}")
    return dict(spec)


def cyclopean_gaze(sim) -> tuple:
    """(gaze basis: forward, right, up of both eyes' mean optical axis; the point midway between
    the optical centres) of a simulated head now."""
    (rot_l, centre_l), (rot_r, centre_r) = sim.camera_pose("left"), sim.camera_pose("right")
    return gaze_basis(rot_l[:, 2] + rot_r[:, 2], -(rot_l[:, 1] + rot_r[:, 1])), (centre_l + centre_r) / 2


def latest_env_id(env_name: str) -> str:
    """`env_name`-vN for the largest N registered with Gymnasium; ValueError if none is."""
    import gymnasium as gym

    import dijit_gym  # noqa: F401  (registers the ids)

    prefix = f"{env_name}-v"
    versions = [int(i[len(prefix) :]) for i in gym.registry if i.startswith(prefix) and i[len(prefix) :].isdigit()]
    if not versions:
        raise ValueError(f"no env {env_name}-vN is registered")
    return f"{prefix}{max(versions)}"


@dataclasses.dataclass(frozen=True)
class EnvSettings:
    """What `DijitEnv` checked and hands every task: its task-level kwargs, as given."""

    control: str
    neck: bool
    corrective: str
    corrective_threshold_deg: float
    lost_target_error_deg: float
    targets: TargetDistribution
    target_wait_s: float


#: the task-level DijitEnv kwargs, what `Task.env_kwargs` chooses from (`control` and
#: `target_depth_m` are the env's own: a task that runs under one control only refuses the other)
ALL_ENV_KWARGS = (
    *(f.name for f in dataclasses.fields(EnvSettings) if f.name not in ("control", "targets")),
    "start_home_prob",
)


class Task:
    """A task's hooks, each with the do-nothing default: no target, no reward, no termination."""

    #: the motors the policy drives, by name (dijit_gym.head.MOTOR_INDEX)
    motors: tuple[str, ...] = ()
    #: the policy also sets both cameras' optics (a Dict action of motors and optics)
    drives_optics: bool = False
    #: whether reset(options={"target": ...}) applies
    takes_target_option: bool = False
    #: the starts reset may take ("previous": where the last episode left the eyes)
    starts: tuple[str, ...] = ("home", "previous")
    #: the task-level `DijitEnv` kwargs (`EnvSettings` fields) this task reads; any other given
    #: a value other than its default is refused, naming the task
    env_kwargs: tuple[str, ...] = ()
    #: what the task is scored by, and the one its comparisons lead with
    metrics: tuple[Metric, ...] = ()
    main_metric: str | None = None
    #: the registered policy (`dijit_gym.policies`) that is this task's baseline
    baseline_policy: str | None = None

    @classmethod
    def from_env(cls, settings: EnvSettings, **kwargs) -> Task:
        """The task for these env settings and its own kwargs (checked here, one clear error each)."""
        return cls(**kwargs)

    def episode_condition(self, reset_info: dict) -> str | None:
        """What an episode's reset drew that its metrics are grouped by in reports (None: no groups)."""
        return None

    def check_target_option(self, spec) -> dict:
        """reset(options={"target": spec}) checked, one clear error (the default: fixation's)."""
        return check_target_spec(spec)

    def episode_metrics(self, infos: Sequence[dict]) -> dict[str, float]:
        """This task's metrics (`Metric.keys()`) for one episode, from its step infos in order."""
        return {}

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

    def visual_observation(self, obs: dict, reset: bool) -> dict:
        """The observation the policy gets (`reset`: the episode's first); the default is `obs`."""
        return obs


class NoTask(Task):
    """`task="none"` (`Dijit/Head-v3`): the policy drives every motor and both cameras' optics."""

    motors = MOTOR_NAMES
    drives_optics = True
    env_kwargs = ALL_ENV_KWARGS  # as before tasks were checked: it reads none, and refuses none


SPEC = TaskSpec(name="none", task=NoTask, env_name="Dijit/Head")
