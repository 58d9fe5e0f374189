"""`DijitEnv`: DIJIT's motors and cameras as a Gymnasium environment, simulated or real.

## Tasks
| id | task | control | actions | reward |
|---|---|---|---|---|
| `Dijit/Fixation-v3` | binocular saccade to an ArUco marker | `saccade` | eye pan/tilt | minus the paper's error, deg |
| `Dijit/FixationFrames-v3` | the same, frame by frame | `frame` (60 Hz) | eye pan/tilt | minus the error each tick |
| `Dijit/Pursuit-v3` | keep both eyes on a moving marker, detections late (`dijit_gym.tasks.pursuit`) | `frame` (60 Hz) | eye pan/tilt | minus the retinal error each tick |
| `Dijit/Stabilize-v3` | hold a still marker while the task swings the neck (`dijit_gym.tasks.stabilize`) | `frame` (60 Hz) | eye pan/tilt | minus the retinal error and weighted slip each tick |
| `Dijit/Search-v3` | find a marker out of both views and fixate it (`dijit_gym.tasks.search`) | `saccade` | eye pan/tilt + neck | minus the error each saccade |
| `Dijit/Head-v3` | none: a base for your own tasks | `frame` | all 9 motors + optics | 0 |

The env composes a head (`backend`), a task (`dijit_gym.tasks`: target placement, detections,
reward, termination, info, metrics), an observation mode and an action mapping; `task="none"` is
the task that does nothing (`dijit_gym.tasks.base.NoTask`). Tasks register by name (the
`dijit_gym.tasks` entry points); a task's own kwargs pass through (`gym.make(id, name=value)`,
documented in the task's module), and a task-level kwarg below that a task does not read
(`neck`, `corrective`, `corrective_threshold_deg`, `lost_target_error_deg`, `target_wait_s`,
`start_home_prob`), given a value other than its default, is refused (ValueError) naming it.

## Action space (fixation)
`Box(-1, 1, (n,), float32)` over `motors` (default: left_pan, left_tilt, right_pan, right_tilt;
`neck=True` adds neck_pan, neck_left, neck_right). `action_mode="relative"`: -1..1 is
+/- `max_delta_deg` around the current command; `"absolute"`: each motor's whole range. Values
are rounded to whole servo degrees. Values outside [-1, 1] are clipped (`info["action_clipped"]`);
NaN, infinite, non-real (complex, boolean, text) or wrongly shaped actions raise ValueError and
never reach the motors. `Dijit/Head-v3` takes a Dict:
`motors` Box(-1, 1, (9,)) (absolute) and `optics` Box(-1, 1, (2, 6)) (focus, exposure, gain and
R, G, B white balance per camera, log-scaled over their ranges, gain linear; -1 and +1 give the
ends of `OpticalSettings`' ranges).

## Observation space (`obs_mode`)
| key | modes | shape | meaning |
|---|---|---|---|
| `target_px` | features, both | (2, 2) float32 | target marker centre (u, v) per camera [left, right], full-resolution pixels, as a detector reports it; the image centre when not seen |
| `target_visible` | features, both | (2,) float32 | 1 where the target was detected |
| `motors` | all | (9,) float32 | current motor command (servo degrees) |
| `imu` | features, both | (2, 3) float32 | BNO085 roll, pitch, yaw of each camera frame (deg) |
| `left`, `right` | pixels, both | (h, w, 3) uint8 | camera images at `obs_image_size` |
Simulation ground truth is only in `info["ground_truth"]`.

## Rewards
`reward = -(left_error_deg + right_error_deg) / 2`, where an eye's error is the angle between the
back-projected rays of the landing point and of the image centre (paper, "Experimental Results").
`info["reward_terms"]` holds both halves (they sum to the reward). A target lost from view costs
the angle to its true position in simulation, `lost_target_error_deg` on the real head.

## Episodes
Reset places the target (paper's amplitude bins 58/27/15 %, for the mean of the two eyes'
amplitudes; depths `target_depth_m`) and starts from home with probability `start_home_prob`
(paper: 91 of 175), else where the last saccade ended (or from home when the gaze has wandered
where no target fits). Saccade control: step 1 is the primary saccade, step 2 the corrective one; `corrective`
= "if_needed" (default) ends after step 1 when both errors are <= `corrective_threshold_deg`, and
in step 2 holds an eye whose primary error was already below it; "always": two steps; "never":
one. Frame control (`Dijit/FixationFrames-v3`, `Dijit/Head-v3`): the env never terminates; episodes
end by the registered time limit's truncation (60 ticks, 1 s; Head-v3 600 ticks). After
`terminated=True` step() raises ResetNeededError until reset(). On a head without simulation
access (`dijit_gym.head.SimulationAccess`: the real head) reset waits up to `target_wait_s` for the
experimenter's marker. Reset options:
`{"start": "home"|"previous", "target": {...}}`, where the target (fixation in simulation only) is
any of `amplitude_deg` in [0, 30], `direction_deg` (finite; 0 = image right, 90 = up) and `depth_m`
in [0.2, 10] m, and `amplitude_bin_deg` (low, high): reset raises `TargetOutsideBin` (a ValueError)
before capturing when either eye's true amplitude is outside it (the protocol's bins); or
`{"position": (x, y, z)}` alone (world metres); unknown keys are refused.

## Errors
Bad arguments, reset options and actions raise ValueError or TypeError (some values of the
wrong kind), one line naming what is allowed, before any work. step() before reset(), after a failed reset() or
after termination raises `ResetNeededError`; step(), reset() and render() after close() raise
`EnvClosedError` (both RuntimeError; closing twice is fine). An env cannot be copied or pickled
(`copy.deepcopy`, `pickle` raise TypeError): it holds a live simulation or serial link; make
another with the same kwargs, and give vector envs factories (`gym.make_vec`, `SubprocVecEnv`).

## Arguments
| kwarg | default | meaning |
|---|---|---|
| `task` | "fixation" | a registered task: "fixation", "pursuit", "stabilize", "search" or "none" |
| `control` | "saccade" | "saccade" (a step is a settled saccade) or "frame" (a 60 Hz tick) |
| `obs_mode` | "features" | "features", "pixels" or "both" |
| `action_mode` | "relative" | "relative" or "absolute" |
| `max_delta_deg` | 30.0 | relative action scale (per saccade or per tick), in (0, 270] deg |
| `neck` | False | fixation also drives the neck motors (a bool) |
| `corrective` | "if_needed" | "if_needed", "always" or "never" |
| `corrective_threshold_deg` | 1.0 | paper: corrective saccade only above 1 deg; finite, >= 0 |
| `build` | 0 | "nominal" (ideal head), a build seed (one realistic unit), a build file (`dijit identify`) or a `BuildParams` |
| `build_seed` | None | alias of `build` for an integer seed |
| `image_size` | (640, 432) | camera resolution (the sensor's 3088x2076 aspect); 16x16 .. 1280x960 simulated, up to 3088x2076 on hardware |
| `obs_image_size` | (84, 84) | resolution of pixel observations (same field of view); 16x16 .. 1280x960 |
| `target_depth_m` | (0.6, 2.0) | target distance range (near, far), within 0.2..10 m |
| `start_home_prob` | 91/175 | share of episodes starting from home, in [0, 1] |
| `lost_target_error_deg` | 25.0 | error charged for a lost target on the real head; finite, > 0 |
| `target_wait_s` | 30.0 | real head: how long reset waits for the marker to be seen; finite, > 0 |
| `settle_max_ticks` | 90 | longest wait for a saccade to settle; an integer >= 2 |
| `backend` | "mujoco" | "mujoco" or "hardware" (the `dijit_gym.backends` entry points) |
| `port` | None | serial port of the real head (backend="hardware") |
| `hardware_kwargs` | None | a dict passed to `hw_bridge.open_hardware_head` (backend="hardware") |
| `head_kwargs` | None | a dict passed to `SimHead` (noise, detector, delays) |
| `optics` | None | OpticalSettings for both cameras, or {camera: OpticalSettings} |
| `render_mode` | None | "rgb_array": both eyes side by side |

## Version history
The `-vN` of every id is the twin version (`dijit_gym.TWIN_VERSION`).
- v3: the share of a move by which a pan servo lands short is drawn from 7-9 % (was 5-9 %): the
  homography controller's error now grows with amplitude as on the real head in both eyes (the
  > 12 deg bin's mean 1.3-1.6x the < 6 deg bin's, was 1.21 in the left eye) and its tail is as
  heavy (std/mean 0.59-0.60, was 0.56 in the right eye), over builds 0-2 and 100-102: every
  shape target of the README's table on the mean over those builds. Every seeded build's id
  changes (its other draws stay version 2's); the nominal build is unchanged. v2 files are
  refused: recalibrate, retrain.
- v2: the servos' landing error closer to the real head's shape. The share of a move by which a
  pan servo lands short now depends on where it stops (friction that changes along the travel: a
  factor of mean 1 per unit, at most 3, drawn at knots 4 deg apart), tilt lands short by at most
  2 % of the move (was 1-5 %), and the pan potentiometer's track error is 0.1-0.2 deg (was
  0.18-0.32). The homography controller's error becomes pan-dominated and heavier-tailed (its
  share below 1 deg and std/mean move into or next to the paper's bands: README, the shape
  table) while saccades repeated to one target still land alike. Every seeded build's id
  changes; the nominal build is unchanged. v1 files are refused: recalibrate, retrain.
- v1 (twin fidelity v2): each seeded build also draws lens distortion (radial and tangential,
  rendered into the images) and servo load effects (tilt preload, amplitude-proportional landing
  error, potentiometer track error, static friction), with less per-move servo scatter and pan
  play; targets are placed with the whole marker plate in both views (not only its centre); the
  protocol detects the marker with OpenCV ArUco by default. The homography
  controller's error now grows with amplitude and corrective saccades help about as much as on
  the real head. Every seeded build's id changes (its geometry is the v0 draw's); the nominal
  build is unchanged. v0 files (calibrations, agents, reports) are refused: recalibrate, retrain.
- v0: initial release.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dijit_gym.envs import observations as obs_lib
from dijit_gym.envs.actions import ACTION_MODES, MotorActionMapping, check_max_delta_deg
from dijit_gym.envs.backends import backend_names, get_backend
from dijit_gym.envs.targets import PAPER_START_HOME_PROB, TargetDistribution
from dijit_gym.envs.validation import (
    check_bool,
    check_box_action,
    check_choice,
    check_depth_range,
    check_int,
    check_optional_dict,
    check_real,
    check_reset_options,
)
from dijit_gym.head import (
    CAMERAS,
    MOTOR_INDEX,
    Head,
    OpticalSettings,
    as_optics_mapping,
    check_image_size,
    simulation_access,
)
from dijit_gym.tasks import Task, TaskSpec, get_task, task_names
from dijit_gym.tasks.base import ALL_ENV_KWARGS, EnvSettings

CONTROLS = ("saccade", "frame")
CORRECTIVE = ("if_needed", "always", "never")


class EnvClosedError(RuntimeError):
    """step(), reset() or render() on a DijitEnv after close()."""


class ResetNeededError(RuntimeError):
    """step() before the first reset(), after a failed one, or after the episode terminated."""


class DijitEnv(gym.Env):
    """Head + task (`dijit_gym.tasks`) + observation mode + action mapping; see the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 60}

    def __init__(
        self,
        task: str = "fixation",
        control: str = "saccade",
        obs_mode: str = "features",
        action_mode: str = "relative",
        max_delta_deg: float = 30.0,
        neck: bool = False,
        corrective: str = "if_needed",
        corrective_threshold_deg: float = 1.0,
        build: str | int | None = 0,
        build_seed: int | None = None,
        image_size: tuple[int, int] = (640, 432),
        obs_image_size: tuple[int, int] = (84, 84),
        target_depth_m: tuple[float, float] = (0.6, 2.0),
        start_home_prob: float = PAPER_START_HOME_PROB,
        lost_target_error_deg: float = 25.0,
        settle_max_ticks: int = 90,
        target_wait_s: float = 30.0,
        backend: str = "mujoco",
        port: str | None = None,
        hardware_kwargs: dict | None = None,
        head_kwargs: dict | None = None,
        optics: OpticalSettings | dict | None = None,
        render_mode: str | None = None,
        **task_kwargs,
    ):
        # Every argument is checked before the head is built (that takes a while); the build itself
        # is checked by the backend as it builds the head.
        check_choice("task", task, task_names())
        spec = get_task(task)
        given = {
            "neck": neck,
            "corrective": corrective,
            "corrective_threshold_deg": corrective_threshold_deg,
            "lost_target_error_deg": lost_target_error_deg,
            "target_wait_s": target_wait_s,
            "start_home_prob": start_home_prob,
        }
        _check_task_kwargs(spec, task_kwargs, given)
        check_choice("control", control, CONTROLS)
        check_choice("obs_mode", obs_mode, obs_lib.OBS_MODES)
        check_choice("action_mode", action_mode, ACTION_MODES)
        check_choice("corrective", corrective, CORRECTIVE)
        check_choice("backend", backend, backend_names())
        backend_impl = get_backend(backend)
        if render_mode is not None:
            check_choice("render_mode", render_mode, tuple(self.metadata["render_modes"]))
        max_delta_deg = check_max_delta_deg(max_delta_deg)
        neck = check_bool("neck", neck)
        self.corrective_threshold_deg = check_real("corrective_threshold_deg", corrective_threshold_deg, 0.0)
        self.lost_target_error_deg = check_real("lost_target_error_deg", lost_target_error_deg, 0.0, lo_open=True)
        self.start_home_prob = check_real("start_home_prob", start_home_prob, 0.0, 1.0)
        self.settle_max_ticks = check_int("settle_max_ticks", settle_max_ticks, 2)
        self.target_wait_s = check_real("target_wait_s", target_wait_s, 0.0, lo_open=True)
        image_size = check_image_size(image_size, "image_size", backend_impl.max_image_size)
        self.obs_image_size = check_image_size(obs_image_size, "obs_image_size")
        self.targets = TargetDistribution(depth_m=check_depth_range(target_depth_m))
        hardware_kwargs = check_optional_dict("hardware_kwargs", hardware_kwargs)
        head_kwargs = check_optional_dict("head_kwargs", head_kwargs)
        optics = {} if optics is None else as_optics_mapping(optics)
        if build_seed is not None:
            if build not in (0, None):
                raise ValueError("give either build or build_seed, not both")
            build = build_seed
        self.task, self.control, self.obs_mode, self.corrective = task, control, obs_mode, corrective
        settings = EnvSettings(
            control=control,
            neck=neck,
            corrective=corrective,
            corrective_threshold_deg=self.corrective_threshold_deg,
            lost_target_error_deg=self.lost_target_error_deg,
            targets=self.targets,
            target_wait_s=self.target_wait_s,
        )
        self.task_model: Task = _make_task(spec, settings, task_kwargs)
        self.render_mode = render_mode
        self._closed = False
        self._started = False  # the first reset() reseeds the head's noise
        self._needs_reset = "call reset() before step()"
        self.head: Head = _open_head(backend_impl, build, image_size, port, hardware_kwargs, head_kwargs)
        self.backend = backend
        for cam, settings in optics.items():
            self.head.set_optics(cam, settings)

        motors = tuple(MOTOR_INDEX[n] for n in self.task_model.motors)
        if self.task_model.drives_optics:  # every motor, absolute, and both cameras' optics
            self.action_mapping = MotorActionMapping(motors, "absolute", max_delta_deg)
            self.action_space = spaces.Dict(
                {
                    "motors": spaces.Box(-1.0, 1.0, (len(motors),), np.float32),
                    "optics": spaces.Box(-1.0, 1.0, (2, 6), np.float32),
                }
            )
        else:
            self.action_mapping = MotorActionMapping(motors, action_mode, max_delta_deg)
            self.action_space = spaces.Box(-1.0, 1.0, (len(motors),), np.float32)
        self.observation_space = obs_lib.observation_space(obs_mode, self.head.image_size, self.obs_image_size)
        extras = self.task_model.observation_extras_space()
        if extras:
            self.observation_space = spaces.Dict({**self.observation_space.spaces, **extras})
        self._episode_step = 0

    # ---- Gymnasium API --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._check_open()
        options = check_reset_options(options, self.task_model.check_target_option)
        if options.get("target") is not None and simulation_access(self.head) is None:
            raise ValueError("reset option 'target' needs the simulation; on the real head the experimenter places it")
        if options.get("target") is not None and not self.task_model.takes_target_option:
            raise ValueError(f"reset option 'target' is not for task={self.task!r}")
        starts = self.task_model.starts
        if options.get("start") is not None and options["start"] not in starts:
            raise ValueError(
                f"reset option 'start' for task={self.task!r} must be one of {starts}, got {options['start']!r}"
            )
        super().reset(seed=seed)
        self._needs_reset = "the last reset() failed; call reset() again before step()"
        fresh = seed is not None or not self._started
        if fresh and hasattr(self.head, "reset"):
            self.head.reset(seed=int(self.np_random.integers(2**31)))
        self._started = True
        start = options.get("start")
        if start is None and starts == ("home",):
            start = "home"
        if start is None:
            start = "home" if fresh or self.np_random.random() < self.start_home_prob else "previous"
        if start == "home":
            self.head.home()
        self._episode_step = 0
        start, pixels, task_info = self.task_model.reset(self.head, self.np_random, options.get("target"), start)
        obs = self._observe(pixels, reset=True)
        info = {"start": start, **task_info}
        self._needs_reset = None
        return obs, info

    def step(self, action):
        self._check_open()
        if self._needs_reset:
            raise ResetNeededError(self._needs_reset)
        current = self.head.state.motor_command
        if self.task_model.drives_optics:
            values, optics, clipped = self._free_head_action(action, current)
            for cam, row in zip(CAMERAS, optics):
                self.head.set_optics(cam, obs_lib.optics_from_action(row))
        else:
            action, clipped = check_box_action(action, self.action_space)
            values = self.action_mapping.to_motor_values(action, current)
        step = self._episode_step
        values = self.task_model.adjust_command(values, current, step)
        if self.control == "saccade":
            self.head.move(values, max_ticks=self.settle_max_ticks)
        else:
            self.head.send_motor_command(values)
            self.head.tick()
        self._episode_step += 1
        pixels = self.task_model.detect(self.head)
        reward, terminated, task_info = self.task_model.score(self.head, pixels, step)
        info = {"action_clipped": clipped, "motor_values": values.copy(), **task_info}
        if terminated:
            self._needs_reset = "the episode has ended (terminated=True); call reset() before step()"
        info["ground_truth"] = self._ground_truth()
        return self._observe(pixels), reward, terminated, False, info

    def render(self):
        self._check_open()
        if self.render_mode != "rgb_array":
            return None
        return obs_lib.side_by_side(self.head.capture())

    def close(self):
        """Release the head (the real head relaxes its servos). Closing twice is harmless."""
        self._closed = True
        if getattr(self, "head", None) is not None:
            self.head.close()
            self.head = None

    def __getstate__(self):
        raise TypeError(
            "a DijitEnv cannot be copied or pickled: it holds a live MuJoCo simulation (or a serial link "
            "to the head). Make another with gym.make(id, **kwargs); for vector envs pass env factories "
            "(gym.make_vec, SubprocVecEnv)"
        )

    # ---- policy helpers -------------------------------------------------------------------
    def motor_values_to_action(self, values) -> np.ndarray:
        """The action that commands `values` (9 motors) from the current state."""
        self._check_open()
        return self.action_mapping.to_action(values, self.head.state.motor_command)

    # ---- internals ------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise EnvClosedError("this DijitEnv was closed; make a new one to go on")

    def _observe(self, pixels: dict, reset: bool = False) -> dict:
        images = None
        if self.obs_mode in ("pixels", "both"):
            if hasattr(self.head, "capture_resized"):
                images = self.head.capture_resized(self.obs_image_size)
            else:
                images = obs_lib.resize_images(self.head.capture(), self.obs_image_size)
        obs = obs_lib.build(self.obs_mode, self.head, pixels, images)
        obs.update(self.task_model.observation_extras(self.head))
        return self.task_model.visual_observation(obs, reset)

    def _ground_truth(self) -> dict:
        access = simulation_access(self.head)
        if access is None:
            return {}
        return access.head.ground_truth(cameras=False)

    def _free_head_action(self, action, current):
        """A Dict action of every motor and both cameras' optics: (motor values, optics rows, clipped)."""
        if not isinstance(action, Mapping) or set(action) != {"motors", "optics"}:
            raise ValueError("Dijit/Head-v3 actions are a dict with keys 'motors' (9,) and 'optics' (2, 6)")
        motors, clipped_m = check_box_action(action["motors"], self.action_space["motors"])
        optics, clipped_o = check_box_action(action["optics"], self.action_space["optics"])
        return self.action_mapping.to_motor_values(motors, current), optics, clipped_m or clipped_o


def _make_task(spec: TaskSpec, settings: EnvSettings, task_kwargs: dict) -> Task:
    return spec.task.from_env(settings, **{**spec.kwargs, **task_kwargs})


def _check_task_kwargs(spec: TaskSpec, task_kwargs: dict, env_values: dict) -> None:
    """TypeError for a kwarg neither DijitEnv nor the task takes; ValueError for a task-level
    DijitEnv kwarg the task does not read, given a value other than its default."""
    unknown = sorted(set(task_kwargs) - set(spec.kwargs))
    if unknown:
        own = f"its own: {', '.join(spec.kwargs)}" if spec.kwargs else "none of its own"
        raise TypeError(f"DijitEnv got unexpected keyword arguments {unknown}; task {spec.name!r} takes {own}")
    for name in ALL_ENV_KWARGS:
        if name not in spec.task.env_kwargs and env_values[name] != _DEFAULTS[name]:
            raise ValueError(
                f"{name} is not a kwarg of task {spec.name!r} (it takes {', '.join(spec.task.env_kwargs) or 'none of them'})"
            )


def _open_head(backend_impl, build, image_size, port, hardware_kwargs, head_kwargs) -> Head:
    return backend_impl.open(
        build=build, image_size=image_size, port=port, hardware_kwargs=hardware_kwargs, head_kwargs=head_kwargs
    )


_DEFAULTS = {name: p.default for name, p in inspect.signature(DijitEnv.__init__).parameters.items()}
