"""Where the fixation target goes: the paper's amplitude distribution, at varying depths.

The paper placed its ArUco marker so that 58 % of saccades were within 6 deg of the image centre,
27 % in 6-12 deg and 15 % above 12 deg (largest 19.08 deg), approximating human free viewing.
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools
import math

import numpy as np

PAPER_BINS_DEG = ((0.0, 6.0), (6.0, 12.0), (12.0, 19.0))  # upper edge: the paper's largest, 19.08
PAPER_BIN_PROBS = (0.58, 0.27, 0.15)
PAPER_START_HOME_PROB = 91 / 175  # 91 of 175 trials started from home, 84 from the last fixation
BIN_LABELS = ("0-6", "6-12", "12+")
# The amplitudes (from the gaze) and marker depths (from the eyes) a target may be placed at:
# estimates, wider than the paper's trials (largest saccade 19.08 deg).
AMPLITUDE_RANGE_DEG = (0.0, 30.0)
DEPTH_RANGE_M = (0.2, 10.0)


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
        amp_lo, amp_hi = AMPLITUDE_RANGE_DEG
        for lo, hi in self.bins_deg:
            if not amp_lo <= lo < hi <= amp_hi:
                raise ValueError(f"amplitude bins must satisfy {amp_lo:g} <= lo < hi <= {amp_hi:g} deg, got {(lo, hi)}")
        near, far = DEPTH_RANGE_M
        if not near <= self.depth_m[0] <= self.depth_m[1] <= far:
            raise ValueError(f"depth_m must be (near, far) within {near:g}..{far:g} m, got {self.depth_m}")
        if not all(0 < r <= 45 for r in self.region_deg):
            raise ValueError(f"region_deg must be two angles in (0, 45], got {self.region_deg}")

    def sample_bin(self, rng: np.random.Generator) -> tuple[float, float]:
        """An amplitude bin (lo, hi) in deg, drawn with the bins' probabilities."""
        cumulative = tuple(itertools.accumulate(self.bin_probs))
        i = min(bisect.bisect_right(cumulative, rng.random()), len(self.bins_deg) - 1)
        lo, hi = self.bins_deg[i]
        return float(lo), float(hi)

    def sample_depth(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(*self.depth_m))


def amplitude_bin(amplitude_deg: float) -> str:
    """The paper's bin label for an amplitude: below 6, 6 to 12, 12 deg and above."""
    a = float(amplitude_deg)
    return BIN_LABELS[0] if a < PAPER_BINS_DEG[1][0] else BIN_LABELS[1] if a < PAPER_BINS_DEG[2][0] else BIN_LABELS[2]


def gaze_basis(forward, up) -> tuple[tuple[float, float, float], ...]:
    """Unit forward, right and up vectors of a gaze (up made orthogonal to forward), as tuples.
    (Plain floats here and below: target sampling calls these for every candidate.)"""
    fx, fy, fz = (float(v) for v in forward)
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    fx, fy, fz = fx / n, fy / n, fz / n
    ux, uy, uz = (float(v) for v in up)
    along = ux * fx + uy * fy + uz * fz
    ux, uy, uz = ux - along * fx, uy - along * fy, uz - along * fz
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / n, uy / n, uz / n
    right = (fy * uz - fz * uy, fz * ux - fx * uz, fx * uy - fy * ux)
    return (fx, fy, fz), right, (ux, uy, uz)


def rotate_towards(basis, amplitude_deg: float, direction_deg: float) -> tuple[float, float, float]:
    """The unit direction `amplitude_deg` away from the basis' forward vector, towards image
    direction `direction_deg` (0 = image right, 90 = image up)."""
    (fx, fy, fz), (rx, ry, rz), (ux, uy, uz) = basis
    a, d = math.radians(amplitude_deg), math.radians(direction_deg)
    c, s = math.cos(a), math.sin(a)
    sr, su = s * math.cos(d), s * math.sin(d)
    return (c * fx + sr * rx + su * ux, c * fy + sr * ry + su * uy, c * fz + sr * rz + su * uz)


def head_frame_angles(direction_world, head_rot) -> tuple[float, float]:
    """(pan, tilt) in degrees of a world direction in the head's frame (x fwd, y left, z up).
    head_rot: world-from-head rotation, a 3x3 array or nested lists."""
    rows = head_rot.tolist() if isinstance(head_rot, np.ndarray) else head_rot
    dx, dy, dz = (float(v) for v in direction_world)
    x = dx * rows[0][0] + dy * rows[1][0] + dz * rows[2][0]
    y = dx * rows[0][1] + dy * rows[1][1] + dz * rows[2][1]
    z = dx * rows[0][2] + dy * rows[1][2] + dz * rows[2][2]
    return math.degrees(math.atan2(y, x)), math.degrees(math.atan2(z, math.hypot(x, y)))
