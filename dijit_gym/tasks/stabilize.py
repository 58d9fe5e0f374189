"""The gaze-stabilisation task, `Dijit/Stabilize-v3` (the vestibulo-ocular reflex's job): the neck
is driven by a perturbation and the policy turns the eyes to hold a still ArUco marker on both
image centres.

At 60 Hz frame control the task commands the neck each tick (`perturbations`: band-limited random
motion and sinusoids in yaw and pitch, inside the neck servos' speeds) and the policy commands the
eyes. It sees the neck commands (the last one sent, in `motors`), both IMUs (current) and the
marker's detections `visual_latency_s` late, by the same mechanism as `Dijit/Pursuit-v3`
(`dijit_gym.tasks.latency`).

## Action space
`Box(-1, 1, (4,), float32)`: left_pan, left_tilt, right_pan, right_tilt, relative to the current
command (`max_delta_deg` = 10 deg per tick as registered; `action_mode="absolute"`: each motor's
range), rounded to whole servo degrees. The neck's three motors are the task's: whatever the
action, they get the perturbation's command.

## Observation space
`DijitEnv`'s for `obs_mode` (features: `target_px`, `target_visible`, `motors`, `imu`), where
`target_px`, `target_visible` and the images (`left`, `right`) are those of
`visual_latency_ticks` ticks ago; `motors` (neck_pan, neck_left, neck_right included: the neck
command just sent) and `imu` are current.

## Rewards
`reward = -(left_error_deg + right_error_deg) / 2 - slip_weight * (left_slip_deg_s + right_slip_deg_s) / 2`
each tick, `slip_weight` being 0.02 deg per deg/s by default (`SLIP_WEIGHT`; estimate: 50 deg/s of
slip costs as much as 1 deg of error). An eye's error is the paper's angle of the target's true image position from
the image centre; its slip is the retinal slip: how fast the target's direction turns in the
camera's frame over the tick. `info["reward_terms"]`: `left_error`, `right_error`, `left_slip`,
`right_slip`, summing to the reward.

## Episodes
Reset homes the head (the only start: option `start` may be "home"), places the marker straight
ahead of the eyes at a depth drawn from `target_depth_m`, and draws the perturbation
(`perturbation` kwarg: "mixed" draws the kind too). The neck is still for the first 0.5 s (the
first fixation; not scored), then moves. The option `{"target": {...}}` fixes any of `kind`
("sinusoid" or "random"), `depth_m`, `frequency_hz`, `yaw_amplitude_deg`, `pitch_amplitude_deg`.
The env never terminates: episodes end by the registered time limit's truncation, 180 ticks
(3 s). Needs simulation access (the simulated head, or `dijit emulator`): on a real head reset
raises RuntimeError. `info` holds, per eye, `{cam}_error_deg`, `{cam}_slip_deg_s` and
`{cam}_target_cam_deg` (the target's (right, down) angles in the camera frame: ground truth),
`time_s`, `scored` and `neck_command`; reset's info the `perturbation` and
`visual_latency_ticks`.

## Metrics (per eye, per episode: `StabilizeTask.episode_metrics`)
| metric | unit | meaning |
|---|---|---|
| `rms_error_deg` | deg | RMS retinal error over the scored ticks (from 0.5 s): the main metric |
| `rms_slip_deg_s` | deg/s | RMS retinal slip over the scored ticks |
| `within_1deg` | share | share of scored ticks with the error within 1 deg |

## Arguments (the task's own; every other one is `DijitEnv`'s)
| kwarg | default | meaning |
|---|---|---|
| `perturbation` | "mixed" | "mixed", "sinusoid" or "random" |
| `frequency_hz` | (0.2, 1.5) | sinusoid frequencies (random motion: the band's top) drawn from, Hz, within (0, 3] |
| `yaw_amplitude_deg` | (3.0, 10.0) | neck pan amplitudes drawn from, servo deg, within [0, 30] |
| `pitch_amplitude_deg` | (1.0, 5.0) | neck side-servo amplitudes drawn from, servo deg, within [0, 15] |
| `visual_latency_s` | 0.05 | how late detections and images arrive, in [0, 0.5] s, rounded to 60 Hz ticks (`Dijit/Pursuit-v3`'s docstring gives the default's source) |
| `slip_weight` | 0.02 | the reward's charge per deg/s of slip, deg (`SLIP_WEIGHT`), in [0, 1]: 0 charges the error alone |

Of `DijitEnv`'s task-level kwargs the task takes `lost_target_error_deg` (the error charged
while the target is outside a camera's image); the others given a value other than their default
are refused. `target_depth_m` sets the depths drawn from, and `control` must be "frame".

## Neck speeds
A perturbation is slowed, where its draw would be faster, to half each neck servo's no-load
speed (estimate: a loaded hobby servo is asked for no more): pan 375 deg/s ("20kg" servo,
DS3218-class figures, 0.16 s/60 deg: estimate), side servos 286 deg/s (Hitec HS-422 datasheet,
0.21 s/60 deg at 4.8 V).

## Version history
- v3: twin version 3 (the pan servos' landing share narrowed: `Dijit/Fixation-v3`'s history); the task unchanged.
- v2: twin version 2 (the servo landing model); the task unchanged.
  Later the `slip_weight` kwarg (its default the reward as before).
- v1: initial release, on twin version 1 (the id carries the twin version, as every `Dijit/*` id).
"""

from __future__ import annotations

import math

import numpy as np

from dijit_gym.camera_model import angle_from_center
from dijit_gym.envs.targets import DEPTH_RANGE_M
from dijit_gym.envs.validation import check_choice, check_range, check_real
from dijit_gym.head import CAMERAS, MOTOR_INDEX, TICK_HZ, Head
from dijit_gym.tasks.base import (
    EnvSettings,
    Metric,
    Task,
    TaskSpec,
    check_target_keys,
    cyclopean_gaze,
    require_simulation,
)
from dijit_gym.tasks.fixation import EYE_MOTORS, NECK_MOTORS
from dijit_gym.tasks.latency import DEFAULT_LATENCY_S, DelayedVision, check_latency
from dijit_gym.tasks.perturbations import KINDS, ONSET_S, Perturbation, PerturbationRanges

EPISODE_TICKS = 180  # 3 s at 60 Hz (the registered time limit)
SCORED_FROM_S = ONSET_S  # scored once the neck moves
SLIP_WEIGHT = 0.02  # estimate: deg of error per deg/s of slip, in the reward
NECK = [MOTOR_INDEX[n] for n in NECK_MOTORS]
LIMITS = {"frequency_hz": (0.0, 3.0), "yaw_amplitude_deg": (0.0, 30.0), "pitch_amplitude_deg": (0.0, 15.0)}
TARGET_KEYS = ("kind", "depth_m", *LIMITS)


class StabilizeTask(Task):
    """See the module docstring; kwargs are `SPEC.kwargs` (the docstring's table)."""

    motors = EYE_MOTORS
    takes_target_option = True
    starts = ("home",)
    env_kwargs = ("lost_target_error_deg",)
    metrics = (
        Metric("rms_error_deg", "deg", "RMS retinal error (the paper's angle from the image centre)"),
        Metric("rms_slip_deg_s", "deg/s", "RMS retinal slip: how fast the target's image moves"),
        Metric("within_1deg", "share", "share of ticks with the retinal error within 1 deg", better="higher"),
    )
    main_metric = "rms_error_deg"
    baseline_policy = "homography-stabilize"

    def __init__(
        self,
        *,
        ranges: PerturbationRanges,
        depth_m,
        visual_latency_s: float,
        lost_target_error_deg: float = 25.0,
        slip_weight: float = SLIP_WEIGHT,
    ):
        self.ranges = ranges
        self.slip_weight = slip_weight
        self.depth_m = depth_m
        self.vision = DelayedVision(visual_latency_s)
        self.latency_ticks = self.vision.ticks
        self.lost_target_error_deg = lost_target_error_deg
        self.perturbation: Perturbation | None = None

    @classmethod
    def from_env(
        cls,
        settings: EnvSettings,
        *,
        perturbation: str,
        frequency_hz,
        yaw_amplitude_deg,
        pitch_amplitude_deg,
        visual_latency_s: float,
        slip_weight: float = SLIP_WEIGHT,
    ) -> StabilizeTask:
        if settings.control != "frame":
            raise ValueError(f"task 'stabilize' runs at 60 Hz: control must be 'frame', got {settings.control!r}")
        check_choice("perturbation", perturbation, ("mixed", *KINDS))
        ranges = PerturbationRanges(
            kind=perturbation,
            frequency_hz=check_range("frequency_hz", frequency_hz, LIMITS["frequency_hz"], positive=True),
            yaw_amplitude_deg=check_range("yaw_amplitude_deg", yaw_amplitude_deg, LIMITS["yaw_amplitude_deg"]),
            pitch_amplitude_deg=check_range("pitch_amplitude_deg", pitch_amplitude_deg, LIMITS["pitch_amplitude_deg"]),
        )
        return cls(
            ranges=ranges,
            depth_m=settings.targets.depth_m,
            visual_latency_s=check_latency(visual_latency_s),
            lost_target_error_deg=settings.lost_target_error_deg,
            slip_weight=check_real("slip_weight", slip_weight, 0.0, 1.0),
        )

    # ---- Task hooks -----------------------------------------------------------------------
    def check_target_option(self, spec) -> dict:
        """reset(options={"target": {...}}): any of `TARGET_KEYS`, each checked."""
        out = check_target_keys("stabilize", spec, TARGET_KEYS)
        if "kind" in out:
            check_choice("target kind", out["kind"], KINDS)
        for key, (lo, hi) in {"depth_m": DEPTH_RANGE_M, **LIMITS}.items():
            if key in out:
                out[key] = check_real(f"target {key}", out[key], lo, hi, lo_open=key == "frequency_hz")
        return out

    def reset(self, head: Head, rng: np.random.Generator, target: dict | None, start: str) -> tuple[str, dict, dict]:
        access = self._access = require_simulation(head, "stabilize", "places the target")
        target = dict(target or {})
        u = float(rng.random())
        depth = target.pop("depth_m", self.depth_m[0] + u * (self.depth_m[1] - self.depth_m[0]))
        self.perturbation = self.ranges.draw(rng, EPISODE_TICKS, TICK_HZ, target)
        (forward, _, _), eyes = cyclopean_gaze(access.head)
        access.place_target(eyes + depth * np.array(forward), facing=eyes)
        self._tick = 0
        self._previous: dict[str, tuple[float, float]] = {}
        pixels = head.locate_target()
        truth = self._truth(head)
        info = {
            "perturbation": self.perturbation.as_dict(),
            "depth_m": float(depth),
            "visual_latency_ticks": self.latency_ticks,
            **truth,
        }
        return "home", pixels, info

    def adjust_command(self, values: np.ndarray, current: np.ndarray, step: int) -> np.ndarray:
        values[NECK] = self.perturbation.command(step + 1)
        return values

    def detect(self, head: Head) -> dict:
        self._tick += 1
        return head.locate_target()

    def score(self, head: Head, pixels: dict, step: int) -> tuple[float, bool, dict]:
        info = self._truth(head)
        terms = {}
        for cam in CAMERAS:
            terms[f"{cam}_error"] = -info[f"{cam}_error_deg"] / 2
            terms[f"{cam}_slip"] = -self.slip_weight * info[f"{cam}_slip_deg_s"] / 2
        info["reward_terms"] = terms
        info["neck_command"] = self.perturbation.command(step + 1).tolist()
        return float(sum(terms.values())), False, info

    def visual_observation(self, obs: dict, reset: bool) -> dict:
        return self.vision.observe(obs, reset)

    def episode_metrics(self, infos) -> dict[str, float]:
        return stabilize_metrics(infos)

    def episode_condition(self, reset_info: dict) -> str:
        return reset_info["perturbation"]["kind"]

    # ---- internals ------------------------------------------------------------------------
    def _truth(self, head: Head) -> dict:
        """This tick's ground truth per eye: the retinal error, the target's angles in the camera
        frame and the slip since the last tick. (Plain floats: this runs every tick.)"""
        t = self._tick / TICK_HZ
        sim, target = self._access.head, self._access.target_position
        tx, ty, tz = target.tolist()
        info = {"time_s": t, "scored": t >= SCORED_FROM_S}
        for cam in CAMERAS:
            pixel = sim.project(cam, target)
            k = head.intrinsics(cam)
            visible = pixel is not None and k.in_image(pixel)
            info[f"{cam}_error_deg"] = angle_from_center(k, pixel).total_deg if visible else self.lost_target_error_deg
            rot, centre = sim.camera_pose(cam)
            (r0, r1, r2), (cx, cy, cz) = rot.tolist(), centre.tolist()
            dx, dy, dz = tx - cx, ty - cy, tz - cz
            x = dx * r0[0] + dy * r1[0] + dz * r2[0]
            y = dx * r0[1] + dy * r1[1] + dz * r2[1]
            z = dx * r0[2] + dy * r1[2] + dz * r2[2]
            angles = (math.degrees(math.atan2(x, z)), math.degrees(math.atan2(y, math.hypot(x, z))))
            before = self._previous.get(cam, angles)
            info[f"{cam}_target_cam_deg"] = angles
            info[f"{cam}_slip_deg_s"] = math.hypot(angles[0] - before[0], angles[1] - before[1]) * TICK_HZ
            self._previous[cam] = angles
        return info


def stabilize_metrics(infos) -> dict[str, float]:
    """Per eye over the scored ticks: RMS slip, RMS error and the share within 1 deg (NaN: none)."""
    scored = np.array([i["scored"] for i in infos], bool)
    out = {}
    for cam in CAMERAS:
        err = np.array([i[f"{cam}_error_deg"] for i in infos], float)[scored]
        slip = np.array([i[f"{cam}_slip_deg_s"] for i in infos], float)[scored]
        out[f"{cam}_rms_slip_deg_s"] = float(np.sqrt(np.mean(slip**2))) if slip.size else math.nan
        out[f"{cam}_rms_error_deg"] = float(np.sqrt(np.mean(err**2))) if err.size else math.nan
        out[f"{cam}_within_1deg"] = float(np.mean(err <= 1.0)) if err.size else math.nan
    return out


SPEC = TaskSpec(
    name="stabilize",
    task=StabilizeTask,
    env_name="Dijit/Stabilize",
    kwargs={
        "perturbation": "mixed",
        "frequency_hz": (0.2, 1.5),
        "yaw_amplitude_deg": (3.0, 10.0),
        "pitch_amplitude_deg": (1.0, 5.0),
        "visual_latency_s": DEFAULT_LATENCY_S,
        "slip_weight": SLIP_WEIGHT,
    },
)
