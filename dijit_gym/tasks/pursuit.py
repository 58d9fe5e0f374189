"""The pursuit task, `Dijit/Pursuit-v3`: keep both eyes on an ArUco marker that moves.

At 60 Hz frame control the marker moves in front of the head (`trajectories`: step-ramps at
5-40 deg/s and sinusoids of 0.2-1 Hz up to +/-15 deg, at 0.6-2 m), and the policy sees its
detections (and, in pixel modes, the images) `visual_latency_s` late.

## Action space
`Box(-1, 1, (4,), float32)`: left_pan, left_tilt, right_pan, right_tilt, relative to the current
command (`max_delta_deg` = 10 deg per tick as registered; `action_mode="absolute"`: each motor's
range), rounded to whole servo degrees, as in `DijitEnv`'s docstring.

## Observation space
`DijitEnv`'s for `obs_mode` (features: `target_px`, `target_visible`, `motors`, `imu`), where
`target_px`, `target_visible` and the images (`left`, `right`) are those of
`visual_latency_ticks` ticks ago; `motors` and `imu` are current.

## Rewards
`reward = -(left_error_deg + right_error_deg) / 2` each tick, an eye's error being the paper's
angle of the target's true image position from the image centre (`info["reward_terms"]`:
`left_error`, `right_error`, summing to the reward).

## Episodes
Reset homes the head (the only start: option `start` may be "home") and draws a trajectory
(`trajectory` kwarg: "mixed" draws the kind too); the option `{"target": {...}}` fixes any of
`kind` ("step_ramp" or "sinusoid"), `direction_deg` (0 = image right, 90 = up), `depth_m`,
`speed_deg_s`, `onset_s`, `frequency_hz`, `amplitude_deg`. The env never terminates: episodes
end by the registered time limit's truncation, 180 ticks (3 s). Needs simulation access (the
simulated head, or `dijit emulator`): on a real head reset raises RuntimeError. `info` holds,
per eye, `{cam}_error_deg` and the ground truth the metrics use (`{cam}_gaze_deg`: the optical
axis, `{cam}_target_deg`: the target from that camera, both (right, up) deg in the frame of the
gaze at reset), `time_s`, `scored`, `steady`; reset's info the `trajectory` and
`visual_latency_ticks`.

## Metrics (per eye, per episode: `PursuitTask.episode_metrics`)
| metric | unit | meaning |
|---|---|---|
| `rms_error_deg` | deg | RMS retinal error over the scored ticks (from 0.5 s) |
| `within_1deg` | share | share of scored ticks with the error within 1 deg |
| `within_2deg` | share | share of scored ticks with the error within 2 deg |
| `gain` | ratio | gaze velocity on target velocity (least squares) over the steady phase, saccade ticks left out |
| `catch_up_saccades` | count | runs of ticks where the gaze turns faster than 100 deg/s and differs from the target's motion by as much |

The steady phase: a ramp from 0.3 s after its start to its end; a sinusoid from 0.5 s on.

## Arguments (the task's own; every other one is `DijitEnv`'s)
| kwarg | default | meaning |
|---|---|---|
| `trajectory` | "mixed" | "mixed", "step_ramp" or "sinusoid" |
| `visual_latency_s` | 0.05 | how late detections and images arrive, in [0, 0.5] s, rounded to 60 Hz ticks; 0.1: the paper's human figure |
| `ramp_speed_deg_s` | (5.0, 40.0) | step-ramp speeds drawn from, deg/s, within (0, 100] |
| `sine_frequency_hz` | (0.2, 1.0) | sinusoid frequencies drawn from, Hz, within (0, 5] |
| `sine_amplitude_deg` | (3.0, 15.0) | sinusoid amplitudes drawn from, deg, within [0, 20] |

Of `DijitEnv`'s task-level kwargs the task takes `lost_target_error_deg` (the error charged
while the target is behind a camera); the others (`neck`, `corrective`, ...) given a value other
than their default are refused. `target_depth_m` sets the depths drawn from, and `control` must
be "frame".

## Visual latency
The default, 0.05 s (3 ticks), is an estimate of what capture and detection take on the real
head: one frame period of its cameras (paper: "3088x2076 at 59 fps", 17 ms) for exposure and
readout, plus about two 60 Hz ticks for the ArUco detection at full resolution and the hop to
the controller (the paper gives no detection time: estimate). `HUMAN_LATENCY_S`, 0.1 s, is the
paper's human figure ("some visual processing is needed, and this takes time (about 100 ms or
so in humans)").

## Version history
- v3: twin version 3 (the pan servos' landing share narrowed: `Dijit/Fixation-v3`'s history); the task unchanged.
- v2: twin version 2 (the servo landing model); the task unchanged.
- v1: initial release, on twin version 1 (the id carries the twin version, as every `Dijit/*` id).
"""

from __future__ import annotations

import math

import numpy as np

from dijit_gym.camera_model import angle_from_center
from dijit_gym.envs.targets import DEPTH_RANGE_M, rotate_towards
from dijit_gym.envs.validation import check_choice, check_range, check_real
from dijit_gym.head import CAMERAS, TICK_HZ, Head
from dijit_gym.tasks.base import (
    EnvSettings,
    Metric,
    Task,
    TaskSpec,
    check_target_keys,
    cyclopean_gaze,
    require_simulation,
)
from dijit_gym.tasks.fixation import EYE_MOTORS
from dijit_gym.tasks.latency import (  # noqa: F401  (HUMAN_LATENCY_S, MAX_LATENCY_S: documented here)
    DEFAULT_LATENCY_S,
    HUMAN_LATENCY_S,
    MAX_LATENCY_S,
    DelayedVision,
    check_latency,
)
from dijit_gym.tasks.trajectories import KINDS, Trajectory, TrajectoryRanges

EPISODE_TICKS = 180  # 3 s at 60 Hz (the registered time limit)
SCORED_FROM_S = 0.5  # estimate: the first half second (the first fixation) is not scored
# Catch-up saccade: a tick in which the gaze turns faster than this and differs from the target's
# angular velocity by more than it (estimate: about 1.7 deg per 60 Hz tick; smooth pursuit of the
# fastest sinusoid, 94 deg/s at its peak, stays below it).
SACCADE_SPEED_DEG_S = 100.0
LIMITS = {
    "ramp_speed_deg_s": (0.0, 100.0),
    "sine_frequency_hz": (0.0, 5.0),
    "sine_amplitude_deg": (0.0, 20.0),
}
TARGET_KEYS = ("kind", "direction_deg", "depth_m", "speed_deg_s", "onset_s", "frequency_hz", "amplitude_deg")


class PursuitTask(Task):
    """See the module docstring; kwargs are `SPEC.kwargs` (the env docstring's table)."""

    motors = EYE_MOTORS
    takes_target_option = True
    starts = ("home",)
    env_kwargs = ("lost_target_error_deg",)
    metrics = (
        Metric("rms_error_deg", "deg", "RMS retinal error (the paper's angle from the image centre)"),
        Metric("within_1deg", "share", "share of ticks with the retinal error within 1 deg", better="higher"),
        Metric("within_2deg", "share", "share of ticks with the retinal error within 2 deg", better="higher"),
        Metric("gain", "ratio", "pursuit gain in the steady phase, saccades left out (1: perfect)", better="higher"),
        Metric("catch_up_saccades", "count", "catch-up saccades in the scored span"),
    )
    main_metric = "rms_error_deg"
    baseline_policy = "homography-pursuit"

    def __init__(self, *, ranges: TrajectoryRanges, visual_latency_s: float, lost_target_error_deg: float = 25.0):
        self.ranges = ranges
        self.visual_latency_s = visual_latency_s
        self.vision = DelayedVision(visual_latency_s)
        self.latency_ticks = self.vision.ticks
        self.lost_target_error_deg = lost_target_error_deg
        self.trajectory: Trajectory | None = None

    @classmethod
    def from_env(
        cls,
        settings: EnvSettings,
        *,
        trajectory: str,
        visual_latency_s: float,
        ramp_speed_deg_s,
        sine_frequency_hz,
        sine_amplitude_deg,
    ) -> PursuitTask:
        if settings.control != "frame":
            raise ValueError(f"task 'pursuit' runs at 60 Hz: control must be 'frame', got {settings.control!r}")
        check_choice("trajectory", trajectory, ("mixed", *KINDS))
        ranges = TrajectoryRanges(
            kind=trajectory,
            speed_deg_s=check_range("ramp_speed_deg_s", ramp_speed_deg_s, LIMITS["ramp_speed_deg_s"], positive=True),
            frequency_hz=check_range(
                "sine_frequency_hz", sine_frequency_hz, LIMITS["sine_frequency_hz"], positive=True
            ),
            amplitude_deg=check_range("sine_amplitude_deg", sine_amplitude_deg, LIMITS["sine_amplitude_deg"]),
            depth_m=settings.targets.depth_m,
        )
        latency = check_latency(visual_latency_s)
        return cls(ranges=ranges, visual_latency_s=latency, lost_target_error_deg=settings.lost_target_error_deg)

    # ---- Task hooks -----------------------------------------------------------------------
    def check_target_option(self, spec) -> dict:
        """reset(options={"target": {...}}): any of `TARGET_KEYS`, each checked."""
        out = check_target_keys("pursuit", spec, TARGET_KEYS)
        if "kind" in out:
            check_choice("target kind", out["kind"], KINDS)
        checks = {
            "direction_deg": (-math.inf, math.inf),
            "depth_m": DEPTH_RANGE_M,
            "speed_deg_s": LIMITS["ramp_speed_deg_s"],
            "onset_s": (0.0, EPISODE_TICKS / TICK_HZ),
            "frequency_hz": LIMITS["sine_frequency_hz"],
            "amplitude_deg": LIMITS["sine_amplitude_deg"],
        }
        for key, (lo, hi) in checks.items():
            if key in out:
                out[key] = check_real(f"target {key}", out[key], lo, hi)
        return out

    def reset(self, head: Head, rng: np.random.Generator, target: dict | None, start: str) -> tuple[str, dict, dict]:
        self._access = require_simulation(head, "pursuit", "moves the target")
        self._basis, self._eyes = cyclopean_gaze(self._access.head)
        self.trajectory = self.ranges.draw(rng, EPISODE_TICKS / TICK_HZ, target)
        self._tick = 0
        self._move_target()
        pixels = head.locate_target()
        info = {
            "trajectory": self.trajectory.as_dict(),
            "visual_latency_ticks": self.latency_ticks,
            **self._truth(head),
        }
        return "home", pixels, info

    def detect(self, head: Head) -> dict:
        self._tick += 1
        self._move_target()
        return head.locate_target()

    def score(self, head: Head, pixels: dict, step: int) -> tuple[float, bool, dict]:
        info = self._truth(head)
        info["reward_terms"] = {f"{cam}_error": -info[f"{cam}_error_deg"] / 2 for cam in CAMERAS}
        return float(sum(info["reward_terms"].values())), False, info

    def visual_observation(self, obs: dict, reset: bool) -> dict:
        return self.vision.observe(obs, reset)

    def episode_metrics(self, infos) -> dict[str, float]:
        return pursuit_metrics(infos)

    def episode_condition(self, reset_info: dict) -> str:
        return reset_info["trajectory"]["kind"]

    # ---- internals ------------------------------------------------------------------------
    def _move_target(self) -> None:
        offset = self.trajectory.offset_deg(self._tick / TICK_HZ)
        direction = self.trajectory.direction_deg + (180.0 if offset < 0 else 0.0)
        ray = np.array(rotate_towards(self._basis, abs(offset), direction))
        self._access.place_target(self._eyes + self.trajectory.depth_m * ray, facing=self._eyes)

    def _truth(self, head: Head) -> dict:
        """This tick's ground truth: per eye the retinal error, gaze and target direction.
        (Plain floats: this runs every tick.)"""
        t = self._tick / TICK_HZ
        sim, target = self._access.head, self._access.target_position
        tx, ty, tz = target.tolist()
        info = {"time_s": t, "scored": t >= SCORED_FROM_S, "steady": self.trajectory.steady(t)}
        for cam in CAMERAS:
            pixel = sim.project(cam, target)
            err = (
                self.lost_target_error_deg
                if pixel is None
                else angle_from_center(head.intrinsics(cam), pixel).total_deg
            )
            rot, centre = sim.camera_pose(cam)
            (_, _, ax), (_, _, ay), (_, _, az) = rot.tolist()
            cx, cy, cz = centre.tolist()
            info[f"{cam}_error_deg"] = err
            info[f"{cam}_gaze_deg"] = self._angles(ax, ay, az)
            info[f"{cam}_target_deg"] = self._angles(tx - cx, ty - cy, tz - cz)
        return info

    def _angles(self, dx: float, dy: float, dz: float) -> tuple[float, float]:
        """(right, up) angles in deg of a world direction in the frame of the gaze at reset."""
        (fx, fy, fz), (rx, ry, rz), (ux, uy, uz) = self._basis
        f, r, u = dx * fx + dy * fy + dz * fz, dx * rx + dy * ry + dz * rz, dx * ux + dy * uy + dz * uz
        return math.degrees(math.atan2(r, f)), math.degrees(math.atan2(u, math.hypot(r, f)))


def pursuit_metrics(infos) -> dict[str, float]:
    """Per eye: RMS retinal error, shares within 1 and 2 deg (scored ticks), steady-phase gain
    (least squares of gaze on target velocity over steady ticks without saccades; NaN when there
    are none) and catch-up saccades (runs of saccade ticks in the scored span)."""
    scored = np.array([i["scored"] for i in infos], bool)
    steady = np.array([i["steady"] for i in infos], bool)
    out = {}
    for cam in CAMERAS:
        err = np.array([i[f"{cam}_error_deg"] for i in infos], float)[scored]
        gaze = np.array([i[f"{cam}_gaze_deg"] for i in infos], float)
        target = np.array([i[f"{cam}_target_deg"] for i in infos], float)
        gaze_v, target_v = np.diff(gaze, axis=0) * TICK_HZ, np.diff(target, axis=0) * TICK_HZ
        speed = np.linalg.norm(gaze_v, axis=1)
        saccade = (speed > SACCADE_SPEED_DEG_S) & (np.linalg.norm(gaze_v - target_v, axis=1) > SACCADE_SPEED_DEG_S)
        in_span = scored[1:]
        onsets = saccade & in_span & ~np.concatenate([[False], saccade[:-1]])
        use = steady[1:] & steady[:-1] & ~saccade
        denominator = float(np.sum(target_v[use] ** 2))
        gain = float(np.sum(gaze_v[use] * target_v[use]) / denominator) if denominator > 1e-9 else math.nan
        out[f"{cam}_rms_error_deg"] = float(np.sqrt(np.mean(err**2))) if err.size else math.nan
        out[f"{cam}_within_1deg"] = float(np.mean(err <= 1.0)) if err.size else math.nan
        out[f"{cam}_within_2deg"] = float(np.mean(err <= 2.0)) if err.size else math.nan
        out[f"{cam}_gain"] = gain
        out[f"{cam}_catch_up_saccades"] = float(np.sum(onsets))
    return out


SPEC = TaskSpec(
    name="pursuit",
    task=PursuitTask,
    env_name="Dijit/Pursuit",
    kwargs={
        "trajectory": "mixed",
        "visual_latency_s": DEFAULT_LATENCY_S,
        "ramp_speed_deg_s": (5.0, 40.0),
        "sine_frequency_hz": (0.2, 1.0),
        "sine_amplitude_deg": (3.0, 15.0),
    },
)
