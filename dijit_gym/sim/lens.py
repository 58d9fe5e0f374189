"""A distorting lens in the rendered images: pinhole frames with a margin, remapped by OpenCV.

MuJoCo's OpenGL renderer draws pinhole images only (MuJoCo 4.1's camera `distortion` attribute
is ignored by it, its documentation says). For a camera whose intrinsics distort, the renderer
draws a pinhole frame larger than the output by a margin on every side: the same focal lengths
and principal point, so the same pinhole camera over a wider field. Each output pixel then
samples that frame, bilinearly, at the ideal (undistorted) position of its own pixel (OpenCV's
`undistortPoints`, then the camera matrix): `cv2.remap` through a map made once per camera and
image size. The margin is computed from the map itself, so barrel distortion never samples
outside the frame. Depth (for defocus) is remapped with the nearest sample, so depth edges are
not blended into depths no surface has.

Without distortion in either eye nothing here runs: no margin, no remap, the frames as rendered.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from dijit_gym.camera_model import CameraIntrinsics

SAMPLE_PAD_PX = 2  # beyond the farthest sample: bilinear reads one pixel further, one to spare
# OpenCV's iteration, until each point re-projects within 1e-10 px (10-20 steps in the documented
# range); the result is checked against `CameraIntrinsics.project` to MAX_RESIDUAL_PX.
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
MAX_RESIDUAL_PX = 1e-6


def ideal_positions(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H, W, 2) float64: where each output pixel's ray meets the pinhole image (no margin):
    `cv2.undistortPoints` of the pixel grid, then the camera matrix."""
    k = intrinsics
    _check_unfolded(k)
    v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
    grid = np.stack([u, v], axis=-1)
    xy = cv2.undistortPoints(grid.reshape(-1, 1, 2), k.matrix, k.dist_coeffs, criteria=UNDISTORT_CRITERIA)
    xy = xy.reshape(k.height, k.width, 2)
    residual = float(np.max(np.abs(k.project(np.concatenate([xy, np.ones_like(xy[..., :1])], axis=-1)) - grid)))
    if not residual <= MAX_RESIDUAL_PX:
        raise ValueError(
            f"distortion {k.distortion} cannot be undone over a {k.width}x{k.height} image "
            f"(off by {residual:.2g} px): the lens is too strong for its field"
        )
    return np.stack([k.fx * xy[..., 0] + k.cx, k.fy * xy[..., 1] + k.cy], axis=-1)


def _check_unfolded(k: CameraIntrinsics) -> None:
    """Refuse a lens whose radial mapping folds back inside the image (two rays to one pixel)."""
    k1, k2, _, _, k3 = k.distortion
    corners = np.array([[0, 0], [k.width - 1, 0], [0, k.height - 1], [k.width - 1, k.height - 1]], np.float64)
    r_max = 1.5 * float(np.max(np.hypot((corners[:, 0] - k.cx) / k.fx, (corners[:, 1] - k.cy) / k.fy)))
    r2 = np.linspace(0.0, r_max, 256) ** 2
    if np.any(1 + 3 * k1 * r2 + 5 * k2 * r2**2 + 7 * k3 * r2**3 <= 0):
        raise ValueError(
            f"distortion {k.distortion} folds the image over within its field: the radial terms "
            "must keep r (1 + k1 r^2 + k2 r^4 + k3 r^6) increasing out to the corners"
        )


def margin_for(positions) -> tuple[int, int]:
    """The smallest (x, y) margin in pixels around a W x H pinhole frame that holds every
    position of every map, plus SAMPLE_PAD_PX; (0, 0) for no maps."""
    positions = list(positions)
    if not positions:
        return 0, 0
    mx = my = 0.0
    for p in positions:
        h, w = p.shape[:2]
        mx = max(mx, -float(p[..., 0].min()), float(p[..., 0].max()) - (w - 1))
        my = max(my, -float(p[..., 1].min()), float(p[..., 1].max()) - (h - 1))
    return math.ceil(mx) + SAMPLE_PAD_PX, math.ceil(my) + SAMPLE_PAD_PX


class LensMaps:
    """The remaps of a pair of cameras at one image size, and the margin their renders need."""

    def __init__(self, intrinsics: dict[str, CameraIntrinsics]):
        sizes = {(k.width, k.height) for k in intrinsics.values()}
        if len(sizes) != 1:
            raise ValueError(f"the cameras of one render share an image size, got {sorted(sizes)}")
        ((self.width, self.height),) = sizes
        ideal = {cam: ideal_positions(k) for cam, k in intrinsics.items() if k.is_distorted}
        self.margin = margin_for(ideal.values())
        mx, my = self.margin
        self._linear, self._nearest = {}, {}
        for cam, p in ideal.items():
            map_x = (p[..., 0] + mx).astype(np.float32)
            map_y = (p[..., 1] + my).astype(np.float32)
            self._linear[cam] = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
            self._nearest[cam] = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2, nninterpolation=True)[0]

    @property
    def identity(self) -> bool:
        """No camera distorts: frames pass through untouched (and are rendered without margin)."""
        return not self._linear

    def sample_positions(self, camera: str) -> np.ndarray:
        """(H, W, 2) float32: where each output pixel samples the margin-padded pinhole frame."""
        if camera not in self._linear:
            mx, my = self.margin
            v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float32)
            return np.stack([u + mx, v + my], axis=-1)
        return cv2.convertMaps(*self._linear[camera], cv2.CV_32FC2)[0]

    def apply(self, camera: str, rgb: np.ndarray, depth: np.ndarray | None):
        """A margin-padded pinhole frame (and its depth) to what the camera's lens delivers."""
        if self.identity:
            return rgb, depth
        if camera not in self._linear:  # this eye is a pinhole: the middle of its frame
            mx, my = self.margin
            window = np.s_[my : my + self.height, mx : mx + self.width]
            return rgb[window].copy(), None if depth is None else depth[window].copy()
        map1, map2 = self._linear[camera]
        out = cv2.remap(rgb, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        if depth is not None:
            depth = cv2.remap(depth, self._nearest[camera], None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        return out, depth
