"""BNO085 model: what the IMU on a camera frame reports for its true orientation.

DIJIT has one BNO085 rigidly on each camera frame, read by the Teensy at 60 Hz and sent to the
host as Euler angles (paper, "ROS Interface"). The head's `settle()` judges stillness from these
readings, so the simulated head must give readings that are still when the head is still and
that wander the way the real sensor does. Modelled here:

- the orientation error as a small world-frame rotation applied to the true orientation:
  a bias that drifts (a random walk on heading, a bounded wander on tilt, which gravity holds;
  the game rotation vector, which has no magnetometer to correct heading) plus white noise;
- the report's Q14 fixed point (16-bit quaternion components, 1/16384: about 0.007 deg);
- the conversion to Euler angles the Teensy sends: roll, pitch, yaw in degrees.

Conventions: quaternions are MuJoCo's (w, x, y, z), body to world. Euler angles are intrinsic
Z-Y'-X'' (aerospace): R = Rz(yaw) @ Ry(pitch) @ Rx(roll); roll and yaw in (-180, 180], pitch in
[-90, 90]. Which physical motion is which angle depends on the body frame passed in: for a frame
with x along the optical axis and z up, yaw is pan, pitch is tilt (positive looking down) and
roll is torsion.

Sources: CEVA BNO080/BNO085 datasheet: game rotation vector dynamic error 2.5 deg, static
1.5 deg, heading drift 0.5 deg/min; rotation vector static error 2.0 deg. SH-2 reference manual:
rotation vector quaternion in Q14, accuracy estimate in radians in Q12. Figures marked estimate
are not from a datasheet. The datasheet's static errors are mostly fixed offsets (mounting,
calibration) that a calibration absorbs, so they are not modelled as noise.
"""

from __future__ import annotations

import math

import numpy as np

Q14 = 1.0 / 16384.0  # SH-2: rotation vector quaternion components, Q point 14
Q12 = 1.0 / 4096.0  # SH-2: rotation vector accuracy estimate (radians), Q point 12
# Datasheet: game rotation vector heading drift 0.5 deg/min; read as the 1-sigma spread of a
# random walk after one minute (estimate of how the figure translates).
YAW_DRIFT_DEG_PER_MIN = 0.5
# Estimates: white noise of the fused output at rest; tilt bias wander (gravity-corrected, so
# bounded) with its spread and correlation time.
WHITE_NOISE_DEG = 0.01
TILT_BIAS_DEG = 0.1
TILT_BIAS_TAU_S = 30.0


def quat_to_euler_deg(q) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z), normalised here, to (..., 3) roll, pitch, yaw in degrees."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.degrees(np.stack([roll, pitch, yaw], axis=-1))


def euler_deg_to_quat(roll_deg, pitch_deg, yaw_deg) -> np.ndarray:
    """Inverse of `quat_to_euler_deg`: (w, x, y, z) of Rz(yaw) @ Ry(pitch) @ Rx(roll), w >= 0."""
    r, p, y = (np.radians(np.asarray(a, dtype=np.float64)) / 2.0 for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    q = np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )
    return np.where(q[..., :1] < 0, -q, q)


class ImuModel:
    """One BNO085's orientation output (game rotation vector) read once per head tick."""

    def __init__(
        self,
        rng: np.random.Generator,
        noise: bool = True,
        *,
        white_noise_deg: float = WHITE_NOISE_DEG,
        yaw_drift_deg_per_min: float = YAW_DRIFT_DEG_PER_MIN,
        tilt_bias_deg: float = TILT_BIAS_DEG,
        tilt_bias_tau_s: float = TILT_BIAS_TAU_S,
    ):
        if min(white_noise_deg, yaw_drift_deg_per_min, tilt_bias_deg) < 0 or tilt_bias_tau_s <= 0:
            raise ValueError("noise figures must be >= 0 and tilt_bias_tau_s > 0")
        self.rng, self.noise = rng, bool(noise)
        self.white_rad = math.radians(white_noise_deg)
        self.yaw_walk_rad = math.radians(yaw_drift_deg_per_min) / math.sqrt(60.0)  # per sqrt(s)
        self.tilt_rad = math.radians(tilt_bias_deg)
        self.tilt_tau_s = float(tilt_bias_tau_s)
        self.reset()

    def reset(self) -> None:
        """Power-up: no bias, no time yet (the next read starts the clock)."""
        self._bias = [0.0, 0.0, 0.0]  # world-frame rotation vector (x, y: tilt; z: heading)
        self._t0: float | None = None
        self._t_last: float | None = None
        self._quat = (1.0, 0.0, 0.0, 0.0)

    @property
    def bias_rad(self) -> np.ndarray:
        """The orientation error's slow part now: a world-frame rotation vector (rad)."""
        return np.array(self._bias)

    @property
    def last_quaternion(self) -> np.ndarray:
        """The last reported quaternion (w, x, y, z): Q14 values when noise is on."""
        return np.array(self._quat)

    @property
    def accuracy_deg(self) -> float:
        """The sensor's 1-sigma estimate of its error now (Q12 radians, as the rotation vector
        report carries; the game rotation vector report has no such field). 0 with noise off."""
        if not self.noise:
            return 0.0
        elapsed = 0.0 if self._t0 is None else self._t_last - self._t0
        var = self.white_rad**2 + 2 * self.tilt_rad**2 + self.yaw_walk_rad**2 * elapsed
        return math.degrees(round(math.sqrt(var) / Q12) * Q12)

    def read(self, quat_wxyz, time_s: float) -> np.ndarray:
        """Roll, pitch, yaw (deg) reported for the true orientation `quat_wxyz` at `time_s`."""
        try:
            flat = isinstance(quat_wxyz, np.ndarray) and quat_wxyz.shape == (4,)
            w, x, y, z = quat_wxyz.tolist() if flat else (float(v) for v in quat_wxyz)
        except (TypeError, ValueError):
            raise ValueError(f"quat_wxyz must be 4 numbers (w, x, y, z), got {quat_wxyz!r}") from None
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not (math.isfinite(norm) and norm > 0.0):
            raise ValueError(f"quat_wxyz must be 4 finite numbers, not all 0, got {quat_wxyz!r}")
        time_s = float(time_s)
        if self._t_last is not None and time_s < self._t_last:
            raise ValueError(f"time went backwards: {time_s} < {self._t_last}; call reset() first")
        q = (w / norm, x / norm, y / norm, z / norm)
        if self._t_last is None:
            self._t0 = time_s
        if self.noise:
            n = self.rng.standard_normal(6).tolist()
            if self._t_last is not None:
                self._advance_bias(time_s - self._t_last, n[3:])
            b, white = self._bias, self.white_rad
            err = (b[0] + white * n[0], b[1] + white * n[1], b[2] + white * n[2])
            q = _quat_mul(_quat_from_rotvec(err), q)
            s = (1.0 if q[0] >= 0.0 else -1.0) / Q14  # one hemisphere, then Q14 fixed point
            q = (round(s * q[0]) * Q14, round(s * q[1]) * Q14, round(s * q[2]) * Q14, round(s * q[3]) * Q14)
        self._t_last = time_s
        self._quat = q
        return _euler_deg(q)

    def _advance_bias(self, dt: float, n: np.ndarray) -> None:
        if dt <= 0.0:
            return
        decay = math.exp(-dt / self.tilt_tau_s)  # Ornstein-Uhlenbeck: stationary spread tilt_rad
        spread = self.tilt_rad * math.sqrt(1.0 - decay * decay)
        b = self._bias
        b[0] = b[0] * decay + spread * n[0]
        b[1] = b[1] * decay + spread * n[1]
        b[2] += self.yaw_walk_rad * math.sqrt(dt) * n[2]


def _quat_from_rotvec(v) -> tuple[float, float, float, float]:
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    angle = math.sqrt(vx * vx + vy * vy + vz * vz)
    if angle < 1e-12:
        return (1.0, 0.5 * vx, 0.5 * vy, 0.5 * vz)
    s = math.sin(angle / 2.0) / angle
    return (math.cos(angle / 2.0), vx * s, vy * s, vz * s)


def _quat_mul(a, b) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _euler_deg(q) -> np.ndarray:
    """`quat_to_euler_deg` for one quaternion, in plain floats (5x faster than numpy here)."""
    w, x, y, z = q
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([math.degrees(roll), math.degrees(pitch), math.degrees(yaw)])
