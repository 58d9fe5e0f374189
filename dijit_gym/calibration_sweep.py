"""The raw observations of a calibration sweep: what a build can be identified from.

Per view, in the order the views were taken: the integer motor values commanded, and per camera
the ChArUco corners detected (ids and pixel positions, OpenCV's convention: pixel centres at
integers) and the IMU reading. Per sweep: how far below in pan and tilt each view was approached
from (the servos' play leaves every view on that side; a view captured a second time after a
longer approach records its own), and the board's pose where the head knows it (a simulated head
does; a real head leaves it None).

The board pose is that of OpenCV's ChArUco object frame (`dijit_gym.markers.board_corners_local`:
origin at the printed board's top-left corner, x to its right, y down it, z into it)
in the world frame, which is the head's base frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dijit_gym.head import CAMERAS, N_MOTORS, check_camera


@dataclasses.dataclass(frozen=True)
class CameraView:
    """One camera in one view: the corners it detected and its IMU reading."""

    corner_ids: np.ndarray  # (N,) int
    corner_px: np.ndarray  # (N, 2) float pixels
    imu_euler_deg: np.ndarray  # (3,) roll, pitch, yaw

    def __post_init__(self):
        ids = np.asarray(self.corner_ids, dtype=np.int64).reshape(-1)
        px = np.asarray(self.corner_px, dtype=np.float64).reshape(-1, 2)
        if ids.size != px.shape[0]:
            raise ValueError(f"{ids.size} corner ids but {px.shape[0]} corner pixels")
        if ids.size and (ids.min() < 0 or np.unique(ids).size != ids.size):
            raise ValueError("corner ids must be distinct non-negative integers")
        if not np.all(np.isfinite(px)):
            raise ValueError("corner pixels must be finite")
        object.__setattr__(self, "corner_ids", ids)
        object.__setattr__(self, "corner_px", px)
        object.__setattr__(self, "imu_euler_deg", np.asarray(self.imu_euler_deg, dtype=np.float64).reshape(3))


@dataclasses.dataclass(frozen=True)
class SweepView:
    """One view: the motor values commanded and what each swept camera saw."""

    motors: np.ndarray  # (9,) int, MOTORS order
    cameras: dict  # camera name -> CameraView
    approach_deg: int | None = None  # approached from this far below (None: as the sweep's views)

    def __post_init__(self):
        motors = np.asarray(self.motors)
        if motors.shape != (N_MOTORS,) or not np.array_equal(motors, np.rint(motors)):
            raise ValueError(f"a view's motor values must be {N_MOTORS} integers, got {self.motors!r}")
        object.__setattr__(self, "motors", motors.astype(np.int64))
        if self.approach_deg is not None:
            a = self.approach_deg
            if isinstance(a, bool) or not (isinstance(a, int | np.integer) and 0 <= a <= 90):
                raise ValueError(f"a view's approach_deg must be None or an integer in [0, 90], got {a!r}")
            object.__setattr__(self, "approach_deg", int(a))
        for cam in self.cameras:
            check_camera(cam)


@dataclasses.dataclass(frozen=True)
class BoardPose:
    """World-from-board rotation (3, 3) and the board frame's origin (3,), metres."""

    rotation: np.ndarray
    origin: np.ndarray

    def __post_init__(self):
        rot = np.asarray(self.rotation, dtype=np.float64)
        origin = np.asarray(self.origin, dtype=np.float64).reshape(3)
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
            raise ValueError("board rotation must be a 3x3 rotation matrix")
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(self, "origin", origin)


@dataclasses.dataclass(frozen=True)
class SweepObservations:
    """Every view of one calibration sweep, in the order taken."""

    views: tuple[SweepView, ...]
    approach_deg: int  # each view approached from this far below in pan and tilt (0: from the last view)
    board_pose: BoardPose | None = None  # where known (a simulated head)

    def approach_of(self, view: SweepView) -> int:
        """How far below `view` was approached from: its own approach, else the sweep's."""
        return self.approach_deg if view.approach_deg is None else view.approach_deg

    def __post_init__(self):
        object.__setattr__(self, "views", tuple(self.views))
        object.__setattr__(self, "approach_deg", int(self.approach_deg))

    @property
    def cameras(self) -> tuple[str, ...]:
        """The cameras that have observations, in CAMERAS order."""
        seen = {cam for view in self.views for cam in view.cameras}
        return tuple(cam for cam in CAMERAS if cam in seen)

    def to_dict(self) -> dict:
        return {
            "approach_deg": self.approach_deg,
            "board_pose": None
            if self.board_pose is None
            else {"rotation": self.board_pose.rotation.tolist(), "origin": self.board_pose.origin.tolist()},
            "views": [
                {
                    "motors": view.motors.tolist(),
                    **({} if view.approach_deg is None else {"approach_deg": view.approach_deg}),
                    "cameras": {
                        cam: {
                            "ids": c.corner_ids.tolist(),
                            "px": c.corner_px.tolist(),
                            "imu_euler_deg": [None if not np.isfinite(x) else float(x) for x in c.imu_euler_deg],
                        }
                        for cam, c in view.cameras.items()
                    },
                }
                for view in self.views
            ],
        }

    @classmethod
    def from_dict(cls, d: dict) -> SweepObservations:
        pose = d.get("board_pose")
        return cls(
            views=tuple(
                SweepView(
                    motors=np.asarray(v["motors"]),
                    cameras={
                        cam: CameraView(
                            np.asarray(c["ids"], dtype=np.int64),
                            np.asarray(c["px"], dtype=np.float64).reshape(-1, 2),
                            np.array([np.nan if x is None else x for x in c["imu_euler_deg"]], dtype=np.float64),
                        )
                        for cam, c in v["cameras"].items()
                    },
                    approach_deg=v.get("approach_deg"),
                )
                for v in d["views"]
            ),
            approach_deg=int(d["approach_deg"]),
            board_pose=None if pose is None else BoardPose(pose["rotation"], pose["origin"]),
        )
