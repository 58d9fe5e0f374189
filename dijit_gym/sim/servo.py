"""Hobby-servo model: datasheet figures, the MuJoCo actuator they imply, and the servo electronics.

The servo output shaft is simulated by MuJoCo as a rotor with a `<position>` actuator: torque is
capped at the stall torque, and joint damping = stall torque / no-load speed makes the torque fall
linearly with speed, so a saturated servo runs at its no-load speed (a DC motor's torque-speed
line). What MuJoCo cannot express is modelled here and in `tick_loop` (once per 60 Hz tick):
- the command is an integer degree, sent as a PCA9685 pulse (12 bit at 60 Hz: 4.07 us a count);
- deadband: the servo stops driving as soon as its error is inside half the deadband, so it comes
  to rest short of the target on the side it came from, and ignores changes smaller than that;
- repeatability: the potentiometer reads the shaft with an error drawn for each new pulse;
- the play between shaft and camera frame (`linkage.ServoPlay`), whose edges move with each pulse.
`SERVOS` is the project's one servo table: the hardware bridge derives its per-tick step cap
from these no-load speeds too.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dijit_gym.sim.linkage import ServoPlay

PWM_HZ = 60.0  # paper: the Teensy drives the PWM servo driver at 60 Hz
PWM_COUNTS = 4096  # PCA9685: 12-bit counter per PWM period (NXP PCA9685 datasheet)
PULSE_CENTRE_US = 1500.0  # standard RC servo centre pulse
US_PER_DEG = 1000.0 / 90.0  # 500-2500 us over 180 deg (typical hobby servo; estimate)
COUNT_US = 1e6 / PWM_HZ / PWM_COUNTS


@dataclasses.dataclass(frozen=True)
class ServoDatasheet:
    """Figures at the supply voltage the head runs them at (4.8 V assumed, estimate)."""

    name: str
    stall_torque_nm: float
    no_load_speed_dps: float
    deadband_us: float
    time_constant_s: float  # rotor + reflected load inertia / damping (estimate)
    saturation_error_deg: float  # error at which the drive saturates (estimate)
    source: str

    @property
    def deadband_deg(self) -> float:
        return self.deadband_us / US_PER_DEG

    def actuator_gains(self) -> dict[str, float]:
        """MuJoCo parameters: joint damping and armature, actuator kp, kv and force limit."""
        omega = np.radians(self.no_load_speed_dps)
        damping = self.stall_torque_nm / omega
        armature = self.time_constant_s * damping
        kp = self.stall_torque_nm / np.radians(self.saturation_error_deg)
        kv = max(0.0, 2 * 0.8 * np.sqrt(kp * armature) - damping)  # damping ratio 0.8 overall
        return {"damping": damping, "armature": armature, "kp": kp, "kv": kv, "force": self.stall_torque_nm}


KGF_CM = 0.0980665  # N m per kgf cm
SERVOS: dict[str, ServoDatasheet] = {
    "MG90S": ServoDatasheet(
        "MG90S",
        1.8 * KGF_CM,
        60 / 0.10,
        5.0,
        0.004,
        4.0,
        "TowerPro MG90S datasheet: 1.8 kgf cm, 0.1 s/60 deg at 4.8 V, 5 us deadband; "
        "600 deg/s matches the paper's saccade speed",
    ),
    "HS-422": ServoDatasheet(
        "HS-422",
        3.3 * KGF_CM,
        60 / 0.21,
        8.0,
        0.015,
        4.0,
        "Hitec HS-422 datasheet: 3.3 kgf cm, 0.21 s/60 deg at 4.8 V, 8 us deadband",
    ),
    "20kg": ServoDatasheet(
        "20kg",
        18.0 * KGF_CM,
        60 / 0.16,
        3.0,
        0.02,
        4.0,
        "paper: '20 kg DC4.8-6.8V servo'; figures of a DS3218-class servo at 5 V "
        "(18 kgf cm, 0.16 s/60 deg, 3 us deadband): estimate",
    ),
}


def pulse_quantised_deg(values: np.ndarray) -> np.ndarray:
    """The angle a servo is actually asked for: integer degrees through 12-bit PWM counts."""
    pulse = PULSE_CENTRE_US + np.asarray(values, dtype=np.float64) * US_PER_DEG
    counts = np.rint(pulse / COUNT_US)
    return (counts * COUNT_US - PULSE_CENTRE_US) / US_PER_DEG


_TABLE_LO, _TABLE_HI = -180, 180
_PULSE_RAD_TABLE = np.radians(pulse_quantised_deg(np.arange(_TABLE_LO, _TABLE_HI + 1)))


def pulse_quantised_rad(values: np.ndarray) -> np.ndarray:
    """`pulse_quantised_deg` in radians, by table, for integer values within +/-180."""
    return _PULSE_RAD_TABLE[np.asarray(values) - _TABLE_LO]


TRACK_GRID_DEG = np.arange(-100.0, 101.0)  # where a potentiometer track's error is tabulated


def track_reading_error(table: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Each servo's track error (rad) at its angle, linear between the tabulated degrees."""
    rows = np.asarray(table, dtype=np.float64).tolist()
    return np.array([_table_at(row, a) for row, a in zip(rows, np.asarray(angle_rad).tolist(), strict=True)])


def _table_at(row: list[float], angle_rad: float) -> float:
    """One servo's row of a per-degree table (its track error, its overshoot factor) at one angle:
    `np.interp` over TRACK_GRID_DEG bit for bit, in plain floats
    (it runs for every servo of every new pulse). On this grid of whole degrees the segment is
    floor(deg) and its run exactly 1 (tests/test_servos.py checks the bits)."""
    deg = min(max(math.degrees(angle_rad), _TRACK_LO), _TRACK_HI)
    left = math.floor(deg)
    j = left - _TRACK_LO_INT
    if deg == left:  # on a node (the grid's ends included): its value, as np.interp
        return row[j]
    return (row[j + 1] - row[j]) * (deg - left) + row[j]


_TRACK_LO, _TRACK_HI = float(TRACK_GRID_DEG[0]), float(TRACK_GRID_DEG[-1])
_TRACK_LO_INT = int(TRACK_GRID_DEG[0])


class ServoElectronics:
    """Per-servo controller state for a bank of servos: the pulse, deadband and potentiometer.

    The servo compares the pulse with its potentiometer, which reads the shaft with an error
    drawn afresh for every new target (wiper noise and track resolution: the servo's
    repeatability). The per-tick drive logic is `tick_loop.drive_targets`. Arrays are updated in
    place (the tick loop holds their addresses). Unit-agnostic: give every angle in one unit.
    """

    def __init__(
        self,
        deadband: np.ndarray,
        repeatability: np.ndarray,
        rng: np.random.Generator,
        play: ServoPlay | None = None,
        overshoot: np.ndarray | None = None,
        track_error: np.ndarray | None = None,
        breakaway: np.ndarray | None = None,
        overshoot_scale: np.ndarray | None = None,
    ):
        """play: the output's play, whose edges follow each new pulse (default: no play).
        overshoot: share of each move by which the shaft comes to rest beyond its pulse (default 0).
        track_error: (servos, TRACK_POINTS) potentiometer track error at every degree of
        TRACK_GRID_DEG, interpolated in between: a repeatable reading error of each position.
        breakaway: from rest, a servo starts only for a change of its target larger than this
        (static friction: the drive of a small error cannot break the gear train loose).
        overshoot_scale: (servos, TRACK_POINTS) factor on the overshoot share at each degree of
        TRACK_GRID_DEG the pulse asks for, interpolated in between (friction that varies along the
        travel; default: 1 everywhere)."""
        self.half_band = np.array(deadband, dtype=np.float64) / 2
        self.overshoot = np.zeros_like(self.half_band) if overshoot is None else np.array(overshoot, dtype=np.float64)
        self.track_error = None if track_error is None or not np.any(track_error) else np.asarray(track_error)
        self.breakaway = np.zeros_like(self.half_band) if breakaway is None else np.array(breakaway, dtype=np.float64)
        self.play = play if play is not None else ServoPlay(np.zeros_like(self.half_band))
        self.repeatability = np.array(repeatability, dtype=np.float64)
        self.limit = self.half_band + 1e-12
        # The load effects as plain floats for plan_pulse, None where a build has none (then
        # they are skipped, so that builds without them keep their bits).
        self._overshoot = self.overshoot.tolist() if self.overshoot.any() else None
        self._breakaway = self.breakaway.tolist() if self.breakaway.any() else None
        varies = overshoot_scale is not None and np.any(np.asarray(overshoot_scale) != 1.0)
        self._overshoot_rows = np.asarray(overshoot_scale, dtype=np.float64).tolist() if varies else None
        self._track_rows = None if self.track_error is None else self.track_error.astype(np.float64).tolist()
        self.pulse = np.zeros_like(self.half_band)
        self.pot_error = np.zeros_like(self.half_band)
        self.drive_target = np.zeros_like(self.half_band)
        self.reset(self.pulse, rng)

    def reset(self, shaft: np.ndarray, rng: np.random.Generator) -> None:
        """At rest at `shaft`, asked for where it is, with a perfect potentiometer reading."""
        self.rng = rng
        self.drive_target[:] = shaft
        self.pulse[:] = shaft
        self.pot_error[:] = 0.0
        self.play.reset()

    def set_pulse(self, pulse_target: np.ndarray) -> None:
        """A new pulse; servos whose target changed draw a new potentiometer error."""
        self.pulse[:], self.pot_error[:] = self.plan_pulse(pulse_target)
        self.play.commit()

    def plan_pulse(self, pulse_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pulse, potentiometer error) that `set_pulse` would give, drawing the new errors now
        but leaving the servos as they are (for a command on its way). The play's edges for this
        move are planned too (`play.next_lo`, `play.next_hi`).

        Per servo in plain floats (nine servos: far cheaper than numpy's per-call overhead), the
        same IEEE operations in the same order as the array form they replaced."""
        self.play.plan(self.pulse, pulse_target)
        target, pulse = pulse_target.tolist(), self.pulse.tolist()
        if target == pulse:
            return pulse_target, self.pot_error.copy()
        pot = self.pot_error.tolist()
        # One draw for every servo whenever any target changed (the stream depends on it).
        draw = (self.rng.normal(0.0, 1.0, len(target)) * self.repeatability).tolist()
        overshoot, breakaway, track = self._overshoot, self._breakaway, self._track_rows
        scale = self._overshoot_rows
        for i, (t, p) in enumerate(zip(target, pulse)):
            if t == p:
                continue  # no new pulse: the old potentiometer error stays
            d = draw[i]
            if overshoot is not None:
                share = overshoot[i] if scale is None else overshoot[i] * _table_at(scale[i], t)
                d = d - share * (t - p)
            if track is not None:
                d = d + _table_at(track[i], t)
            if breakaway is not None:
                # Too small a change of target to start: the servo keeps driving to where it was.
                resting = p - pot[i]
                if abs((t - d) - resting) <= breakaway[i]:
                    d = t - resting
            pot[i] = d
        return pulse_target, np.array(pot)
