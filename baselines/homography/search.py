"""`homography-search`: a scripted scan of the neck, then homography saccades (`Dijit/Search-v3`).

Per saccade, from the observation alone:
- neither eye sees the marker: the eyes go home and the neck steps along `SCAN_PAN_DEG` (out to
  one side, then the other), a scan point at a time (the env's relative actions move it at most
  `max_delta_deg` per saccade);
- one eye sees it: the neck turns towards it by the detection's angle off the image centre
  (nominal intrinsics, the neck's nominal kinematics), so the other eye's view takes it in too;
  when it is already within `NEAR_DEG` the seeing eye saccades to it through the calibrated map
  and the other eye takes the same motor values;
- both see it: both saccade to it through the calibrated map (the paper's controller), again
  each step (corrective saccades) until the env ends the episode.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.homography.calibration_file import Calibration
from baselines.homography.mapping import SaccadeMapping
from baselines.homography.stabilize import NECK_LEFT, NECK_PAN, NECK_RIGHT, PITCH_PER_SIDE_DEG, YAW_PER_PAN_DEG
from dijit_gym.camera_model import CameraIntrinsics
from dijit_gym.envs.actions import MotorActionMapping
from dijit_gym.head import CAMERAS, MOTOR_HI, MOTOR_HOME, MOTOR_LO, PAN_TILT

# Estimates: 30 deg apart, inside the cameras' ~40 deg horizontal view, out to the search range.
SCAN_PAN_DEG = (30, 60, 90, 120, -30, -60, -90, -120)
NEAR_DEG = 5.0  # estimate: within this of the image centre an eye saccade reaches the marker


class HomographySearchPolicy:
    """stable-baselines3's `predict()` for `Dijit/Search-v3`; see the module docstring."""

    def __init__(self, calibration: Calibration, action_mapping: MotorActionMapping, image_size: tuple[int, int]):
        self.calibration = calibration
        self.mapping = SaccadeMapping(calibration)
        self.action_mapping = action_mapping
        self.intrinsics = CameraIntrinsics.from_sensor(*image_size)
        self._scan: dict[int, int] = {}

    @classmethod
    def from_env(cls, env, *, calibration: Calibration | None = None, path=None, progress: bool = False):
        """For a `Dijit/Search-v3` env: its head's stored calibration (calibrating it if none)."""
        from baselines.homography.policy import load_or_calibrate
        from dijit_gym.sim import twin_version_of

        base = env.unwrapped
        if base.task != "search":
            raise ValueError(f"homography-search drives task 'search' (Dijit/Search-v3), not task {base.task!r}")
        calibration = calibration or load_or_calibrate(base.head, path=path, progress=progress)
        calibration.check_matches(base.head.build_id, tuple(base.head.image_size), twin_version_of(base.head))
        return cls(calibration, base.action_mapping, tuple(base.head.image_size))

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """One observation or a batch; `state` is unused (None back)."""
        target_px = np.asarray(observation["target_px"], dtype=np.float64)
        batched = target_px.ndim == 3
        n = len(target_px) if batched else 1
        target_px = target_px.reshape(n, 2, 2)
        visible = np.asarray(observation["target_visible"], dtype=np.float64).reshape(n, 2) > 0.5
        motors = np.asarray(observation["motors"], dtype=np.float64).reshape(n, -1)
        starts = np.ones(n, bool) if episode_start is None else np.asarray(episode_start, dtype=bool).reshape(n)
        actions = []
        for b in range(n):
            if starts[b]:
                self._scan[b] = 0
            current = np.rint(motors[b]).astype(np.int64)
            command = self.motor_command(b, target_px[b], visible[b], current)
            actions.append(self.action_mapping.to_action(command, current))
        action = np.stack(actions)
        return (action if batched else action[0]), None

    def motor_command(self, env_index: int, target_px, visible, current: np.ndarray) -> np.ndarray:
        out = current.copy()
        seen = [cam for e, cam in enumerate(CAMERAS) if visible[e]]
        if len(seen) == 2:
            out, _ = self.mapping.command({cam: target_px[e] for e, cam in enumerate(CAMERAS)}, current)
        elif seen:
            cam = seen[0]
            e = CAMERAS.index(cam)
            k = self.intrinsics
            right = math.degrees(math.atan((target_px[e][0] - k.cx) / k.fx))
            down = math.degrees(math.atan((target_px[e][1] - k.cy) / k.fy))
            if math.hypot(right, down) > NEAR_DEG:
                out[NECK_PAN] = current[NECK_PAN] + round(-right / YAW_PER_PAN_DEG)
                side = round(down / PITCH_PER_SIDE_DEG)
                out[NECK_LEFT], out[NECK_RIGHT] = current[NECK_LEFT] + side, current[NECK_RIGHT] + side
            else:
                out, _ = self.mapping.command({cam: target_px[e]}, current)
                (ip, it), (op, ot) = PAN_TILT[cam], PAN_TILT[CAMERAS[1 - e]]
                out[op], out[ot] = out[ip], out[it]
        else:
            for cam in CAMERAS:
                out[list(PAN_TILT[cam])] = MOTOR_HOME[list(PAN_TILT[cam])]
            index = self._scan.get(env_index, 0)
            if index < len(SCAN_PAN_DEG) and current[NECK_PAN] == SCAN_PAN_DEG[index]:
                index += 1  # reached: on to the next scan point
            self._scan[env_index] = index
            out[NECK_PAN] = SCAN_PAN_DEG[min(index, len(SCAN_PAN_DEG) - 1)]
            out[NECK_LEFT], out[NECK_RIGHT] = MOTOR_HOME[NECK_LEFT], MOTOR_HOME[NECK_RIGHT]
        return np.clip(out, MOTOR_LO, MOTOR_HI)
