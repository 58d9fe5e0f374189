"""The world around the simulated head: the calibration board and the target marker.

Both are mocap bodies. A plane's normal (+z) is turned to face the point the head looks from;
hidden objects are parked far below the floor, out of every camera's view.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from dijit_gym.markers import BOARD
from dijit_gym.sim.model import ModelIndex

HIDDEN_POS = np.array([0.0, 0.0, -50.0])
# Board distance from the eyes (estimate): near enough that the homography calibration covers
# the target region, +/-20 deg pan (dijit_gym/envs/targets.py).
BOARD_DISTANCE_M = 0.7


class SimScene:
    """Places the ChArUco board and the ArUco target in front of the simulated head."""

    def __init__(self, head, model: mujoco.MjModel, data: mujoco.MjData, index: ModelIndex):
        self.head = head  # the SimHead this scene belongs to (ground truth lives there)
        self._model, self._data, self._index = model, data, index
        self._target_visible = False
        self._board_visible = False

    @property
    def eye_midpoint(self) -> np.ndarray:
        """Midpoint of the two cameras' optical centres (the cyclopean eye), world frame."""
        mujoco.mj_camlight(self._model, self._data)
        left, right = self._index.cameras.values()
        cam_xpos = self._data.cam_xpos
        return (cam_xpos[left] + cam_xpos[right]) / 2

    def _place(self, mocap_id: int, position, facing) -> None:
        position = np.asarray(position, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"position must be 3 finite numbers (x, y, z metres), got {position!r}")
        normal = np.asarray(facing, dtype=np.float64) - position
        length = math.sqrt(float(normal @ normal))
        if length < 1e-6:
            raise ValueError("an object cannot face the point it stands on")
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, normal / length)
        self._data.mocap_pos[mocap_id] = position
        self._data.mocap_quat[mocap_id] = quat
        mujoco.mj_kinematics(self._model, self._data)

    def place_target(self, position, facing=None) -> None:
        """Put the target marker's centre at `position`, facing `facing` (default: the eyes)."""
        self._place(self._index.target_mocap, position, self.eye_midpoint if facing is None else facing)
        self._target_visible = True

    def hide_target(self) -> None:
        self._data.mocap_pos[self._index.target_mocap] = HIDDEN_POS
        mujoco.mj_kinematics(self._model, self._data)
        self._target_visible = False

    def show_board(self, visible: bool = True, distance_m: float = BOARD_DISTANCE_M) -> None:
        """Stand the calibration board `distance_m` straight ahead of the eyes, or hide it."""
        if not visible:
            self._data.mocap_pos[self._index.board_mocap] = HIDDEN_POS + np.array([0, 0, -5.0])
            mujoco.mj_kinematics(self._model, self._data)
            self._board_visible = False
            return
        if not 0.2 <= distance_m <= 5.0:
            raise ValueError(f"board distance must be in [0.2, 5] m, got {distance_m!r}")
        eye = self.eye_midpoint
        self._place(self._index.board_mocap, eye + np.array([distance_m, 0.0, 0.0]), eye)
        self._board_visible = True

    @property
    def target_visible(self) -> bool:
        return self._target_visible

    @property
    def board_visible(self) -> bool:
        return self._board_visible

    @property
    def board_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground truth: (R, origin) of the board's ChArUco object frame in the world (OpenCV's
        object points, `markers.board_corners_local`: origin at the printed board's top-left
        corner, x to its right, y down it, z into it; the plane's +z faces the head, its image's
        top row along +y)."""
        rot_body = np.zeros(9)
        mujoco.mju_quat2Mat(rot_body, self._data.mocap_quat[self._index.board_mocap])
        rot_body = rot_body.reshape(3, 3)
        width, height = BOARD.size_m
        origin = self._data.mocap_pos[self._index.board_mocap] + rot_body @ np.array([-width / 2, height / 2, 0.0])
        return rot_body * np.array([1.0, -1.0, -1.0]), origin

    @property
    def target_position(self) -> np.ndarray:
        return self._data.mocap_pos[self._index.target_mocap].copy()

    @property
    def target_normal(self) -> np.ndarray:
        w, x, y, z = self._data.mocap_quat[self._index.target_mocap].tolist()
        return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])  # the local z axis
