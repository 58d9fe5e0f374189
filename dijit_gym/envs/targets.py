"""Where the fixation target goes: the paper's amplitude distribution, at varying depths.

The paper placed its ArUco marker so that 58 % of saccades were within 6 deg of the image centre,
27 % in 6-12 deg and 15 % above 12 deg (largest 19.08 deg), approximating human free viewing.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

PAPER_BINS_DEG = ((0.0, 6.0), (6.0, 12.0), (12.0, 19.0))  # upper edge: the paper's largest, 19.08
PAPER_BIN_PROBS = (0.58, 0.27, 0.15)
PAPER_START_HOME_PROB = 91 / 175  # 91 of 175 trials started from home, 84 from the last fixation
BIN_LABELS = ("0-6", "6-12", "12+")


@dataclasses.dataclass(frozen=True)
class TargetDistribution:
    bins_deg: tuple[tuple[float, float], ...] = PAPER_BINS_DEG
    bin_probs: tuple[float, ...] = PAPER_BIN_PROBS
    depth_m: tuple[float, float] = (0.6, 2.0)  # marker distance from the eyes (estimate)
    # How far from straight ahead (head frame) a target may be, pan and tilt: keeps saccades
    # inside the range a board at 0.7 m lets the homography method calibrate.
    region_deg: tuple[float, float] = (20.0, 15.0)

    def __post_init__(self):
        if len(self.bins_deg) != len(self.bin_probs) or not np.isclose(sum(self.bin_probs), 1.0):
            raise ValueError(f"bin_probs must match bins_deg and sum to 1, got {self.bin_probs}")
        for lo, hi in self.bins_deg:
            if not 0 <= lo < hi <= 30:
                raise ValueError(f"amplitude bins must satisfy 0 <= lo < hi <= 30 deg, got {(lo, hi)}")
        if not 0.2 <= self.depth_m[0] <= self.depth_m[1] <= 10:
            raise ValueError(f"depth_m must be (near, far) within 0.2..10 m, got {self.depth_m}")
        if not all(0 < r <= 45 for r in self.region_deg):
            raise ValueError(f"region_deg must be two angles in (0, 45], got {self.region_deg}")

    def sample_bin(self, rng: np.random.Generator) -> tuple[float, float]:
        """An amplitude bin (lo, hi) in deg, drawn with the bins' probabilities."""
        i = min(int(np.searchsorted(np.cumsum(self.bin_probs), rng.random(), side="right")), len(self.bins_deg) - 1)
        lo, hi = self.bins_deg[i]
        return float(lo), float(hi)

    def sample_depth(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(*self.depth_m))


def amplitude_bin(amplitude_deg: float) -> str:
    """The paper's bin label for an amplitude: below 6, 6 to 12, 12 deg and above."""
    a = float(amplitude_deg)
    return BIN_LABELS[0] if a < PAPER_BINS_DEG[1][0] else BIN_LABELS[1] if a < PAPER_BINS_DEG[2][0] else BIN_LABELS[2]


def gaze_basis(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Rows: unit forward, right and up vectors of a gaze (up made orthogonal to forward)."""
    f = np.asarray(forward, dtype=np.float64)
    f = f / math.sqrt(float(f @ f))
    u = np.asarray(up, dtype=np.float64)
    u = u - float(u @ f) * f
    u = u / math.sqrt(float(u @ u))
    right = np.array([f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2], f[0] * u[1] - f[1] * u[0]])
    return np.stack([f, right, u])


def rotate_towards(basis: np.ndarray, amplitude_deg: float, direction_deg: float) -> np.ndarray:
    """The unit direction `amplitude_deg` away from the basis' forward vector, towards image
    direction `direction_deg` (0 = image right, 90 = image up)."""
    a, d = math.radians(amplitude_deg), math.radians(direction_deg)
    return np.array([math.cos(a), math.sin(a) * math.cos(d), math.sin(a) * math.sin(d)]) @ basis


def head_frame_angles(direction_world: np.ndarray, head_rot: np.ndarray) -> tuple[float, float]:
    """(pan, tilt) in degrees of a world direction in the head's frame (x fwd, y left, z up)."""
    x, y, z = direction_world @ head_rot
    return math.degrees(math.atan2(y, x)), math.degrees(math.atan2(z, math.hypot(x, y)))
