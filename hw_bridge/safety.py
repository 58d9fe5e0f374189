"""Motor-command safety, in one place: every command to the real head passes `MotorSafety.check`.

It rejects what cannot be made safe (NaN, infinities, values beyond the wire's int16, wrong
shape or types, non-integers), clamps to the limits, caps the change per 60 Hz tick, logs every
clamp and returns what will actually be sent.
The same limits go to the firmware (SET_LIMITS), which enforces them again on the device.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import numbers

import numpy as np

from dijit_gym.head import MOTOR_HI, MOTOR_LO, MOTOR_NAMES, MOTORS, N_MOTORS, TICK_HZ
from hw_bridge.errors import UnsafeCommandError

log = logging.getLogger("hw_bridge.safety")

WIRE_MAX = 32767  # SET_TARGETS carries int16 servo degrees
# The command may lead the servo by at most this many ticks of its fastest travel: faster than the
# servo can follow (so a saccade is not slowed), but never a jump across the whole range.
STEP_LEAD_TICKS = 3


@functools.cache
def default_max_step() -> tuple[int, ...]:
    """Per-tick change cap per motor: STEP_LEAD_TICKS ticks of the servo's no-load travel, from
    the simulator's servo table (MG90S: 30 deg, HS-422: 15 deg, 20 kg: 19 deg). Imported here,
    not at module level, so `import hw_bridge` does not load the MuJoCo twin."""
    from dijit_gym.sim.servo import SERVOS

    return tuple(math.ceil(STEP_LEAD_TICKS * SERVOS[m.servo].no_load_speed_dps / TICK_HZ) for m in MOTORS)


@dataclasses.dataclass(frozen=True)
class SafetyLimits:
    """Limits the host enforces and sends to the device. They may narrow the model's, never widen."""

    lo: tuple[int, ...] = tuple(int(v) for v in MOTOR_LO)
    hi: tuple[int, ...] = tuple(int(v) for v in MOTOR_HI)
    max_step: tuple[int, ...] = dataclasses.field(default_factory=default_max_step)

    def __post_init__(self):
        for name in ("lo", "hi", "max_step"):
            values = tuple(int(v) for v in getattr(self, name))
            if len(values) != N_MOTORS:
                raise ValueError(f"{name} needs {N_MOTORS} values (one per motor {MOTOR_NAMES}), got {len(values)}")
            object.__setattr__(self, name, values)
        for i, name in enumerate(MOTOR_NAMES):
            if not MOTOR_LO[i] <= self.lo[i] <= self.hi[i] <= MOTOR_HI[i]:
                raise ValueError(
                    f"limits of {name} [{self.lo[i]}, {self.hi[i]}] must lie within the model's "
                    f"[{MOTOR_LO[i]}, {MOTOR_HI[i]}]"
                )
            if not 1 <= self.max_step[i] <= 255:
                raise ValueError(f"max_step of {name} must be 1..255 deg per tick, got {self.max_step[i]}")

    @property
    def lo_array(self) -> np.ndarray:
        return np.array(self.lo, dtype=np.int64)

    @property
    def hi_array(self) -> np.ndarray:
        return np.array(self.hi, dtype=np.int64)


@dataclasses.dataclass(frozen=True)
class SafetyEvent:
    """One motor value changed by the safety layer; reason is "limit" or "step"."""

    motor: str
    requested: int
    sent: int
    reason: str


@dataclasses.dataclass(frozen=True)
class SafetyDecision:
    target: np.ndarray  # the request clamped to the limits: where the motors will end up
    sent: np.ndarray  # what goes to the device this tick (target, change capped)
    events: tuple[SafetyEvent, ...]

    @property
    def clamped(self) -> bool:
        return bool(self.events)

    @property
    def reached(self) -> bool:
        """True when this tick's command is the target (no step cap left to run)."""
        return bool(np.array_equal(self.target, self.sent))


class MotorSafety:
    """Checks commands against `SafetyLimits`; counts and logs what it changes or refuses."""

    def __init__(self, limits: SafetyLimits | None = None):
        self.limits = limits or SafetyLimits()
        self._lo, self._hi = self.limits.lo_array, self.limits.hi_array
        self._step = np.array(self.limits.max_step, dtype=np.int64)
        self.clamp_count = 0  # motor values clamped to a limit
        self.step_count = 0  # motor values held back by the step cap
        self.rejected_count = 0  # commands refused outright

    def validate(self, values) -> np.ndarray:
        """Nine integral real numbers within the wire's int16 range, as int64; else
        UnsafeCommandError and nothing is sent. Refused: text, bytes, complex, bool, None;
        NaN and infinities; values beyond +/-32767 (1e300, 2**63: garbage, not a far target, so
        they never move a servo, not even to a limit); non-integers. Values between the limits
        and +/-32767 are clamped by `clamp`."""
        try:
            arr = self._as_float_array(values)
        except UnsafeCommandError:
            self.rejected_count += 1
            raise
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            self.rejected_count += 1
            raise UnsafeCommandError(f"motor {MOTOR_NAMES[bad[0]]} is {arr[bad[0]]}: command refused, nothing sent")
        bad = np.flatnonzero(np.abs(arr) > WIRE_MAX)
        if bad.size:
            self.rejected_count += 1
            raise UnsafeCommandError(
                f"motor {MOTOR_NAMES[bad[0]]} is {arr[bad[0]]:g}, beyond the wire's +/-{WIRE_MAX}: "
                "command refused, nothing sent"
            )
        rounded = np.rint(arr)
        if not np.array_equal(rounded, arr):
            self.rejected_count += 1
            raise UnsafeCommandError(f"motor values are integers (servo degrees); got {arr.tolist()}")
        return rounded.astype(np.int64)  # exact: every value is an integer within +/-32767

    @staticmethod
    def _as_float_array(values) -> np.ndarray:
        """The command as float64, checking types first: numpy's own conversion would take "5"."""
        allowed = f"{N_MOTORS} real numbers (int or float, not bool), one per motor"
        if isinstance(values, (str, bytes)):
            raise UnsafeCommandError(f"motor command must be {allowed}; got {values!r}")
        try:
            arr = np.asarray(values)
        except (TypeError, ValueError) as exc:
            raise UnsafeCommandError(f"motor command must be {allowed}; got {values!r}") from exc
        if arr.shape != (N_MOTORS,):
            raise UnsafeCommandError(
                f"motor command must have shape ({N_MOTORS},), one value per motor {MOTOR_NAMES}; got {arr.shape}"
            )
        if isinstance(values, np.ndarray) and values.dtype.kind in "iuf":
            return values.astype(np.float64)
        if arr.dtype.kind not in "iufO":  # text, bytes, complex, bool, dates
            kind = {"U": "text", "S": "bytes", "c": "complex", "b": "bool"}.get(arr.dtype.kind, arr.dtype.name)
            raise UnsafeCommandError(f"motor command must be {allowed}; got {kind} values {values!r}")
        out = np.empty(N_MOTORS, dtype=np.float64)
        for i, v in enumerate(values):  # also catches a bool or text mixed into a list of numbers
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
                raise UnsafeCommandError(
                    f"motor {MOTOR_NAMES[i]} is {v!r} ({type(v).__name__}): motor command must be {allowed}"
                )
            try:
                out[i] = float(v)
            except OverflowError:  # an int beyond float64: beyond the wire as well
                out[i] = np.finfo(np.float64).max * (1 if v > 0 else -1)
        return out

    def clamp(self, values) -> tuple[np.ndarray, list[SafetyEvent]]:
        """Validated values clamped to the limits, with one event per clamped motor."""
        req = self.validate(values)
        target = np.clip(req, self._lo, self._hi)
        events = [
            SafetyEvent(MOTOR_NAMES[i], int(req[i]), int(target[i]), "limit") for i in np.flatnonzero(target != req)
        ]
        return target, events

    def check(self, values, previous) -> SafetyDecision:
        """What to send this tick for a request, given the values sent last tick."""
        target, events = self.clamp(values)
        prev = np.asarray(previous, dtype=np.int64)
        sent = prev + np.clip(target - prev, -self._step, self._step)
        events += [
            SafetyEvent(MOTOR_NAMES[i], int(target[i]), int(sent[i]), "step") for i in np.flatnonzero(sent != target)
        ]
        self._record(events)
        return SafetyDecision(target, sent, tuple(events))

    def _record(self, events: list[SafetyEvent]) -> None:
        for e in events:
            if e.reason == "limit":
                self.clamp_count += 1
                log.warning("clamped %s %d -> %d (limit)", e.motor, e.requested, e.sent)
            else:
                self.step_count += 1
                log.info("step cap: %s towards %d, sent %d this tick", e.motor, e.requested, e.sent)
