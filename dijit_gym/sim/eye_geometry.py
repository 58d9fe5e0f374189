"""Where a build's cameras are and how they project, without rendering: the twin's own geometry.

`CameraPoses` compiles the head's MuJoCo model once and, for any `BuildParams`, writes that build's
joint axes and camera mounts into it (what `model.build_spec` sets before compiling, which costs
about 30 ms; tests/test_identify.py checks the poses agree with a model compiled for the build),
turns servo outputs into joint angles with the build's linkages and stops, and runs MuJoCo's
forward kinematics: the camera poses the renderer draws from, for many motor states at once.
`eye_intrinsics` is a build's camera matrix and lens at an image size, as the simulated head uses it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dijit_gym.camera_model import SENSOR_PIXELS, CameraIntrinsics
from dijit_gym.head import CAMERAS, N_MOTORS
from dijit_gym.sim.build import BuildParams
from dijit_gym.sim.model import ModelIndex, euler_to_quat, load_model

# MuJoCo cameras look along -z with y up: R_opencv = R_mujoco @ diag(1, -1, -1), a sign per column.
OPENCV_FROM_MUJOCO_CAM = np.array([1.0, -1.0, -1.0])


def eye_intrinsics(build: BuildParams, camera: str, size: tuple[int, int]) -> CameraIntrinsics:
    """The build's true intrinsics of `camera` at `size`: its principal point (given in sensor
    pixels) scaled to the image, and its lens distortion."""
    width, height = size
    dx, dy = build.eyes[camera].principal_offset_sensor_px
    return CameraIntrinsics.from_sensor(
        width,
        height,
        principal_offset_px=(dx * width / SENSOR_PIXELS[0], dy * height / SENSOR_PIXELS[1]),
        distortion=build.eyes[camera].distortion,
    )


def set_build_geometry(model: mujoco.MjModel, build: BuildParams) -> None:
    """Write `build`'s eye joint axes and camera mounts (optical-centre offset, mount rotation)
    into a compiled model of the head."""
    for cam in CAMERAS:
        eye = build.eyes[cam]
        for joint, axis in (("pan", eye.pan_axis), ("tilt", eye.tilt_axis), ("roll", eye.roll_axis)):
            a = np.asarray(axis, dtype=np.float64)
            model.jnt_axis[model.joint(f"{cam}_eye_{joint}").id] = a / np.linalg.norm(a)
        mount = model.body(f"{cam}_camera_mount").id
        model.body_pos[mount] = eye.optical_offset_m
        model.body_quat[mount] = euler_to_quat(eye.camera_mount_euler_deg)


class CameraPoses:
    """Camera poses of any build at any servo outputs, from one compiled model of the head."""

    def __init__(self):
        self.model = load_model(BuildParams.nominal(), (8, 8))
        self.data = mujoco.MjData(self.model)
        self.index = ModelIndex.of(self.model)
        self._lo, self._hi = self.index.head_range_deg.T

    def joints_deg(self, build: BuildParams, servo_out_deg: np.ndarray) -> np.ndarray:
        """(V, 9) servo outputs (MOTORS order) -> (V, 9) joint angles (model.HEAD_JOINTS order),
        within the joints' stops, as the tick loop sets them."""
        s = np.asarray(servo_out_deg, dtype=np.float64).reshape(-1, N_MOTORS)
        out = np.empty_like(s)
        for e, cam in enumerate(CAMERAS):
            b = 3 * e
            out[:, b], out[:, b + 1], out[:, b + 2] = build.eyes[cam].linkage.joints_deg(
                s[:, b], s[:, b + 1], s[:, b + 2]
            )
        necks = {tuple(row): build.neck.joints_deg(*row) for row in np.unique(s[:, 6:9], axis=0).tolist()}
        out[:, 6:9] = [necks[tuple(row)] for row in s[:, 6:9].tolist()]
        return np.clip(out, self._lo, self._hi)

    def poses(self, build: BuildParams, servo_out_deg: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per camera (R (V, 3, 3), centre (V, 3)): world-from-camera rotation in OpenCV's
        convention (x right, y down, z forward) and optical centre, for each row of servo outputs."""
        return self.poses_at_joints(build, self.joints_deg(build, servo_out_deg))

    def poses_at_joints(self, build: BuildParams, joints_deg: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """`poses` for (V, 9) joint angles (model.HEAD_JOINTS order) instead of servo outputs."""
        set_build_geometry(self.model, build)
        joints = np.radians(np.asarray(joints_deg, dtype=np.float64).reshape(-1, len(self._lo)))
        model, data = self.model, self.data
        qpos = np.tile(data.qpos, (len(joints), 1))
        qpos[:, self.index.head_qpos] = joints
        cams = [self.index.cameras[cam] for cam in CAMERAS]
        rot = np.empty((len(joints), model.ncam, 9))
        centre = np.empty((len(joints), model.ncam, 3))
        for v in range(len(joints)):
            data.qpos[:] = qpos[v]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            rot[v] = data.cam_xmat
            centre[v] = data.cam_xpos
        rot = rot.reshape(len(joints), model.ncam, 3, 3) * OPENCV_FROM_MUJOCO_CAM
        return {cam: (rot[:, i], centre[:, i]) for cam, i in zip(CAMERAS, cams)}
