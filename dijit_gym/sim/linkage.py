"""From servo output angles to joint angles: DIJIT's linkages, backlash and cross-coupling.

Eye pan and tilt: each servo drives the circular camera frame through a pair of rigid links
(paper, "Mechanical Design"). We model each as a planar four-bar: the servo horn is the crank,
the frame's attachment arm the rocker. Equal arms and equal coupler/ground lengths make a
parallelogram (output = input, the nominal ideal build); any other geometry is nonlinear.
The pan link attaches to the frame's outer surface, so tilting the frame moves it and panning
moves the tilt link: first-order cross-coupling terms. Roll drives an inner ring through two links
(linear, gain near 1).
Neck: the two side servos push rods on levers: same direction = flexion/extension, opposite =
side-bend (paper). Pan is direct drive.
Backlash: a play operator on each servo output (gear and link-pin clearance). Two load effects
move the play's edges (`ServoPlay`, both off in every build today): a steady load (gravity on
tilt) holds part of the gap closed on one side, and the camera frame's inertia throws it ahead
inside the gap by a share of each move.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class FourBar:
    """Planar four-bar: crank (servo horn) r_in, rocker r_out, coupler, ground (pivot distance).

    phase_deg: crank and rocker direction at zero input, measured from the ground line.
    """

    r_in: float
    r_out: float
    coupler: float
    ground: float
    phase_deg: float = 90.0

    def __post_init__(self):
        if min(self.r_in, self.r_out, self.coupler, self.ground) <= 0:
            raise ValueError(f"four-bar lengths must be positive: {self}")
        self._rocker_phase()  # raises if the linkage cannot be assembled at zero input

    def _rocker_angles(self, crank_rad: np.ndarray) -> np.ndarray:
        """Absolute rocker angle for each absolute crank angle (the open, non-crossed branch)."""
        ax, ay = self.r_in * np.cos(crank_rad), self.r_in * np.sin(crank_rad)
        # B lies on the circle of radius r_out around (ground, 0), at distance coupler from A.
        dx, dy = ax - self.ground, ay
        dist = np.hypot(dx, dy)
        cos_gamma = (self.r_out**2 + dist**2 - self.coupler**2) / (2 * self.r_out * dist)
        if np.any(np.abs(cos_gamma) > 1):
            raise ValueError(f"four-bar {self} cannot reach crank angle(s) {np.degrees(crank_rad)}")
        return np.arctan2(dy, dx) - np.arccos(cos_gamma)

    def _rocker_phase(self) -> float:
        return float(self._rocker_angles(np.array([np.radians(self.phase_deg)]))[0])

    def output_deg(self, input_deg) -> np.ndarray:
        """Rocker rotation from its zero-input position, for a crank rotation in degrees."""
        crank = np.radians(self.phase_deg + np.asarray(input_deg, dtype=np.float64))
        return np.degrees(self._rocker_angles(np.atleast_1d(crank)) - self._rocker_phase()).reshape(np.shape(input_deg))

    @classmethod
    def parallelogram(cls, arm: float = 0.0125, ground: float = 0.030) -> FourBar:
        return cls(arm, arm, ground, ground, 90.0)


def play(previous: np.ndarray, driver: np.ndarray, width: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Backlash (play operator): the output follows the driver only when pushed by the gap's edge."""
    half = width / 2
    return np.clip(previous, driver - half, driver + half, out=out)


class ServoPlay:
    """The edges of each servo's play, relative to its shaft, for the tick loop: `lo`, `hi` now,
    `next_lo`, `next_hi` for a command on its way. Arrays are updated in place (the tick loop
    holds their addresses). The loop's play operator clips the output into [shaft + lo, shaft + hi].

    width: the gap (gear and pin clearance). preload: signed share of the gap a steady load holds
    closed (+: against the low edge, so the output rests nearer the high one), in [-1, 1]. overtravel:
    share of each move by which the camera frame's inertia carries the output ahead of the pushing
    edge, at most the gap that is left (it stays there: friction in the frame's pivots holds it).
    With no preload and no overtravel the edges are -width/2 and +width/2, as plain backlash.
    """

    def __init__(self, width: np.ndarray, preload: np.ndarray | None = None, overtravel: np.ndarray | None = None):
        self.width = np.array(width, dtype=np.float64)
        zeros = np.zeros_like(self.width)
        self.preload = zeros.copy() if preload is None else np.array(preload, dtype=np.float64)
        self.overtravel = zeros.copy() if overtravel is None else np.array(overtravel, dtype=np.float64)
        if not (np.all(np.abs(self.preload) <= 1) and np.all((self.overtravel >= 0) & (self.overtravel <= 1))):
            raise ValueError("preload must be in [-1, 1] and overtravel in [0, 1]")
        half = self.width / 2
        # Bit for bit plain backlash where the effects are off: shaft + (-half) is shaft - half.
        self.base_lo = np.where(self.preload > 0, -half + self.preload * self.width, -half)
        self.base_hi = np.where(self.preload < 0, half + self.preload * self.width, half)
        self.lo, self.hi = self.base_lo.copy(), self.base_hi.copy()
        self.next_lo, self.next_hi = self.lo.copy(), self.hi.copy()
        self._base_lo, self._base_hi = self.base_lo.tolist(), self.base_hi.tolist()  # for plan()
        self._overtravel = self.overtravel.tolist()

    def reset(self) -> None:
        """At rest, no move made yet: the base edges."""
        self.lo[:], self.hi[:] = self.base_lo, self.base_hi
        self.next_lo[:], self.next_hi[:] = self.base_lo, self.base_hi

    def plan(self, old_pulse: np.ndarray, new_pulse: np.ndarray) -> None:
        """Edges for a move from `old_pulse` to `new_pulse` into `next_lo`, `next_hi`: a servo that
        moves has its pushing edge advanced by overtravel * |move| (within the gap); others keep
        theirs. (Per servo in plain floats: nine servos cost less so than numpy's per-call overhead.)"""
        lo, hi = self.lo.tolist(), self.hi.tolist()
        for i, (old, new) in enumerate(zip(old_pulse.tolist(), new_pulse.tolist())):
            move = new - old
            if move == 0:
                continue
            base_lo, base_hi = self._base_lo[i], self._base_hi[i]
            throw = min(self._overtravel[i] * abs(move), base_hi - base_lo)
            lo[i] = base_lo + throw if throw > 0 and move > 0 else base_lo
            hi[i] = base_hi - throw if throw > 0 and move < 0 else base_hi
        self.next_lo[:], self.next_hi[:] = lo, hi

    def commit(self) -> None:
        """The planned edges take effect now."""
        self.lo[:], self.hi[:] = self.next_lo, self.next_hi


@dataclasses.dataclass(frozen=True)
class EyeLinkage:
    pan: FourBar
    tilt: FourBar
    roll_gain: float = 1.0
    pan_from_tilt: float = 0.0  # deg of pan per deg of tilt (cross-coupling)
    tilt_from_pan: float = 0.0  # deg of tilt per deg of pan
    horn_offset_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # spline offsets pan, tilt, roll

    def joints_deg(self, pan_servo, tilt_servo, roll_servo) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self.pan.output_deg(np.asarray(pan_servo) + self.horn_offset_deg[0])
        t = self.tilt.output_deg(np.asarray(tilt_servo) + self.horn_offset_deg[1])
        pan = p + self.pan_from_tilt * t
        tilt = t + self.tilt_from_pan * p
        roll = self.roll_gain * (np.asarray(roll_servo) + self.horn_offset_deg[2])
        return pan, tilt, roll


@dataclasses.dataclass(frozen=True)
class NeckLinkage:
    """Side servos push rods on levers of ratio horn/lever; pan is direct drive."""

    lever_ratio: float = 0.75  # servo horn radius / neck lever radius (estimate)
    horn_offset_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # pan, left, right

    def joints_deg(self, pan_servo: float, left_servo: float, right_servo: float) -> tuple[float, float, float]:
        left = math.radians(left_servo + self.horn_offset_deg[1])
        right = math.radians(right_servo + self.horn_offset_deg[2])
        # Each rod's stroke is horn * sin(angle); the lever turns by asin(stroke / lever).
        sl, sr = self.lever_ratio * math.sin(left), self.lever_ratio * math.sin(right)
        pitch = math.degrees(math.asin(max(-1.0, min(1.0, (sl + sr) / 2))))
        roll = math.degrees(math.asin(max(-1.0, min(1.0, (sl - sr) / 2))))
        return pan_servo + self.horn_offset_deg[0], pitch, roll


class HeadLinkage:
    """All nine servo outputs to all nine joint angles at once, fast enough for every tick.

    The four-bars are tabulated at 0.02 deg steps and interpolated linearly (error below
    1e-6 deg, checked in tests against `FourBar.output_deg`).
    """

    STEP_DEG = 0.02
    SPAN_DEG = 88.0  # tabulated input range +/-: the widest eye motor range (80) plus margin

    def __init__(self, eyes: list[EyeLinkage], neck: NeckLinkage):
        """eyes: the left and the right eye's linkages, in that order."""
        self._eyes = list(eyes)
        self._neck = neck
        self._grid = np.arange(-self.SPAN_DEG, self.SPAN_DEG + self.STEP_DEG / 2, self.STEP_DEG)
        bars = [bar for eye in self._eyes for bar in (eye.pan, eye.tilt)]
        self._rows = [bar.output_deg(self._grid).tolist() for bar in bars]
        self._offsets = [tuple(float(o) for o in eye.horn_offset_deg) for eye in self._eyes]
        self._roll_gain = [float(eye.roll_gain) for eye in self._eyes]
        self._pan_from_tilt = [float(eye.pan_from_tilt) for eye in self._eyes]
        self._tilt_from_pan = [float(eye.tilt_from_pan) for eye in self._eyes]

    def joints_deg(self, servo_out_deg: np.ndarray) -> np.ndarray:
        """(9,) servo outputs (MOTORS order) -> (9,) joints: left pan/tilt/roll, right
        pan/tilt/roll, neck pan/pitch/roll. (Plain floats: this runs after every saccade.)"""
        s = servo_out_deg.tolist()
        out = [0.0] * 9
        for eye, (pan_off, tilt_off, roll_off) in enumerate(self._offsets):
            base = 3 * eye
            pan, tilt = self._bar(2 * eye, s[base] + pan_off), self._bar(2 * eye + 1, s[base + 1] + tilt_off)
            out[base] = pan + self._pan_from_tilt[eye] * tilt
            out[base + 1] = tilt + self._tilt_from_pan[eye] * pan
            out[base + 2] = self._roll_gain[eye] * (s[base + 2] + roll_off)
        out[6:9] = self._neck.joints_deg(*s[6:9])
        return np.array(out)

    def kernel_params(self) -> dict:
        """The numbers `joints_deg` uses, for the C tick loop (tick_loop.CTickLoop)."""
        return {
            "bars": np.array(self._rows),
            "span_deg": self.SPAN_DEG,
            "step_deg": self.STEP_DEG,
            "eye_offset": [o for offsets in self._offsets for o in offsets],
            "roll_gain": self._roll_gain,
            "pan_from_tilt": self._pan_from_tilt,
            "tilt_from_pan": self._tilt_from_pan,
            "neck_lever_ratio": float(self._neck.lever_ratio),
            "neck_offset": [float(o) for o in self._neck.horn_offset_deg],
        }

    def _bar(self, row: int, x: float) -> float:
        """Four-bar `row` (left pan, left tilt, right pan, right tilt) at input x, from the table."""
        pos = (min(max(x, -self.SPAN_DEG), self.SPAN_DEG - self.STEP_DEG) + self.SPAN_DEG) * (1 / self.STEP_DEG)
        i = int(pos)
        table = self._rows[row]
        lo = table[i]
        return lo + (table[i + 1] - lo) * (pos - i)
