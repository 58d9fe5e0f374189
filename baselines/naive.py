"""The naive controller: what a saccade would be if DIJIT were a precise robot.

It assumes what the paper's Table II calls a precise robot: each camera rotates about its optical
centre on an ideal pan-tilt gimbal whose axes are aligned with the camera's, a motor value is the
camera angle in degrees, and the intrinsics are the nominal pinhole ones (principal point at the
image centre). From the home position and along one axis this is delta_pan = -atan((u - cx) / fx),
delta_tilt = -atan((v - cy) / fy) (positive pan turns the camera to its left, so a target right of
centre needs negative pan; positive tilt looks up). Off axis and away from home it inverts the
gimbal exactly, so any error it makes is the robot's imprecision, not the controller's algebra.
No calibration is needed; the contrast shows what the homography method buys.
"""

from __future__ import annotations

import numpy as np

from baselines.saccade_policy import SaccadePolicy
from dijit_gym.camera_model import CameraIntrinsics
from dijit_gym.envs.actions import MotorActionMapping
from dijit_gym.head import CAMERAS, PAN_TILT


def gimbal_direction(pan_deg: float, tilt_deg: float, ray_cam: np.ndarray) -> np.ndarray:
    """A camera-frame ray (OpenCV axes) expressed in the head frame of an ideal pan-tilt gimbal."""
    p, t = np.radians(pan_deg), np.radians(tilt_deg)
    # Tilt about the camera's x axis (up positive), then pan about the head's vertical (left positive).
    x, y, z = ray_cam
    y1, z1 = np.cos(t) * y - np.sin(t) * z, np.sin(t) * y + np.cos(t) * z
    return np.array([np.cos(p) * x - np.sin(p) * z1, y1, np.sin(p) * x + np.cos(p) * z1])


def gimbal_angles(direction: np.ndarray) -> tuple[float, float]:
    """Pan and tilt (deg) that point an ideal gimbal's optical axis along a head-frame direction."""
    dx, dy, dz = direction
    return float(np.degrees(np.arctan2(-dx, dz))), float(np.degrees(np.arctan2(-dy, np.hypot(dx, dz))))


def naive_angles(intrinsics: CameraIntrinsics, target_px, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
    """Real-valued pan and tilt that centre the target pixel under the precise-robot assumption
    (principal point at the image centre; a distorting lens is undone about it)."""
    centre = intrinsics.center
    u, v = np.asarray(target_px, dtype=np.float64)
    if intrinsics.is_distorted:
        ray = np.append(intrinsics.centred().normalized((u, v)), 1.0)
    else:
        ray = np.array([(u - centre[0]) / intrinsics.fx, (v - centre[1]) / intrinsics.fy, 1.0])
    return gimbal_angles(gimbal_direction(pan_deg, tilt_deg, ray))


class NaiveSaccadePolicy(SaccadePolicy):
    """SB3-style policy: motor angle = camera angle, rotation about the optical centre."""

    def __init__(
        self,
        action_mapping: MotorActionMapping,
        intrinsics: CameraIntrinsics | dict[str, CameraIntrinsics],
        *,
        corrective_threshold_deg: float = 1.0,
    ):
        super().__init__(action_mapping, intrinsics, corrective_threshold_deg=corrective_threshold_deg)

    @classmethod
    def from_env(cls, env, **kwargs) -> NaiveSaccadePolicy:
        """For a `Dijit/Fixation-v3` env: its action mapping and the head's nominal intrinsics."""
        base = env.unwrapped
        intrinsics = {cam: base.head.intrinsics(cam) for cam in CAMERAS}
        return cls(base.action_mapping, intrinsics, **kwargs)

    def eye_command(self, camera: str, target_px: np.ndarray, motors: np.ndarray) -> tuple[int, int]:
        ip, it = PAN_TILT[camera]
        pan, tilt = naive_angles(self.intrinsics[camera], target_px, float(motors[ip]), float(motors[it]))
        return int(np.rint(pan)), int(np.rint(tilt))
