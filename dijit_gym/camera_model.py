"""Camera intrinsics (pinhole plus OpenCV's lens distortion) and the paper's angular saccade error.

The error of a saccade is the angle between the back-projected ray of the landing point and the
ray of the image centre (paper, "Experimental Results"); horizontal and vertical errors project
the landing point onto the image axes first. These use the nominal intrinsics (principal point at
the image centre, as the paper assumes), so the same numbers come from marker detection on the
real head.

Distortion is OpenCV's model (`cv2.projectPoints`, `cv2.undistortPoints`): radial k1, k2, k3 and
tangential p1, p2, applied to normalised coordinates before the focal lengths and principal
point. Zero coefficients take the plain pinhole code, bit for bit as before they existed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

# iDS U3-3881LE-AF (Sony IMX178): 3088 x 2076 pixels of 2.4 um (camera datasheet);
# Corning Varioptic C-S-25H0-096: 9.6 mm focal length (lens datasheet). Gives 42.2 x 29.1 deg,
# the paper's "about 40 x 30 deg".
SENSOR_PIXELS = (3088, 2076)
PIXEL_PITCH_MM = 2.4e-3
SENSOR_SIZE_MM = (SENSOR_PIXELS[0] * PIXEL_PITCH_MM, SENSOR_PIXELS[1] * PIXEL_PITCH_MM)
FOCAL_LENGTH_MM = 9.6
NO_DISTORTION = (0.0, 0.0, 0.0, 0.0, 0.0)  # OpenCV order: k1, k2, p1, p2, k3
# Undoing distortion: fixed-point iteration (OpenCV's scheme) until the step is below this, in
# normalised coordinates (1e-14 is about 1e-11 px at 640 px wide).
UNDISTORT_TOL = 1e-14
UNDISTORT_MAX_ITER = 100


@dataclasses.dataclass(frozen=True)
class CameraIntrinsics:
    """fx, fy, cx, cy in pixels for an image of width x height (pixel centres at integers), and
    OpenCV's distortion coefficients (k1, k2, p1, p2, k3), which act on normalised coordinates."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float] = NO_DISTORTION

    def __post_init__(self):
        if self.width < 8 or self.height < 8:
            raise ValueError(f"image size must be at least 8x8, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        object.__setattr__(self, "distortion", check_distortion(self.distortion))

    @classmethod
    def from_sensor(
        cls,
        width: int,
        height: int,
        focal_mm: float = FOCAL_LENGTH_MM,
        principal_offset_px: tuple[float, float] = (0.0, 0.0),
        distortion: tuple[float, ...] = NO_DISTORTION,
    ) -> CameraIntrinsics:
        """The full sensor scaled to width x height; principal point at the centre plus an offset
        given in pixels of this image."""
        fx = focal_mm / SENSOR_SIZE_MM[0] * width
        fy = focal_mm / SENSOR_SIZE_MM[1] * height
        cx = (width - 1) / 2 + principal_offset_px[0]
        cy = (height - 1) / 2 + principal_offset_px[1]
        return cls(int(width), int(height), fx, fy, cx, cy, distortion)

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def is_distorted(self) -> bool:
        return self.distortion != NO_DISTORTION

    @property
    def dist_coeffs(self) -> np.ndarray:
        """The distortion as OpenCV's functions take it: (5,) float64."""
        return np.array(self.distortion, dtype=np.float64)

    @property
    def center(self) -> np.ndarray:
        """The image centre, which the paper takes as the principal point."""
        return np.array([(self.width - 1) / 2, (self.height - 1) / 2])

    @property
    def fov_deg(self) -> tuple[float, float]:
        return (
            float(np.degrees(2 * np.arctan(self.width / 2 / self.fx))),
            float(np.degrees(2 * np.arctan(self.height / 2 / self.fy))),
        )

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project (..., 3) points in OpenCV camera coordinates (x right, y down, z forward), with
        the lens distortion, as `cv2.projectPoints` does."""
        p = np.asarray(points_cam, dtype=np.float64)
        z = p[..., 2]
        if not self.is_distorted:
            u = self.fx * p[..., 0] / z + self.cx
            v = self.fy * p[..., 1] / z + self.cy
            return np.stack([u, v], axis=-1)
        x, y = distort(self.distortion, p[..., 0] / z, p[..., 1] / z)
        return np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=-1)

    def normalized(self, pixel) -> np.ndarray:
        """(..., 2) pixels to ideal normalised coordinates (x/z, y/z): distortion undone, as
        `cv2.undistortPoints` does (iterated to UNDISTORT_TOL)."""
        q = np.asarray(pixel, dtype=np.float64)
        x, y = (q[..., 0] - self.cx) / self.fx, (q[..., 1] - self.cy) / self.fy
        if self.is_distorted:
            x, y = undistort(self.distortion, x, y)
        return np.stack([x, y], axis=-1)

    def ray(self, pixel) -> np.ndarray:
        """Unit ray (OpenCV camera coordinates) through a pixel, distortion undone."""
        if self.is_distorted:
            xy = self.normalized(pixel)
            r = np.concatenate([xy, np.ones_like(xy[..., :1])], axis=-1)
            return r / np.linalg.norm(r, axis=-1, keepdims=True)
        u, v = np.asarray(pixel, dtype=np.float64)[..., 0], np.asarray(pixel, dtype=np.float64)[..., 1]
        r = np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1)
        return r / np.linalg.norm(r, axis=-1, keepdims=True)

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The same camera rendered at another resolution (the distortion, in normalised
        coordinates, stays)."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(
            int(width),
            int(height),
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
            self.distortion,
        )

    def centred(self) -> CameraIntrinsics:
        """The paper's assumption: the same camera with its principal point at the image centre."""
        cx, cy = self.center.tolist()
        return dataclasses.replace(self, cx=cx, cy=cy)

    def in_image(self, pixel, margin: float = 0.0) -> bool:
        u, v = float(pixel[0]), float(pixel[1])
        return margin <= u <= self.width - 1 - margin and margin <= v <= self.height - 1 - margin


@dataclasses.dataclass(frozen=True)
class PixelError:
    """A landing point's angular error from the image centre, total and per image axis (deg)."""

    total_deg: float
    horizontal_deg: float
    vertical_deg: float


def angle_from_center(intrinsics: CameraIntrinsics, pixel) -> PixelError:
    """The paper's error: angle between the pixel's back-projected ray and the centre's ray.

    Horizontal/vertical: the pixel projected onto the image's horizontal/vertical axis first.
    The centre is the image centre, as the paper assumes the principal point is there; a
    distorting lens is undone about it. (Scalar maths: this runs after every saccade.)
    """
    if intrinsics.is_distorted:
        return _distorted_angle_from_center(intrinsics.centred(), pixel)
    x = (float(pixel[0]) - (intrinsics.width - 1) / 2) / intrinsics.fx
    y = (float(pixel[1]) - (intrinsics.height - 1) / 2) / intrinsics.fy
    # The centre's ray is (0, 0, 1): the angle to (x, y, 1) is atan(|(x, y)|).
    return PixelError(
        math.degrees(math.atan(math.hypot(x, y))),
        math.degrees(math.atan(abs(x))),
        math.degrees(math.atan(abs(y))),
    )


def _distorted_angle_from_center(centred: CameraIntrinsics, pixel) -> PixelError:
    """angle_from_center through the lens: each ray's angle to the centre's (which is (0, 0, 1),
    the principal point being the centre); the axis angles of the pixel moved onto each axis."""
    (cu, cv), u, v = centred.center.tolist(), float(pixel[0]), float(pixel[1])
    rays = centred.normalized(np.array([[u, v], [u, cv], [cu, v]]))
    total, horizontal, vertical = (math.degrees(math.atan(math.hypot(x, y))) for x, y in rays.tolist())
    return PixelError(total, horizontal, vertical)


def check_distortion(coefficients) -> tuple[float, float, float, float, float]:
    """OpenCV's (k1, k2, p1, p2, k3) as five finite floats, or a one-line error."""
    try:
        values = tuple(float(c) for c in coefficients)
    except (TypeError, ValueError):
        values = ()
    if len(values) != 5 or not all(math.isfinite(c) for c in values):
        raise ValueError(f"distortion must be 5 finite numbers (k1, k2, p1, p2, k3), got {coefficients!r}")
    return values


def distort(coefficients, x, y):
    """OpenCV's lens model on ideal normalised coordinates: (x, y) -> distorted (x, y)."""
    k1, k2, p1, p2, k3 = coefficients
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy2 = 2 * x * y
    return x * radial + p1 * xy2 + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + p2 * xy2


def undistort(coefficients, xd, yd):
    """Inverse of `distort` by OpenCV's fixed-point iteration, run to UNDISTORT_TOL; raises where
    it does not converge (a lens too strong for the field it is asked about)."""
    k1, k2, p1, p2, k3 = coefficients
    xd, yd = np.asarray(xd, dtype=np.float64), np.asarray(yd, dtype=np.float64)
    finite = np.isfinite(xd) & np.isfinite(yd)  # non-finite pixels stay non-finite, as in the pinhole
    x, y = xd, yd
    for _ in range(UNDISTORT_MAX_ITER):
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xy2 = 2 * x * y
        nx = (xd - p1 * xy2 - p2 * (r2 + 2 * x * x)) / radial
        ny = (yd - p1 * (r2 + 2 * y * y) - p2 * xy2) / radial
        step = np.maximum(np.abs(nx - x), np.abs(ny - y))[finite]
        x, y = nx, ny
        if not np.all(np.isfinite(step)):
            break
        if np.all(step < UNDISTORT_TOL):
            return x, y
    raise ValueError(
        f"distortion {tuple(coefficients)} cannot be undone over this field (the iteration does not "
        "converge): the lens is too strong for the image"
    )
