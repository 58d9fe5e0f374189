"""The calibration ChArUco board and the ArUco target marker, defined once for scene and detector.

The board covers every view of the default sweep (pan -40..40, tilt -25..25 motor values) at
0.7 m: 20 x 14 squares of 55 mm (1.10 x 0.77 m, an A0 print). With twin version 3's 12 x 9 board of
60 mm squares the outermost pan column of the sweep's -35..35 lost the board on one side (its edge
left the image: 4-5 corners, 6 needed; up to 10 of that column's 11 views, extrapolated from their
neighbours), and a wider sweep would have lost more. Measured on builds 0, 1, 2, 101 and 102 at
640x432 and on 0, 1 and 102 at 320x216 with a second approach: every view usable, at least 10 and
8 corners in each (an early prototype's 8 x 6 board of 40 mm squares lost all its corners at 20
deg tilt). Its 140 markers come from DICT_5X5_250, whose first 100 are DICT_5X5_100's. The target
is an ArUco marker from another dictionary, so it can never be mistaken for a board marker (the
paper's experiment: an ArUco marker whose centre OpenCV detects).
"""

from __future__ import annotations

import dataclasses
import functools

import cv2
import numpy as np


@dataclasses.dataclass(frozen=True)
class BoardSpec:
    squares_x: int = 20
    squares_y: int = 14
    square_m: float = 0.055
    marker_m: float = 0.041
    dictionary: int = cv2.aruco.DICT_5X5_250

    @property
    def size_m(self) -> tuple[float, float]:
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    @property
    def tag(self) -> str:
        """A short name for file names: squares and square size, e.g. "charuco20x14_55mm"."""
        return f"charuco{self.squares_x}x{self.squares_y}_{self.square_m * 1000:g}mm"


@dataclasses.dataclass(frozen=True)
class TargetSpec:
    marker_id: int = 7
    side_m: float = 0.06  # printed marker side (estimate; the paper gives no size)
    border_m: float = 0.015  # white quiet zone around it, so it is detectable on any background
    dictionary: int = cv2.aruco.DICT_4X4_50

    @property
    def plate_m(self) -> float:
        return self.side_m + 2 * self.border_m


BOARD = BoardSpec()
TARGET = TargetSpec()


@functools.lru_cache(maxsize=4)
def charuco_board(spec: BoardSpec = BOARD) -> cv2.aruco.CharucoBoard:
    dictionary = cv2.aruco.getPredefinedDictionary(spec.dictionary)
    return cv2.aruco.CharucoBoard((spec.squares_x, spec.squares_y), spec.square_m, spec.marker_m, dictionary)


def board_image(spec: BoardSpec = BOARD, px_per_square: int = 100) -> np.ndarray:
    """Grey board image, top row first (maps to the plane's local +y in MuJoCo, not flipped)."""
    size = (spec.squares_x * px_per_square, spec.squares_y * px_per_square)
    return charuco_board(spec).generateImage(size, marginSize=0, borderBits=1)


def target_image(spec: TargetSpec = TARGET, px: int = 360) -> np.ndarray:
    """Grey image of the target marker with its white border (the plate that is rendered)."""
    dictionary = cv2.aruco.getPredefinedDictionary(spec.dictionary)
    inner = int(round(px * spec.side_m / spec.plate_m))
    marker = cv2.aruco.generateImageMarker(dictionary, spec.marker_id, inner, borderBits=1)
    out = np.full((px, px), 255, np.uint8)
    o = (px - inner) // 2
    out[o : o + inner, o : o + inner] = marker
    return out


def board_corners_local(spec: BoardSpec = BOARD) -> np.ndarray:
    """(N, 3) ChArUco inner-corner positions in the board's own frame (OpenCV's object points)."""
    return np.asarray(charuco_board(spec).getChessboardCorners(), dtype=np.float64).reshape(-1, 3)


@functools.lru_cache(maxsize=2)
def _target_detector(spec: TargetSpec = TARGET) -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.minDistanceToBorder = 1  # a marker near the image edge is still a marker
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(spec.dictionary), params)


def detect_target(image: np.ndarray, spec: TargetSpec = TARGET) -> np.ndarray | None:
    """Centre (u, v) of the target marker in an RGB or grey image, as the paper detects it
    (OpenCV ArUco); None when it is not found. A 3x3 Gaussian first: the sensor's pixel noise
    otherwise breaks the contour of a small (~30 px) marker now and then (measured on the twin's
    frames: 3 % of fully visible markers missed without it, under 2 % with it)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    grey = cv2.GaussianBlur(grey, (3, 3), 0)
    corners, ids, _ = _target_detector(spec).detectMarkers(grey)
    if ids is None:
        return None
    for c, marker_id in zip(corners, ids.ravel()):
        if marker_id == spec.marker_id:
            return _quad_centre(c.reshape(4, 2).astype(np.float64))
    return None


def _quad_centre(quad: np.ndarray) -> np.ndarray:
    """Intersection of the diagonals: the projected centre of a planar square (exact under
    perspective, unlike the mean of the corners)."""
    p0, p1, p2, p3 = (np.append(q, 1.0) for q in quad)
    x = np.cross(np.cross(p0, p2), np.cross(p1, p3))
    return x[:2] / x[2]
