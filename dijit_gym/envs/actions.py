"""Map the env's normalised actions in [-1, 1] to integer motor values and back.

`absolute`: -1..1 spans each motor's whole range. `relative`: -1..1 spans +/- max_delta_deg
around the current command (a saccade amplitude). Either way the result is rounded to the servos'
1 deg resolution and clipped to the motor limits.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dijit_gym.head import MOTOR_HI, MOTOR_LO, MOTOR_NAMES

ACTION_MODES = ("absolute", "relative")


@dataclasses.dataclass(frozen=True)
class MotorActionMapping:
    """Which motors an action drives, and how; the same mapping for every policy."""

    motors: tuple[int, ...]  # indices into the 9-motor vector, in action order
    mode: str = "relative"
    max_delta_deg: float = 30.0

    def __post_init__(self):
        if self.mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.mode!r}")
        if not self.max_delta_deg > 0:
            raise ValueError(f"max_delta_deg must be positive, got {self.max_delta_deg!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(MOTOR_NAMES[i] for i in self.motors)

    def _centre_and_scale(self, current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = list(self.motors)
        if self.mode == "absolute":
            lo, hi = MOTOR_LO[idx].astype(float), MOTOR_HI[idx].astype(float)
            return (lo + hi) / 2, (hi - lo) / 2
        return current[idx].astype(float), np.full(len(idx), float(self.max_delta_deg))

    def to_motor_values(self, action: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Action (already validated, in [-1, 1]) -> full 9-motor integer command."""
        centre, scale = self._centre_and_scale(current)
        out = np.asarray(current, dtype=np.int64).copy()
        out[list(self.motors)] = np.rint(centre + scale * np.asarray(action, dtype=float)).astype(np.int64)
        return np.minimum(np.maximum(out, MOTOR_LO), MOTOR_HI)

    def to_action(self, values: np.ndarray, current: np.ndarray) -> np.ndarray:
        """The action that commands `values` (9 motors), clipped to [-1, 1]."""
        centre, scale = self._centre_and_scale(current)
        a = (np.asarray(values, dtype=float)[list(self.motors)] - centre) / scale
        return np.clip(a, -1.0, 1.0).astype(np.float32)
