"""The search task, `Dijit/Search-v3`: find an ArUco marker that starts outside both views, with the
neck and the eyes, and fixate it with both.

Each step is a saccade of the neck and the eyes together (saccade control: the command is sent
and the head settles). The marker is placed, at reset, where neither camera sees it but where
the neck and the eyes can bring it into view; an episode succeeds (and terminates) when both
eyes are within `SUCCESS_DEG` of it.

## Action space
`Box(-1, 1, (7,), float32)`: left_pan, left_tilt, right_pan, right_tilt, neck_pan, neck_left,
neck_right, relative to the current command (`max_delta_deg` = 30 deg per saccade as
registered; `action_mode="absolute"`: each motor's range), rounded to whole servo degrees.

## Observation space
`DijitEnv`'s for `obs_mode` (features: `target_px`, `target_visible`, `motors`, `imu`): while the
marker is in neither view `target_visible` is 0 and `target_px` the image centre.

## Rewards
`reward = -(left_error_deg + right_error_deg) / 2` each saccade, an eye's error being the angle of
the marker's true direction from its image centre (the paper's error, extended outside the
image; 90 deg where the marker is behind a camera) (`info["reward_terms"]`: `left_error`,
`right_error`, summing to the reward). Ending sooner stops the charge: that is the incentive.

## Episodes
Reset homes the head (the only start) and places the marker at a head-frame yaw within
+/-`SEARCH_YAW_DEG` (120) and elevation within +/-`SEARCH_ELEVATION_DEG` (10) deg, at a depth from
`target_depth_m`, redrawn until neither camera's image holds it (nor the plate's margin around
it). The option `{"target": {...}}` fixes any of `yaw_deg`, `elevation_deg` and `depth_m` (a
fixed direction must be out of view). Terminates when both errors are <= 1 deg; otherwise the
registered time limit truncates after 24 saccades. Needs simulation access (it places the marker):
on a real head reset raises RuntimeError. `info` holds `{cam}_error_deg`, `{cam}_seen`,
`success`, `time_s` (simulated seconds since reset, from the head's clock) and
`neck_travel_deg` (the neck servos' commanded travel so far, summed); reset's info the
`target` it drew.

## Metrics (per episode: `SearchTask.episode_metrics`)
| metric | unit | meaning |
|---|---|---|
| `success` | share | 1 when both eyes came within 1 deg of the marker |
| `time_to_fixate_s` | s | simulated time from reset to success (successful episodes only) |
| `neck_travel_deg` | deg | the neck servos' commanded travel over the episode, summed |

## Arguments
The task has no kwargs of its own and reads none of `DijitEnv`'s task-level kwargs (`neck`,
`corrective`, `lost_target_error_deg`, ...: given a value other than their default, refused).
`target_depth_m` sets the depths drawn from, and `control` must be "saccade".

## Version history
- v3: twin version 3 (the pan servos' landing share narrowed: `Dijit/Fixation-v3`'s history); the task unchanged.
- v2: twin version 2 (the servo landing model); the task unchanged.
- v1: initial release, on twin version 1 (the id carries the twin version, as every `Dijit/*` id).
"""

from __future__ import annotations

import math

import numpy as np

from dijit_gym.camera_model import angle_from_center
from dijit_gym.envs.targets import DEPTH_RANGE_M
from dijit_gym.envs.validation import check_real
from dijit_gym.head import CAMERAS, MOTOR_INDEX, Head
from dijit_gym.tasks.base import (
    EnvSettings,
    Metric,
    Task,
    TaskSpec,
    check_target_keys,
    require_simulation,
)
from dijit_gym.tasks.fixation import EYE_MOTORS, NECK_MOTORS

EPISODE_STEPS = 24  # the registered time limit, saccades
SUCCESS_DEG = 1.0  # the paper's corrective-saccade threshold: "within 1 deg"
# Estimates of what the neck (pan +/-135 deg, paper) and the eyes (+/-40 deg pan) bring into view
# within a one-row scan: yaw up to 120 deg; elevation kept inside the cameras' vertical half view.
SEARCH_YAW_DEG = 120.0
SEARCH_ELEVATION_DEG = 10.0
BEHIND_DEG = 90.0  # the error of a marker behind a camera: at least a right angle off its axis
OUT_OF_VIEW_MARGIN = 0.06  # of the image width: the marker's centre is this far outside (its plate)
NECK = [MOTOR_INDEX[n] for n in NECK_MOTORS]
TARGET_KEYS = ("yaw_deg", "elevation_deg", "depth_m")


class SearchTask(Task):
    """See the module docstring."""

    motors = EYE_MOTORS + NECK_MOTORS
    takes_target_option = True
    starts = ("home",)
    env_kwargs = ()
    metrics = (
        Metric("success", "share", "both eyes within 1 deg of the marker", per_eye=False, better="higher"),
        Metric("time_to_fixate_s", "s", "simulated time from reset to success", per_eye=False),
        Metric("neck_travel_deg", "deg", "the neck servos' commanded travel, summed", per_eye=False),
    )
    main_metric = "success"
    baseline_policy = "homography-search"

    def __init__(self, *, depth_m):
        self.depth_m = depth_m

    @classmethod
    def from_env(cls, settings: EnvSettings) -> SearchTask:
        if settings.control != "saccade":
            raise ValueError(f"task 'search' moves by saccades: control must be 'saccade', got {settings.control!r}")
        return cls(depth_m=settings.targets.depth_m)

    # ---- Task hooks -----------------------------------------------------------------------
    def check_target_option(self, spec) -> dict:
        spec = check_target_keys("search", spec, TARGET_KEYS)
        limits = {
            "yaw_deg": (-SEARCH_YAW_DEG, SEARCH_YAW_DEG),
            "elevation_deg": (-SEARCH_ELEVATION_DEG, SEARCH_ELEVATION_DEG),
            "depth_m": DEPTH_RANGE_M,
        }
        return {key: check_real(f"target {key}", value, *limits[key]) for key, value in spec.items()}

    def reset(self, head: Head, rng: np.random.Generator, target: dict | None, start: str) -> tuple[str, dict, dict]:
        self._access = require_simulation(head, "search", "places the marker out of view")
        fixed = dict(target or {})
        for _ in range(100):
            u = rng.random(3).tolist()
            drawn = {
                "yaw_deg": SEARCH_YAW_DEG * (2 * u[0] - 1),
                "elevation_deg": SEARCH_ELEVATION_DEG * (2 * u[1] - 1),
                "depth_m": self.depth_m[0] + u[2] * (self.depth_m[1] - self.depth_m[0]),
            }
            drawn.update(fixed)
            if self._place(head, drawn):
                break
            if fixed.keys() >= {"yaw_deg", "elevation_deg"}:
                raise ValueError(f"target {fixed} is in view at home; search targets start outside both views")
        else:
            raise RuntimeError("no out-of-view target position found in 100 draws")
        self._tick0 = head.state.tick
        self._last_neck = head.state.motor_command[NECK].copy()
        self.neck_travel = 0.0
        self.target = drawn
        return "home", head.locate_target(), {"target": dict(drawn), "amplitude_deg": {}}

    def detect(self, head: Head) -> dict:
        return head.locate_target()

    def score(self, head: Head, pixels: dict, step: int) -> tuple[float, bool, dict]:
        state = head.state
        neck = state.motor_command[NECK]
        self.neck_travel += float(np.abs(neck - self._last_neck).sum())
        self._last_neck = neck.copy()
        info = {"time_s": (state.tick - self._tick0) / head.tick_hz, "neck_travel_deg": self.neck_travel}
        for cam in CAMERAS:
            info[f"{cam}_error_deg"] = self._error(head, cam)
            info[f"{cam}_seen"] = pixels.get(cam) is not None
        info["success"] = all(info[f"{cam}_error_deg"] <= SUCCESS_DEG for cam in CAMERAS)
        info["reward_terms"] = {f"{cam}_error": -info[f"{cam}_error_deg"] / 2 for cam in CAMERAS}
        return float(sum(info["reward_terms"].values())), info["success"], info

    def episode_metrics(self, infos) -> dict[str, float]:
        return search_metrics(infos)

    # ---- internals ------------------------------------------------------------------------
    def _place(self, head: Head, target: dict) -> bool:
        """Put the marker at `target` (head-frame yaw and elevation from the eyes at home); False
        (and hidden) where a camera sees it."""
        sim = self._access.head
        yaw, el = math.radians(target["yaw_deg"]), math.radians(target["elevation_deg"])
        direction = sim.head_rotation() @ np.array(
            [math.cos(el) * math.cos(yaw), math.cos(el) * math.sin(yaw), math.sin(el)]
        )
        eyes = self._access.eye_midpoint
        position = eyes + target["depth_m"] * direction
        for cam in CAMERAS:
            k = head.intrinsics(cam)
            pixel = sim.project(cam, position)
            if pixel is not None and k.in_image(pixel, margin=-OUT_OF_VIEW_MARGIN * k.width):
                return False
        self._access.place_target(position, facing=eyes)
        return True

    def _error(self, head: Head, cam: str) -> float:
        pixel = self._access.head.project(cam, self._access.target_position)
        return BEHIND_DEG if pixel is None else angle_from_center(head.intrinsics(cam), pixel).total_deg


def search_metrics(infos) -> dict[str, float]:
    """Success (1 or 0), the time it took (NaN when none) and the neck's travel, from step infos."""
    success = bool(infos) and bool(infos[-1]["success"])
    return {
        "success": float(success),
        "time_to_fixate_s": float(infos[-1]["time_s"]) if success else math.nan,
        "neck_travel_deg": float(infos[-1]["neck_travel_deg"]) if infos else 0.0,
    }


SPEC = TaskSpec(name="search", task=SearchTask, env_name="Dijit/Search")
