"""The build parameters a calibration sweep can fit, as one vector, and the design build it starts from.

Per eye: both four-bars' link lengths and phases, the roll gain, the pan/tilt cross-coupling, the
three horn offsets, the joint axes' tilts (two small components off each design direction), the
camera's mount rotation and optical-centre offset, the principal point and the lens's k1, k2, p1,
p2 (k3 stays 0). Each parameter's scale is its manufacturing spread (`dijit_gym.sim.build`), or for
the lens half the width of its intended range: the fit works in these units and a parameter whose
standard error exceeds its spread is not observed by the sweep.

Not fitted, kept at their design values (`design_build`): the servos (deadband, play,
repeatability, load effects: a one-sided static sweep cannot tell them from the horn offsets) and
the neck (at home throughout a sweep: its pose cannot be told from the board's).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dijit_gym.head import CAMERAS, MOTORS
from dijit_gym.sim import build as b
from dijit_gym.sim.build import BuildParams, EyeBuild
from dijit_gym.sim.linkage import EyeLinkage, FourBar, NeckLinkage
from dijit_gym.sim.servo import SERVOS

BAR_FIELDS = ("r_in", "r_out", "coupler", "ground", "phase_deg")
DESIGN_AXES = {"pan_axis": (0.0, 0.0, 1.0), "tilt_axis": (0.0, -1.0, 0.0), "roll_axis": (1.0, 0.0, 0.0)}
DISTORTION_TERMS = ("k1", "k2", "p1", "p2")


@dataclasses.dataclass(frozen=True)
class Parameter:
    name: str  # e.g. "left.pan_bar.r_in"
    unit: str
    scale: float  # manufacturing spread (1 sigma), or half the intended range for the lens

    @property
    def kind(self) -> str:
        """What it changes: "linkage" (joint angles), "geometry" (the model's axes and camera
        mount) or "optics" (the projection)."""
        part = self.name.split(".")[1]
        if part in ("principal_sensor_px", "distortion"):
            return "optics"
        if part.endswith("_axis") or part in ("mount_deg", "optical_offset_m"):
            return "geometry"
        return "linkage"


def _eye_parameters(cam: str) -> list[Parameter]:
    out = []
    for bar in ("pan", "tilt"):
        out += [Parameter(f"{cam}.{bar}_bar.{f}", "m", b.LINK_LENGTH_SD_M) for f in BAR_FIELDS[:4]]
        out.append(Parameter(f"{cam}.{bar}_bar.phase_deg", "deg", b.LINK_PHASE_SD_DEG))
    out.append(Parameter(f"{cam}.roll_gain", "", 0.02))
    out += [Parameter(f"{cam}.{f}", "deg/deg", b.COUPLING_SD) for f in ("pan_from_tilt", "tilt_from_pan")]
    out += [Parameter(f"{cam}.horn_offset.{m}", "deg", b.HORN_OFFSET_SD_DEG) for m in ("pan", "tilt", "roll")]
    for axis, design in DESIGN_AXES.items():
        out += [
            Parameter(f"{cam}.{axis}.{'xyz'[i]}", "rad", float(np.radians(b.AXIS_TILT_SD_DEG)))
            for i in range(3)
            if design[i] == 0
        ]
    out += [Parameter(f"{cam}.mount_deg.{a}", "deg", sd) for a, sd in zip("xyz", b.CAMERA_MOUNT_SD_DEG)]
    out += [Parameter(f"{cam}.optical_offset_m.{a}", "m", b.OPTICAL_OFFSET_SD_M) for a in "xyz"]
    out += [Parameter(f"{cam}.principal_sensor_px.{a}", "sensor px", b.PRINCIPAL_SD_SENSOR_PX) for a in "xy"]
    out += [
        Parameter(f"{cam}.distortion.{k}", "", (b.DISTORTION_RANGE[k][1] - b.DISTORTION_RANGE[k][0]) / 2)
        for k in DISTORTION_TERMS
    ]
    return out


PARAMETERS: tuple[Parameter, ...] = tuple(p for cam in CAMERAS for p in _eye_parameters(cam))
N_PER_EYE = len(PARAMETERS) // len(CAMERAS)


def camera_of(index: int) -> str:
    return CAMERAS[index // N_PER_EYE]


# What `dijit identify` does not fit of the servos (a one-sided static sweep cannot tell them from
# the horn offsets): the fields `BuildParams.from_seed` draws for them.
SERVO_FIELDS = (
    "deadband_deg",
    "backlash_deg",
    "repeatability_deg",
    "preload",
    "overtravel",
    "overshoot",
    "overshoot_cv",
    "breakaway_deg",
    "track_sd_deg",
)

# Load effects drawn as a table per unit (a potentiometer's track error, the overshoot's factor
# along the travel): the design head has none, since a table drawn for the design geometry would
# stand for no unit.
UNIT_TABLES = ("track_sd_deg", "overshoot_cv")


def design_build(name: str = "design") -> BuildParams:
    """The design head without manufacturing deviations: design linkages and optical offset,
    datasheet deadband, design play and repeatability, load effects at the middle of their intended
    ranges (`LOAD_EFFECT_RANGES`) where the twin's builds have them, none of the per-unit tables
    (`UNIT_TABLES`), no distortion."""
    linkage = EyeLinkage(
        pan=b.DESIGN_PAN,
        tilt=b.DESIGN_TILT,
        pan_from_tilt=b.DESIGN_PAN_FROM_TILT,
        tilt_from_pan=b.DESIGN_TILT_FROM_PAN,
    )
    eye = EyeBuild(linkage=linkage, optical_offset_m=tuple(b.DESIGN_OPTICAL_OFFSET_M))
    # Load effects: the middle of their intended ranges where this twin version's builds have them
    # (`from_seed` draws them), none where it does not.
    drawn = [BuildParams.from_seed(seed) for seed in range(4)]
    middle = {
        field: tuple(float(np.mean(ranges[b.motor_kind(spec.name)])) for spec in MOTORS)
        for field, ranges in b.LOAD_EFFECT_RANGES.items()
        if field not in UNIT_TABLES and any(any(getattr(d, field)) for d in drawn)
    }
    return BuildParams(
        name=name,
        eyes={cam: eye for cam in CAMERAS},
        neck=NeckLinkage(lever_ratio=0.75),
        deadband_deg=tuple(SERVOS[spec.servo].deadband_deg for spec in MOTORS),
        backlash_deg=tuple(b.DESIGN_BACKLASH_DEG[b.motor_kind(spec.name)] for spec in MOTORS),
        repeatability_deg=tuple(b.SERVO_REPEATABILITY_DEG[b.motor_kind(spec.name)] for spec in MOTORS),
        **middle,
    )


def _axis_components(axis, design) -> list[float]:
    """The two components of `axis` off its design direction, with the design component scaled to its
    design value (so that axis = normalise(design + those components))."""
    a, d = np.asarray(axis, dtype=np.float64), np.asarray(design)
    main = int(np.argmax(np.abs(d)))
    a = a * (d[main] / a[main])
    return [float(a[i]) for i in range(3) if d[i] == 0]


def _eye_vector(eye: EyeBuild) -> list[float]:
    link = eye.linkage
    out = []
    for bar in (link.pan, link.tilt):
        out += [float(getattr(bar, f)) for f in BAR_FIELDS]
    out += [link.roll_gain, link.pan_from_tilt, link.tilt_from_pan, *link.horn_offset_deg]
    for axis, design in DESIGN_AXES.items():
        out += _axis_components(getattr(eye, axis), design)
    out += [*eye.camera_mount_euler_deg, *eye.optical_offset_m, *eye.principal_offset_sensor_px]
    out += list(eye.distortion[:4])
    return [float(x) for x in out]


def to_vector(build: BuildParams) -> np.ndarray:
    """The fitted parameters of `build`, in PARAMETERS order."""
    return np.array([x for cam in CAMERAS for x in _eye_vector(build.eyes[cam])])


def _eye_from_vector(eye: EyeBuild, v: np.ndarray) -> EyeBuild:
    v = [float(x) for x in v]
    pan, tilt = FourBar(*v[0:5]), FourBar(*v[5:10])
    linkage = dataclasses.replace(
        eye.linkage,
        pan=pan,
        tilt=tilt,
        roll_gain=v[10],
        pan_from_tilt=v[11],
        tilt_from_pan=v[12],
        horn_offset_deg=tuple(v[13:16]),
    )
    axes, i = {}, 16
    for axis, design in DESIGN_AXES.items():
        a = np.array(design)
        for k in range(3):
            if design[k] == 0:
                a[k], i = v[i], i + 1
        axes[axis] = tuple(float(x) for x in a / np.linalg.norm(a))
    return dataclasses.replace(
        eye,
        linkage=linkage,
        **axes,
        camera_mount_euler_deg=tuple(v[i : i + 3]),
        optical_offset_m=tuple(v[i + 3 : i + 6]),
        principal_offset_sensor_px=tuple(v[i + 6 : i + 8]),
        distortion=(*v[i + 8 : i + 12], float(eye.distortion[4])),
    )


def from_vector(base: BuildParams, x: np.ndarray, name: str | None = None) -> BuildParams:
    """`base` with the fitted parameters set from `x` (PARAMETERS order); everything else as in base."""
    x = np.asarray(x, dtype=np.float64)
    eyes = {
        cam: _eye_from_vector(base.eyes[cam], x[e * N_PER_EYE : (e + 1) * N_PER_EYE]) for e, cam in enumerate(CAMERAS)
    }
    return dataclasses.replace(base, name=base.name if name is None else name, eyes=eyes)
