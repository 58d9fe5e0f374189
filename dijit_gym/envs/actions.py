"""Map the env's normalised actions in [-1, 1] to integer motor values and back.

`absolute`: -1..1 spans each motor's whole range. `relative`: -1..1 spans +/- max_delta_deg
around the current command (a saccade amplitude). Either way the result is rounded to the servos'
1 deg resolution and clipped to the motor limits.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dijit_gym.envs.validation import check_real
from dijit_gym.head import MOTOR_HI, MOTOR_LO, MOTOR_NAMES

ACTION_MODES = ("absolute", "relative")
# A relative step wider than the widest motor's whole travel means nothing.
MAX_DELTA_LIMIT_DEG = float(np.max(MOTOR_HI - MOTOR_LO))
_LO, _HI = MOTOR_LO.astype(float).tolist(), MOTOR_HI.astype(float).tolist()


def check_max_delta_deg(value) -> float:
    """The relative action scale: a finite number of degrees in (0, MAX_DELTA_LIMIT_DEG]."""
    return check_real("max_delta_deg", value, 0.0, MAX_DELTA_LIMIT_DEG, lo_open=True)


@dataclasses.dataclass(frozen=True)
class MotorActionMapping:
    """Which motors an action drives, and how; the same mapping for every policy."""

    motors: tuple[int, ...]  # indices into the 9-motor vector, in action order
    mode: str = "relative"
    max_delta_deg: float = 30.0

    def __post_init__(self):
        if self.mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.mode!r}")
        check_max_delta_deg(self.max_delta_deg)
        idx = np.array(self.motors, dtype=np.intp)
        lo, hi = MOTOR_LO[idx].astype(float), MOTOR_HI[idx].astype(float)
        object.__setattr__(self, "_idx", idx)
        object.__setattr__(self, "_range_centre", (lo + hi) / 2)
        object.__setattr__(
            self, "_scale", (hi - lo) / 2 if self.mode == "absolute" else np.full(len(idx), float(self.max_delta_deg))
        )

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(MOTOR_NAMES[i] for i in self.motors)

    def _centre(self, current: np.ndarray) -> np.ndarray:
        return self._range_centre if self.mode == "absolute" else current[self._idx].astype(float)

    def to_motor_values(self, action: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Action (already validated, in [-1, 1]) -> full 9-motor integer command.

        Clipped to the motor limits before the conversion to integers (a huge float would wrap);
        a NaN or infinite target raises ValueError instead of reaching the motors. (Plain floats,
        as numpy would compute them: round() rounds half to even, as np.rint.)"""
        out = np.asarray(current).tolist()
        centre = self._range_centre.tolist() if self.mode == "absolute" else [float(out[i]) for i in self.motors]
        scale = self._scale.tolist()
        target = [c + k * a for c, k, a in zip(centre, scale, np.asarray(action, dtype=np.float64).tolist())]
        if not all(math.isfinite(t) for t in target):
            raise ValueError(f"non-finite motor targets {target}; actions must be finite numbers")
        for i, t in zip(self.motors, target):
            out[i] = round(min(max(t, _LO[i]), _HI[i]))
        return np.array(out, dtype=np.int64)

    def to_action(self, values: np.ndarray, current: np.ndarray) -> np.ndarray:
        """The action that commands `values` (9 motors), clipped to [-1, 1]."""
        a = (np.asarray(values, dtype=float)[self._idx] - self._centre(current)) / self._scale
        return np.clip(a, -1.0, 1.0).astype(np.float32)
