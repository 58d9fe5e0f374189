"""How a pursuit target moves: step-ramps and sinusoids along one image direction.

A trajectory is the target's angular offset from straight ahead of the eyes (deg, along image
direction `direction_deg`: 0 = right, 90 = up) as a function of time, at a fixed distance.

- `step_ramp` (Rashbass's step-ramp): the target sits straight ahead until `onset_s`, then steps
  back by half its sweep and moves at `speed_deg_s` through the centre to the other end of the
  sweep, where it stops. The step against the ramp is Rashbass's (1961); the sweep is capped at
  `MAX_SWEEP_DEG` so the target stays where the calibration board at 0.7 m reaches (estimate).
- `sinusoid`: `amplitude_deg * sin(2 pi frequency_hz t)`, starting straight ahead.

`steady(t)`: the span a pursuit gain is measured over: the ramp from `RAMP_SETTLE_S` after its
start to its end; the sinusoid from `SINE_SETTLE_S` on.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

KINDS = ("step_ramp", "sinusoid")
MAX_SWEEP_DEG = 24.0  # estimate: +/-12 deg about the centre, inside the calibrated +/-20 x 15 deg region
ONSET_S = (0.5, 1.0)  # estimate: when the step comes, drawn uniformly (a half second of fixation first)
RAMP_SETTLE_S = 0.3  # estimate: pursuit initiation; the gain is measured after it
SINE_SETTLE_S = 0.5  # estimate: the first half second of a sinusoid is left out of the gain


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """One episode's target motion (see the module docstring); angles in deg, times in s."""

    kind: str
    direction_deg: float
    depth_m: float
    duration_s: float
    speed_deg_s: float = 0.0
    onset_s: float = 0.0
    frequency_hz: float = 0.0
    amplitude_deg: float = 0.0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"trajectory kind must be one of {KINDS}, got {self.kind!r}")

    @property
    def sweep_deg(self) -> float:
        """Step-ramp: the angle the ramp covers (the step is half of it)."""
        return min(self.speed_deg_s * max(self.duration_s - self.onset_s, 0.0), MAX_SWEEP_DEG)

    @property
    def ramp_end_s(self) -> float:
        return self.onset_s + (self.sweep_deg / self.speed_deg_s if self.speed_deg_s > 0 else 0.0)

    def offset_deg(self, t: float) -> float:
        """The target's signed offset along `direction_deg` at time t."""
        if self.kind == "sinusoid":
            return self.amplitude_deg * math.sin(2 * math.pi * self.frequency_hz * t)
        if t < self.onset_s:
            return 0.0
        half = self.sweep_deg / 2
        return min(-half + self.speed_deg_s * (t - self.onset_s), half)

    def steady(self, t: float) -> bool:
        """Whether t lies in the span the pursuit gain is measured over."""
        if self.kind == "sinusoid":
            return t >= SINE_SETTLE_S
        return self.onset_s + RAMP_SETTLE_S <= t < self.ramp_end_s

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class TrajectoryRanges:
    """What `draw` samples from: which kinds, and each parameter's (lo, hi)."""

    kind: str = "mixed"  # "mixed": either kind, equally likely
    speed_deg_s: tuple[float, float] = (5.0, 40.0)
    frequency_hz: tuple[float, float] = (0.2, 1.0)
    amplitude_deg: tuple[float, float] = (3.0, 15.0)
    depth_m: tuple[float, float] = (0.6, 2.0)

    def draw(self, rng: np.random.Generator, duration_s: float, fixed: dict | None = None) -> Trajectory:
        """A trajectory with every parameter not in `fixed` drawn uniformly from its range.

        The draws are made in one order whatever `fixed` holds, so a seed gives the same
        remaining parameters with or without a fixed one."""
        fixed = fixed or {}
        u = rng.random(7).tolist()
        kinds = KINDS if self.kind == "mixed" else (self.kind,)
        drawn = {
            "kind": kinds[min(int(u[0] * len(kinds)), len(kinds) - 1)],
            "direction_deg": 360.0 * u[1],
            "depth_m": _between(self.depth_m, u[2]),
            "speed_deg_s": _between(self.speed_deg_s, u[3]),
            "onset_s": _between(ONSET_S, u[4]),
            "frequency_hz": _between(self.frequency_hz, u[5]),
            "amplitude_deg": _between(self.amplitude_deg, u[6]),
        }
        drawn.update(fixed)
        if drawn["kind"] == "step_ramp":
            drawn["frequency_hz"] = drawn["amplitude_deg"] = 0.0
        else:
            drawn["speed_deg_s"] = drawn["onset_s"] = 0.0
        return Trajectory(duration_s=duration_s, **drawn)


def _between(bounds: tuple[float, float], u: float) -> float:
    lo, hi = bounds
    return float(lo + u * (hi - lo))
