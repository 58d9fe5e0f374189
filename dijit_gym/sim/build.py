"""One physical DIJIT unit: its design geometry plus the manufacturing deviations of that build.

The paper recalibrates after every reassembly: a calibration belongs to one build. A
`BuildParams` is drawn from a `build_seed` (design + random deviations) or is the nominal ideal
head (`BuildParams.nominal()`): parallelogram linkages, aligned axes, optical centres on the
rotation axes, principal point at the image centre, no deadband or backlash. The servos keep
their speed and torque limits and the 1 deg motor resolution in every build.

Every number here is an estimate awaiting identification on the real head unless it says
otherwise: the paper gives no link lengths, tolerances or servo play.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json

import numpy as np

from dijit_gym.camera_model import NO_DISTORTION, check_distortion
from dijit_gym.head import CAMERAS, MOTORS, N_MOTORS
from dijit_gym.sim.linkage import EyeLinkage, FourBar, NeckLinkage
from dijit_gym.sim.servo import SERVOS, TRACK_GRID_DEG

# ---- design (estimates) -------------------------------------------------------------------
# Servo horn (12 mm) shorter than the frame's attachment arm (17 mm, the radius of the
# circular camera frame): the linkage gears the camera down by about 0.7, and the arms' phase
# makes it asymmetric (estimates).
DESIGN_PAN = FourBar(r_in=0.012, r_out=0.017, coupler=0.0305, ground=0.030, phase_deg=98.0)
DESIGN_TILT = FourBar(r_in=0.012, r_out=0.0168, coupler=0.031, ground=0.030, phase_deg=100.0)
# The pan link rides on the frame's rim, so tilting drags pan and panning drags tilt (estimate).
DESIGN_PAN_FROM_TILT = 0.08
DESIGN_TILT_FROM_PAN = -0.06
# The lens sits in front of the gimbal centre: optical centre 12 mm ahead, 2 mm up (estimate;
# the paper: "the camera does not rotate about its optical centre").
DESIGN_OPTICAL_OFFSET_M = (0.012, 0.0, 0.002)
# Play, degrees of servo output (estimates): an MG90S gear train and the pin clearances of the
# printed links (0.1 mm on a 12 mm horn is 0.5 deg a pin) give of the order of a degree. Pan's
# 0.6 deg is fitted, not measured: twin version 0 gave it 1.8 deg, standing in for the pan/tilt
# asymmetry that the tilt preload (LOAD_EFFECT_RANGES) now gives and for the amplitude-dependent
# error that the overshoot now gives; with those on, 0.6 deg fits the paper's small-saccade error
# (< 6 deg bin: 1.00 / 0.92 deg), where 1.0 deg left the twin's at 1.2 (benchmarks/shape_targets.py
# on builds 0 and 3).
DESIGN_BACKLASH_DEG = {"pan": 0.6, "tilt": 0.7, "roll": 0.7, "neck": 1.0}

# ---- manufacturing spread, one standard deviation (estimates) -----------------------------
LINK_LENGTH_SD_M = 0.0001  # PA6-CF printed links and pin holes
LINK_PHASE_SD_DEG = 1.5
HORN_OFFSET_SD_DEG = 1.0  # residual after trimming the spline position at assembly
AXIS_TILT_SD_DEG = 1.0  # a joint axis off its design direction
# Camera body rotated in its circular frame: about x (torsion, screwed into a round seat, so the
# largest), y, z (deg).
CAMERA_MOUNT_SD_DEG = (2.5, 1.0, 1.0)
OPTICAL_OFFSET_SD_M = 0.001
PRINCIPAL_SD_SENSOR_PX = 25.0  # principal point off the sensor centre, full-resolution pixels
COUPLING_SD = 0.01
# Hobby servos return to a commanded angle only to a few tenths of a degree (carbon-track
# potentiometer noise and resolution); drawn afresh for every new target (estimate). Twin version 0
# gave every servo 0.35 deg, which alone made the home and landing SDs 2-3x the paper's (home SD
# across repeats 0.30 / 0.16 deg horizontally, vertical SDs 0.07-0.21 deg): with the repeatable
# track error and the tilt preload of LOAD_EFFECT_RANGES carrying the rest, the per-move scatter
# left is ~0.15 deg, tilt's half of it (the preloaded tilt stops at the same point of its deadband).
SERVO_REPEATABILITY_DEG = {"pan": 0.15, "tilt": 0.07, "roll": 0.15, "neck": 0.15}
REPEATABILITY_SPREAD = 0.25
DEADBAND_SPREAD = 0.1  # unit-to-unit, fraction of the datasheet deadband
BACKLASH_SPREAD = 0.25
# Lens distortion (OpenCV's k1, k2, p1, p2, k3; k3 = 0), drawn uniformly within these ranges per
# eye (twin version 1 on). Ranges, estimates (no datasheet
# figure at hand for the Varioptic C-S-25H0-096 9.6 mm liquid-lens module on the 1/1.8" IMX178):
# a fixed 9-10 mm lens on that sensor covers a ~42 x 29 deg field (half-diagonal 25 deg, r = 0.47
# in normalised coordinates), where such M12/C-mount lenses show 1-4 % barrel distortion at the
# corner; 1-4 % at r = 0.47 is k1 of -0.05 to -0.18 alone, k2 taking part of it back, so |k1| of a
# few hundredths to a tenth (barrel or, with the liquid lens's optical power, slight pincushion);
# decentring of the liquid cell and the lens in its mount gives tangential terms of about 1e-3.
DISTORTION_RANGE = {"k1": (-0.12, 0.04), "k2": (-0.02, 0.05), "p1": (-0.002, 0.002), "p2": (-0.002, 0.002)}
# The strongest lenses of that range (every corner of the range, k3 = 0): what the rendering margin
# is checked against (tests/test_lens.py).
STRONGEST_DISTORTIONS = tuple(
    (k1, k2, p1, p2, 0.0)
    for k1 in DISTORTION_RANGE["k1"]
    for k2 in DISTORTION_RANGE["k2"]
    for p1 in DISTORTION_RANGE["p1"]
    for p2 in DISTORTION_RANGE["p2"]
)


# Load effects: how the landing depends on the move and the load, drawn uniformly within these
# ranges per motor (twin version 1 on). Ranges per motor kind, all estimates (the paper gives no
# servo figures): centred on the combination that came closest to the paper's error shape
# (benchmarks/shape_targets.py), each as wide as that fit leaves room for.
# - preload, tilt 0.5-0.9 (share of the play a steady load holds closed, signed by the flank it loads; in
#   linkage.ServoPlay): the camera (~50 g with lens and frame, estimate) has its centre of mass
#   ~10 mm ahead of the tilt axis (DESIGN_OPTICAL_OFFSET_M): ~5 mN m of gravity torque on the tilt
#   servo, of the order of the printed pivots' friction, so it holds part to all of the tilt play
#   closed and tilt lands the same way from either side. Pan's axis is vertical and roll is
#   balanced: no steady load.
# - overtravel (share of each move by which the frame's inertia carries the output ahead of the
#   pushing flank, within the play; ServoPlay): the horn stops within a tick from 600 deg/s while
#   the frame rides on pin clearances. It stays where it was thrown, so a corrective saccade
#   takes it out; it moves backlash error from one approach side to the other. Zero in drawn builds:
#   it lowered the error where the paper's is higher (supported, for variants and identification).
# - overshoot (share of each move by which the shaft rests beyond its pulse; negative: short of
#   it): a landing error proportional to the move, repeatable per unit and direction, which the
#   next (small) move does not repeat, so a corrective saccade cannot remove it: the controller
#   plans from the calibrated view of the state it landed in, not from where it landed. Its
#   cause on an MG90S under the camera's load is not identified (elastic wind-up of gears and
#   printed links held by pivot friction, or the drive cut on entering the deadband at a speed
#   that grows with the move); pan -0.09 to -0.07 is an estimate fitted to the paper's error shape
#   (without it the twin's error is flat in amplitude: error_budget.py; twin version 2 drew -0.09
#   to -0.05, whose builds' mean, -0.07, left the > 12 deg bin of the left eye 1.21x the < 6 deg
#   bin's against the paper's 1.56 and the right eye's std/mean 0.56 against 0.59, over builds
#   0-2 and 100-102; -0.08 for every build met each of issue 10's shape targets there, and so does
#   this range: benchmarks/shape_targets.py); tilt -0.02 to 0
#   (twin version 1 had -0.05 to -0.01, which made the vertical error 0.59 deg against the paper's
#   0.40 / 0.49 mean vertical errors; the preloaded tilt lands the same way from either side).
# - track_sd_deg (carbon-track potentiometer: resistance not uniform along the track, so each
#   position reads off by its own repeatable amount, independent from degree to degree):
#   pan and tilt 0.1-0.2 deg (twin version 1: pan 0.18-0.32). Calibration absorbs it at its 5 deg
#   nodes only; a corrective saccade lands on another degree with another error; repeats of one
#   saccade land alike (tight repeatability).
# - breakaway_deg (static friction of the gear train and the loaded frame: from rest a servo
#   starts only for a change of target larger than this; once moving, the datasheet deadband
#   holds): 1.4-2.2 deg, above the 0.45 deg datasheet deadband (a one- or two-step corrective
#   saccade then often does not move the servo at all: without it the error after the
#   corrective saccade falls to 0.57 deg on build 0, the paper's being 0.93 / 0.95).
# - overshoot_cv (the overshoot's share depends on where the servo stops: the friction of the gear
#   mesh and the printed pivots varies along the travel): a factor of mean 1 on the share, drawn per
#   OVERSHOOT_KNOT_DEG of travel (gamma, this coefficient of variation; linear in between) once per
#   unit, so a saccade repeated to one target lands alike while saccades to different targets land
#   short by different shares; capped at OVERSHOOT_FACTOR_MAX (an uncapped gamma tail had some
#   stops lose most of the move). Pan 1.2-1.6 (twin version 2 on; zero in version 1): fitted to
#   the paper's error shape, its horizontal errors 1.03 +/- 0.88 / 0.92 +/- 0.69 deg (heavy-tailed:
#   std/mean of the 2-D error 0.74 / 0.59, where a share fixed per unit gave 0.49) while its
#   repeatability SDs stay small (a factor drawn afresh for every move, tried first, made the
#   landing SDs 2-3x the paper's). Tilt 0.
OVERSHOOT_KNOT_DEG = 4.0  # how far along the travel the friction changes (estimate: a few degrees)
OVERSHOOT_FACTOR_MAX = 3.0  # a stop never takes more than this times the unit's share (estimate)
LOAD_EFFECT_RANGES = {
    "preload": {"pan": (0.0, 0.0), "tilt": (0.5, 0.9), "roll": (0.0, 0.0), "neck": (0.0, 0.0)},
    "overtravel": {"pan": (0.0, 0.0), "tilt": (0.0, 0.0), "roll": (0.0, 0.0), "neck": (0.0, 0.0)},
    "overshoot": {"pan": (-0.09, -0.07), "tilt": (-0.02, 0.0), "roll": (0.0, 0.0), "neck": (0.0, 0.0)},
    "track_sd_deg": {"pan": (0.1, 0.2), "tilt": (0.1, 0.2), "roll": (0.0, 0.0), "neck": (0.0, 0.0)},
    "breakaway_deg": {"pan": (1.4, 2.2), "tilt": (1.4, 2.2), "roll": (0.0, 0.0), "neck": (0.0, 0.0)},
    "overshoot_cv": {"pan": (1.2, 1.6), "tilt": (0.0, 0.0), "roll": (0.0, 0.0), "neck": (0.0, 0.0)},
}


def motor_kind(name: str) -> str:
    """'pan', 'tilt', 'roll' for an eye motor, 'neck' for a neck motor."""
    return name.split("_")[1] if name.startswith(CAMERAS) else "neck"


def per_motor(pan: float = 0.0, tilt: float = 0.0, roll: float = 0.0, neck: float = 0.0) -> tuple[float, ...]:
    """One value per motor kind, as a per-motor tuple in MOTORS order (for BuildParams fields)."""
    by_kind = {"pan": pan, "tilt": tilt, "roll": roll, "neck": neck}
    return tuple(float(by_kind[motor_kind(spec.name)]) for spec in MOTORS)


@dataclasses.dataclass(frozen=True)
class EyeBuild:
    linkage: EyeLinkage
    pan_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    tilt_axis: tuple[float, float, float] = (0.0, -1.0, 0.0)
    roll_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    camera_mount_euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # camera in its frame
    optical_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # optical centre from gimbal
    principal_offset_sensor_px: tuple[float, float] = (0.0, 0.0)  # +x right, +y down
    distortion: tuple[float, float, float, float, float] = NO_DISTORTION  # OpenCV's k1, k2, p1, p2, k3

    def __post_init__(self):
        object.__setattr__(self, "distortion", check_distortion(self.distortion))


@dataclasses.dataclass(frozen=True)
class BuildParams:
    name: str
    eyes: dict  # camera name -> EyeBuild
    neck: NeckLinkage
    deadband_deg: tuple[float, ...]  # per motor, MOTORS order
    backlash_deg: tuple[float, ...]
    repeatability_deg: tuple[float, ...]  # 1-sigma potentiometer error of each servo
    # Load effects, per motor (see LOAD_EFFECT_RANGES; drawn per build; set them by hand with
    # dataclasses.replace and `per_motor`, e.g. replace(build, preload=per_motor(tilt=0.7))).
    preload: tuple[float, ...] = (0.0,) * N_MOTORS  # signed share of the play a steady load holds closed
    overtravel: tuple[float, ...] = (0.0,) * N_MOTORS  # share of each move the frame is thrown ahead
    overshoot: tuple[float, ...] = (0.0,) * N_MOTORS  # share of each move the shaft rests beyond its pulse
    track_sd_deg: tuple[float, ...] = (0.0,) * N_MOTORS  # potentiometer track error, 1 sigma per degree
    breakaway_deg: tuple[float, ...] = (0.0,) * N_MOTORS  # smallest change of target that starts a servo
    overshoot_cv: tuple[float, ...] = (0.0,) * N_MOTORS  # spread of the overshoot share along the travel
    # Tables measured on one unit (`dijit identify` from a sweep with two approaches), replacing the
    # drawn ones for their motors: (motor index, stops, overshoot factor, track error deg) entries.
    landing_tables: tuple = ()

    def __post_init__(self):
        if set(self.eyes) != set(CAMERAS):
            raise ValueError(f"a build needs eyes {CAMERAS}, got {sorted(self.eyes)}")
        for field in ("deadband_deg", "backlash_deg", "repeatability_deg"):
            v = getattr(self, field)
            if len(v) != N_MOTORS or min(v) < 0:
                raise ValueError(f"{field} needs {N_MOTORS} non-negative values, got {v}")
        for field, lo in (("preload", -1.0), ("overtravel", 0.0), ("overshoot", -1.0)):
            v = tuple(float(x) for x in getattr(self, field))
            if len(v) != N_MOTORS or not all(lo <= x <= 1.0 for x in v):
                raise ValueError(f"{field} needs {N_MOTORS} values in [{lo:g}, 1], got {getattr(self, field)}")
            object.__setattr__(self, field, v)
        for field, unit in (("track_sd_deg", " deg"), ("breakaway_deg", " deg"), ("overshoot_cv", "")):
            v = tuple(float(x) for x in getattr(self, field))
            if len(v) != N_MOTORS or not all(0.0 <= x <= 5.0 for x in v):
                raise ValueError(f"{field} needs {N_MOTORS} values in [0, 5]{unit}, got {getattr(self, field)}")
            object.__setattr__(self, field, v)
        object.__setattr__(self, "landing_tables", check_landing_tables(self.landing_tables))

    @property
    def is_ideal(self) -> bool:
        return self.name == "nominal"

    @functools.cached_property
    def build_id(self) -> str:
        """Stable identifier of this unit: its name and a digest of every parameter.

        A lens without distortion and load effects that are all zero are left out of the digest,
        so builds made before these existed keep their ids (and their calibration files stay theirs)."""
        params = dataclasses.asdict(self)
        for eye in params["eyes"].values():
            if tuple(eye["distortion"]) == NO_DISTORTION:
                del eye["distortion"]
        for field in (*LOAD_EFFECT_RANGES, "landing_tables"):
            if not any(params[field]):
                del params[field]
        canonical = json.dumps(_plain(params), sort_keys=True)
        digest = hashlib.sha256(canonical.encode()).hexdigest()[:10]
        return f"{self.name}-{digest}"

    def track_error_rad(self) -> np.ndarray:
        """(motors, len(TRACK_GRID_DEG)) potentiometer track errors, scaled by `track_sd_deg` (zeros
        where that is zero): one fixed draw per unit, from a digest of its linkages and optics, so
        variants of one unit that change only servo settings keep its potentiometers."""
        if not any(self.track_sd_deg):
            table = np.zeros((N_MOTORS, TRACK_GRID_DEG.size))
        else:
            rng = np.random.default_rng(self._unit_digest("track"))
            draw = rng.normal(0.0, 1.0, (N_MOTORS, TRACK_GRID_DEG.size))
            table = np.radians(draw * np.asarray(self.track_sd_deg)[:, None])
        for motor, stops, _, track_deg in self.landing_tables:
            # Measured at the stops; elsewhere their mean (the part common to every stop).
            row = np.full(TRACK_GRID_DEG.size, float(np.mean(track_deg)))
            row[np.searchsorted(TRACK_GRID_DEG, stops)] = track_deg
            table[motor] = np.radians(row)
        return table

    def overshoot_scale(self) -> np.ndarray:
        """(motors, len(TRACK_GRID_DEG)) factor on each motor's overshoot share at each degree it
        stops at: gamma draws of mean 1 and coefficient of variation `overshoot_cv`, capped at
        OVERSHOOT_FACTOR_MAX, at knots OVERSHOOT_KNOT_DEG apart, linear in between (ones where
        `overshoot_cv` is zero); one fixed draw per unit, from a digest of its linkages and optics."""
        scale = np.ones((N_MOTORS, TRACK_GRID_DEG.size))
        cv = np.asarray(self.overshoot_cv)
        if cv.any():
            rng = np.random.default_rng(self._unit_digest("overshoot"))
            knots = np.arange(TRACK_GRID_DEG[0], TRACK_GRID_DEG[-1] + OVERSHOOT_KNOT_DEG, OVERSHOOT_KNOT_DEG)
            for i in np.flatnonzero(cv):
                shape = 1.0 / cv[i] ** 2
                draw = np.minimum(rng.gamma(shape, 1.0 / shape, knots.size), OVERSHOOT_FACTOR_MAX)
                scale[i] = np.interp(TRACK_GRID_DEG, knots, draw)
        for motor, stops, factor, _ in self.landing_tables:
            scale[motor] = np.interp(TRACK_GRID_DEG, stops, factor)  # held beyond the end stops
        return scale

    def _unit_digest(self, salt: str) -> int:
        """A seed from this unit's linkages and optics (not its servo settings) and `salt`."""
        unit = {"eyes": dataclasses.asdict(self)["eyes"], "neck": dataclasses.asdict(self.neck)}
        digest = hashlib.sha256((salt + ":" + json.dumps(_plain(unit), sort_keys=True)).encode()).digest()
        return int.from_bytes(digest[:8], "little")

    @classmethod
    def nominal(cls) -> BuildParams:
        ideal = EyeLinkage(FourBar.parallelogram(), FourBar.parallelogram())
        return cls(
            name="nominal",
            eyes={cam: EyeBuild(ideal) for cam in CAMERAS},
            neck=NeckLinkage(lever_ratio=0.75),
            deadband_deg=(0.0,) * N_MOTORS,
            backlash_deg=(0.0,) * N_MOTORS,
            repeatability_deg=(0.0,) * N_MOTORS,
        )

    @classmethod
    def from_seed(cls, seed: int) -> BuildParams:
        """The design with one draw of manufacturing deviations. Same seed, same unit."""
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"build_seed must be a non-negative integer, got {seed!r}")
        rng = np.random.default_rng([int(seed), 0xD171])  # a stream of its own
        eyes = {cam: _draw_eye(rng) for cam in CAMERAS}
        neck = NeckLinkage(
            lever_ratio=0.75 * (1 + rng.normal(0, 0.01)),
            horn_offset_deg=tuple(rng.normal(0, HORN_OFFSET_SD_DEG, 3)),
        )
        deadband, backlash, repeat = [], [], []
        for spec in MOTORS:
            deadband.append(SERVOS[spec.servo].deadband_deg * (1 + rng.uniform(-1, 1) * DEADBAND_SPREAD))
            kind = motor_kind(spec.name)
            backlash.append(DESIGN_BACKLASH_DEG[kind] * (1 + rng.uniform(-1, 1) * BACKLASH_SPREAD))
            repeat.append(SERVO_REPEATABILITY_DEG[kind] * (1 + rng.uniform(-1, 1) * REPEATABILITY_SPREAD))
        # Lens and load effects (twin version 1) from a stream of their own, so the geometry a seed
        # gave in version 0 stays that seed's.
        extra = np.random.default_rng([int(seed), 0xD172])
        eyes = {cam: dataclasses.replace(eye, distortion=_draw_distortion(extra)) for cam, eye in eyes.items()}
        load = {
            field: tuple(float(extra.uniform(*ranges[motor_kind(spec.name)])) for spec in MOTORS)
            for field, ranges in LOAD_EFFECT_RANGES.items()
        }
        return cls(f"seed{int(seed)}", eyes, neck, tuple(deadband), tuple(backlash), tuple(repeat), **load)


def _draw_distortion(rng: np.random.Generator) -> tuple[float, float, float, float, float]:
    k1, k2, p1, p2 = (float(rng.uniform(*DISTORTION_RANGE[key])) for key in ("k1", "k2", "p1", "p2"))
    return (k1, k2, p1, p2, 0.0)


def _draw_eye(rng: np.random.Generator) -> EyeBuild:
    def bar(design: FourBar) -> FourBar:
        return FourBar(
            design.r_in + rng.normal(0, LINK_LENGTH_SD_M),
            design.r_out + rng.normal(0, LINK_LENGTH_SD_M),
            design.coupler + rng.normal(0, LINK_LENGTH_SD_M),
            design.ground + rng.normal(0, LINK_LENGTH_SD_M),
            design.phase_deg + rng.normal(0, LINK_PHASE_SD_DEG),
        )

    linkage = EyeLinkage(
        pan=bar(DESIGN_PAN),
        tilt=bar(DESIGN_TILT),
        roll_gain=1.0 + rng.normal(0, 0.02),
        pan_from_tilt=DESIGN_PAN_FROM_TILT + rng.normal(0, COUPLING_SD),
        tilt_from_pan=DESIGN_TILT_FROM_PAN + rng.normal(0, COUPLING_SD),
        horn_offset_deg=tuple(rng.normal(0, HORN_OFFSET_SD_DEG, 3)),
    )
    return EyeBuild(
        linkage=linkage,
        pan_axis=_tilted_axis((0.0, 0.0, 1.0), rng),
        tilt_axis=_tilted_axis((0.0, -1.0, 0.0), rng),
        roll_axis=_tilted_axis((1.0, 0.0, 0.0), rng),
        camera_mount_euler_deg=tuple(rng.normal(0, CAMERA_MOUNT_SD_DEG, 3)),
        optical_offset_m=tuple(np.asarray(DESIGN_OPTICAL_OFFSET_M) + rng.normal(0, OPTICAL_OFFSET_SD_M, 3)),
        principal_offset_sensor_px=tuple(rng.normal(0, PRINCIPAL_SD_SENSOR_PX, 2)),
    )


def _tilted_axis(axis, rng: np.random.Generator) -> tuple[float, float, float]:
    a = np.asarray(axis, dtype=np.float64)
    a = a + np.radians(AXIS_TILT_SD_DEG) * rng.normal(0, 1, 3) * (1 - np.abs(a))
    return tuple(a / np.linalg.norm(a))


# Sanity bounds on measured landing tables (not physical figures: drawn factors stay within 0-3,
# drawn track errors within about 1 deg); a fit beyond them is not a servo's landing.
LANDING_FACTOR_RANGE = (-5.0, 5.0)
LANDING_TRACK_MAX_DEG = 5.0


def check_landing_tables(tables) -> tuple:
    """`BuildParams.landing_tables` as plain tuples, or ValueError naming what is wrong. Each entry:
    a motor index, its stops (increasing integer servo degrees within TRACK_GRID_DEG), the factor
    on the motor's overshoot share at each stop (linear in between, held beyond the end stops) and
    the potentiometer track error (deg) at each stop (elsewhere their mean)."""
    if not isinstance(tables, tuple | list):
        raise ValueError(f"landing_tables must be a tuple of tables, got {type(tables).__name__}")
    out, motors = [], set()
    for entry in tables:
        try:
            motor, stops, factor, track = entry
            if isinstance(motor, bool) or float(motor) != int(motor) or any(float(x) != int(x) for x in stops):
                raise ValueError("motor and stops must be integers")
            motor, stops = int(motor), tuple(int(x) for x in stops)
            factor, track = tuple(float(x) for x in factor), tuple(float(x) for x in track)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"a landing table is (motor, stops, factor, track_deg), got {entry!r}") from exc
        lo, hi = int(TRACK_GRID_DEG[0]), int(TRACK_GRID_DEG[-1])
        if not 0 <= motor < N_MOTORS or motor in motors:
            raise ValueError(f"landing tables need distinct motor indices in [0, {N_MOTORS}), got {motor}")
        if not stops or len(factor) != len(stops) or len(track) != len(stops):
            raise ValueError(f"motor {motor}'s landing table needs one factor and one track error per stop")
        if any(b <= a for a, b in zip(stops, stops[1:])) or stops[0] < lo or stops[-1] > hi:
            raise ValueError(f"motor {motor}'s landing stops must increase within [{lo}, {hi}] deg, got {stops}")
        f_lo, f_hi = LANDING_FACTOR_RANGE
        if not all(f_lo <= x <= f_hi for x in factor) or not all(abs(x) <= LANDING_TRACK_MAX_DEG for x in track):
            raise ValueError(
                f"motor {motor}'s landing table: factors must lie in [{f_lo:g}, {f_hi:g}] and track errors "
                f"within +/-{LANDING_TRACK_MAX_DEG:g} deg (finite)"
            )
        motors.add(motor)
        out.append((motor, stops, factor, track))
    return tuple(sorted(out))


def _plain(obj):
    """Python scalars only, rounded, so a build's digest does not depend on numpy's repr."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return round(float(obj), 12)
    return obj


def parse_build(text: str) -> str | int:
    """A command-line build: 'nominal', a non-negative integer seed or a build file (.json)."""
    if text == "nominal" or text.lower().endswith(".json"):
        return text
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if seed < 0:
        raise ValueError(
            f"--build must be 'nominal', a non-negative integer seed or a build file (.json), got {text!r}"
        )
    return seed


def make_build(build: str | int | BuildParams | None) -> BuildParams:
    """`"nominal"`, a build seed, a build file (`dijit identify` writes one) or a BuildParams; None
    means build seed 0."""
    if isinstance(build, BuildParams):
        return build
    from dijit_gym.sim.build_file import is_build_file, load_build

    if is_build_file(build):
        return load_build(build)
    if build is None:
        return BuildParams.from_seed(0)
    if isinstance(build, str):
        if build == "nominal":
            return BuildParams.nominal()
        raise ValueError(
            f"build must be 'nominal', a non-negative integer seed, a build file (.json) or BuildParams, got {build!r}"
        )
    return BuildParams.from_seed(build)
