"""The Head interface: the seam between the simulated and the real DIJIT.

Everything above this module (env, tasks, calibration, evaluation) drives a `Head` the same way,
whether it is the MuJoCo twin or the real head over the serial bridge; what only a simulation has
(showing the board, placing the target, ground truth) is the optional `SimulationAccess` protocol
below, which they use where a head offers it (`simulation_access(head)`) and work without,
waiting for detection as on the real head.

Motor values are the servos' own integer units: degrees from the servo's centre (the paper's
1 deg motor resolution). What the cameras do when a motor moves is the head's business.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np

from dijit_gym.camera_model import CameraIntrinsics

CAMERAS = ("left", "right")
TICK_HZ = 60.0  # paper, "ROS Interface": all host <-> Teensy loops run at 60 Hz


@dataclasses.dataclass(frozen=True)
class MotorSpec:
    """One servo: its name, integer limits, home value and where the numbers come from."""

    name: str
    lo: int
    hi: int
    home: int
    servo: str
    source: str

    def __post_init__(self):
        if not self.lo <= self.home <= self.hi:
            raise ValueError(f"motor {self.name}: home {self.home} outside [{self.lo}, {self.hi}]")


# The paper gives the cameras' ranges (pan +/-40, tilt +/-46 deg); the servos turn further, since
# the linkages gear them down (dijit_gym/sim/build.py). The joint stops hold the paper's ranges.
EYE_PAN_SOURCE = "estimate: servo travel that reaches the paper's +/-40 deg camera pan through the linkage"
EYE_TILT_SOURCE = "estimate: servo travel that reaches the paper's +/-46 deg camera tilt through the linkage"

# Order matters: it is the order of every motor vector in the project. The left eye comes first
# because the paper sends the left camera's values before the right's.
MOTORS: tuple[MotorSpec, ...] = (
    MotorSpec("left_pan", -66, 66, 0, "MG90S", EYE_PAN_SOURCE),
    MotorSpec("left_tilt", -80, 80, 0, "MG90S", EYE_TILT_SOURCE),
    MotorSpec("left_roll", -10, 10, 0, "MG90S", "estimate: human torsion +/-10 deg (paper Fig. 1)"),
    MotorSpec("right_pan", -66, 66, 0, "MG90S", EYE_PAN_SOURCE),
    MotorSpec("right_tilt", -80, 80, 0, "MG90S", EYE_TILT_SOURCE),
    MotorSpec("right_roll", -10, 10, 0, "MG90S", "estimate: human torsion +/-10 deg (paper Fig. 1)"),
    MotorSpec("neck_pan", -135, 135, 0, "20kg", "paper: neck pan range +/-135 deg"),
    MotorSpec(
        "neck_left",
        -60,
        60,
        0,
        "HS-422",
        "estimate: side servo travel giving flexion -40/+38 deg (paper) and side-bend +/-20 deg",
    ),
    MotorSpec(
        "neck_right",
        -60,
        60,
        0,
        "HS-422",
        "estimate: side servo travel giving flexion -40/+38 deg (paper) and side-bend +/-20 deg",
    ),
)
MOTOR_NAMES: tuple[str, ...] = tuple(m.name for m in MOTORS)
N_MOTORS = len(MOTORS)
MOTOR_INDEX: dict[str, int] = {name: i for i, name in enumerate(MOTOR_NAMES)}
MOTOR_LO = np.array([m.lo for m in MOTORS], dtype=np.int64)
MOTOR_HI = np.array([m.hi for m in MOTORS], dtype=np.int64)
MOTOR_HOME = np.array([m.home for m in MOTORS], dtype=np.int64)
# Indices of each camera's pan and tilt motors, the two a saccade uses.
PAN_TILT: dict[str, tuple[int, int]] = {
    "left": (MOTOR_INDEX["left_pan"], MOTOR_INDEX["left_tilt"]),
    "right": (MOTOR_INDEX["right_pan"], MOTOR_INDEX["right_tilt"]),
}
EYE_MOTORS = tuple(range(6))
NECK_MOTORS = (6, 7, 8)


def validate_motor_values(values, *, clip: bool = False) -> np.ndarray:
    """Check a 9-vector of motor values: finite integers within limits (or clipped to them).

    Returns an int64 copy. Raises ValueError naming the motor and its allowed range.
    """
    arr = np.asarray(values)
    if arr.shape != (N_MOTORS,):
        raise ValueError(
            f"motor command must have shape ({N_MOTORS},), one value per motor {MOTOR_NAMES}; got shape {arr.shape}"
        )
    if arr.dtype.kind in "iu":  # already integers: the common case, kept cheap
        out = arr.astype(np.int64)
    else:
        if not np.issubdtype(arr.dtype, np.number) or not np.all(np.isfinite(arr)):
            raise ValueError(f"motor command must be finite numbers, got {arr!r}")
        rounded = np.rint(arr.astype(np.float64))
        if not np.allclose(rounded, arr):
            raise ValueError(f"motor values are integers (servo degrees); got {arr!r}")
        out = rounded.astype(np.int64)
    if clip:
        return np.clip(out, MOTOR_LO, MOTOR_HI)
    bad = np.flatnonzero((out < MOTOR_LO) | (out > MOTOR_HI))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"motor {MOTOR_NAMES[i]} value {out[i]} outside its range [{MOTOR_LO[i]}, {MOTOR_HI[i]}]")
    return out


@dataclasses.dataclass(frozen=True)
class OpticalSettings:
    """One camera's four optical DOF (paper, "Mechanical Design")."""

    focus_m: float = 0.7  # focus distance of the liquid lens, metres
    exposure_ms: float = 8.0  # exposure time
    gain_db: float = 0.0  # sensor gain
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)  # per-channel gains, R G B

    # Ranges: Varioptic C-S-25H0-096 focuses from about 5 cm to infinity (datasheet, estimate of
    # the usable range); the U3-3881LE's exposure and gain ranges are narrowed to what a saccade
    # experiment would use (estimate).
    FOCUS_RANGE = (0.05, 100.0)
    EXPOSURE_RANGE = (0.05, 100.0)
    GAIN_RANGE = (0.0, 24.0)
    WB_RANGE = (0.25, 4.0)

    def __post_init__(self):
        checks = (
            ("focus_m", self.focus_m, self.FOCUS_RANGE),
            ("exposure_ms", self.exposure_ms, self.EXPOSURE_RANGE),
            ("gain_db", self.gain_db, self.GAIN_RANGE),
        )
        for name, value, (lo, hi) in checks:
            if not (np.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")
        wb = tuple(float(x) for x in self.white_balance)
        if len(wb) != 3 or not all(self.WB_RANGE[0] <= x <= self.WB_RANGE[1] for x in wb):
            raise ValueError(f"white_balance must be three gains in {list(self.WB_RANGE)}, got {self.white_balance!r}")
        object.__setattr__(self, "white_balance", wb)

    def as_array(self) -> np.ndarray:
        return np.array([self.focus_m, self.exposure_ms, self.gain_db, *self.white_balance])

    @classmethod
    def from_array(cls, values) -> OpticalSettings:
        v = [float(x) for x in values]
        return cls(v[0], v[1], v[2], (v[3], v[4], v[5]))


@dataclasses.dataclass(frozen=True)
class HeadState:
    """What the head reports each 60 Hz tick. The same on the simulated and the real head."""

    time_s: float  # head clock, seconds since connect/reset
    tick: int  # number of 60 Hz ticks since connect/reset
    motor_command: np.ndarray  # (9,) int64: the last targets the host sent
    motor_applied: np.ndarray  # (9,) int64: the targets the servos are being driven to now
    imu_euler_deg: np.ndarray  # (2, 3) float: left/right camera frame roll, pitch, yaw (deg)
    imu_time_s: float  # sensor time of the IMU sample

    def copy(self) -> HeadState:
        return dataclasses.replace(
            self,
            motor_command=self.motor_command.copy(),
            motor_applied=self.motor_applied.copy(),
            imu_euler_deg=self.imu_euler_deg.copy(),
        )


class HeadNotConnectedError(RuntimeError):
    """Raised when a head is used after close() or before it connected."""


class Head(abc.ABC):
    """Motor commands in; state, images and IMU out; optical settings in.

    Implementations: `dijit_gym.sim.SimHead` (MuJoCo twin), `hw_bridge.HardwareHead` (real head).
    """

    tick_hz: float = TICK_HZ

    # ---- what a subclass provides -------------------------------------------------------
    @property
    @abc.abstractmethod
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the images `capture()` returns."""

    @property
    @abc.abstractmethod
    def build_id(self) -> str:
        """Identifies the physical unit (a calibration belongs to one build)."""

    @abc.abstractmethod
    def send_motor_command(self, values) -> np.ndarray:
        """Queue integer targets for all nine motors; returns the values actually accepted."""

    @abc.abstractmethod
    def tick(self) -> HeadState:
        """Advance one 60 Hz control period (simulate it, or wait for it) and return the state."""

    @property
    @abc.abstractmethod
    def state(self) -> HeadState:
        """The latest state, without advancing time."""

    @abc.abstractmethod
    def capture(self) -> dict[str, np.ndarray]:
        """Both cameras' current images: {"left": HxWx3 uint8, "right": ...} (RGB)."""

    @abc.abstractmethod
    def set_optics(self, camera: str, settings: OpticalSettings) -> None:
        """Change one camera's focus, exposure, gain and white balance."""

    @abc.abstractmethod
    def optics(self, camera: str) -> OpticalSettings:
        """One camera's current optical settings."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the head (the real head relaxes its servos)."""

    # ---- shared behaviour ---------------------------------------------------------------
    def intrinsics(self, camera: str) -> CameraIntrinsics:
        """Nominal intrinsics a user knows without calibration: datasheet focal length,
        principal point at the image centre (the paper's assumption)."""
        check_camera(camera)
        return _nominal_intrinsics(*self.image_size)

    def simulation(self) -> SimulationAccess | None:
        """This head's own simulation access (`SimulationAccess`, below); None: not a simulation."""
        return None

    def emulator_simulation(self) -> SimulationAccess | None:
        """The simulation behind an emulated device this head drives; None on a real device."""
        return None

    def locate_target(self) -> dict[str, np.ndarray | None]:
        """Pixel (u, v) of the target marker's centre in each camera, None where not seen.

        The default detects the ArUco marker in `capture()`, as the paper does on the real head;
        the simulated head can answer faster from its own projection.
        """
        from dijit_gym.markers import detect_target

        return {cam: detect_target(img) for cam, img in self.capture().items()}

    def move(self, values, *, max_ticks: int = 90) -> HeadState:
        """Send a command and tick until the motion has settled (open loop, like a saccade)."""
        self.send_motor_command(values)
        return self.settle(max_ticks=max_ticks)

    def settle(self, *, max_ticks: int = 90, still_ticks: int = 3, tol_deg: float = 0.1) -> HeadState:
        """Tick until every command is applied and the IMU orientations have stopped changing.

        Hobby servos report no position, so stillness is judged from the IMUs, as on the real head.
        """
        state = self.tick()
        prev = state.imu_euler_deg
        still = 0
        for _ in range(max_ticks - 1):
            state = self.tick()
            applied = np.array_equal(state.motor_applied, state.motor_command)
            # Wrap the differences: yaw and roll jump by 360 deg where they cross +/-180.
            moved = np.max(np.abs((state.imu_euler_deg - prev + 180.0) % 360.0 - 180.0))
            prev = state.imu_euler_deg
            still = still + 1 if (applied and moved < tol_deg) else 0
            if still >= still_ticks:
                break
        return state

    def home(self) -> HeadState:
        """Move every motor to its home value (looking straight ahead) and settle."""
        return self.move(MOTOR_HOME)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __getstate__(self):
        # Without this, copy and pickle fail deep inside ctypes or a serial port with no hint.
        raise TypeError(
            f"a {type(self).__name__} cannot be copied or pickled: it holds a live simulation or device "
            "link; build another head with the same arguments instead"
        )


# ---- the optional simulation-access protocol ---------------------------------------------------
# A simulated head can show the calibration board, place or hide the target, and say where the
# target truly is; a real head cannot (there the person moves the board and the marker, and the
# code waits until the cameras detect them). So these are not on `Head`: a head offers them, or
# not, through one explicit question:
# - `head.simulation()`: the head's own simulation (`SimHead` offers its scene); None on every
#   other head, the real `HardwareHead` included;
# - `head.emulator_simulation()`: the simulation behind an emulated device (a `HardwareHead` whose
#   cameras render the virtual Teensy's or the host's twin); None on a real head and on `SimHead`.
# `simulation_access(head)` asks both, in that order; the env, the tasks and the calibration call
# it. With an emulator they place the target and show the board themselves (so an emulated
# episode matches the simulated one, and `info` holds ground truth); where it returns None they
# take the real head's path and wait for detection.


@runtime_checkable
class SimulationAccess(Protocol):
    """Sim-only operations on the world in front of a head (`dijit_gym.sim.scene.SimScene` is one)."""

    #: the simulated head itself, for ground truth (`project`, `camera_pose`, `head_rotation`,
    #: `true_intrinsics`, `ground_truth`); never for driving it: the Head interface does that
    head: Head

    def show_board(self, visible: bool = True, distance_m: float = ...) -> None:
        """Stand the ChArUco board straight ahead of the eyes, or hide it (visible=False)."""

    def place_target(self, position, facing=None) -> None:
        """Put the target marker's centre at `position` (world metres), facing the eyes by default."""

    def hide_target(self) -> None:
        """Take the target marker out of every view."""

    @property
    def board_visible(self) -> bool: ...

    @property
    def target_visible(self) -> bool: ...

    @property
    def target_position(self) -> np.ndarray:
        """Ground truth: the target marker's centre, world metres."""

    @property
    def eye_midpoint(self) -> np.ndarray:
        """The cyclopean eye (midpoint of the optical centres), world metres."""


def simulation_access(head: Head) -> SimulationAccess | None:
    """The simulation `head` offers (its own, else its emulator's), or None on a real head."""
    access = head.simulation()
    return access if access is not None else head.emulator_simulation()


@functools.lru_cache(maxsize=16)
def _nominal_intrinsics(width: int, height: int) -> CameraIntrinsics:
    return CameraIntrinsics.from_sensor(width=width, height=height)


def check_camera(camera: str) -> str:
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {CAMERAS}, got {camera!r}")
    return camera


def check_image_size(size, name: str = "image size", largest: tuple[int, int] = (1280, 960)) -> tuple[int, int]:
    """(width, height) as two integers from 16x16 up to `largest` (the simulated cameras' limit
    by default); ValueError naming `name` and the allowed range otherwise."""
    try:
        width, height = (int(s) for s in size)
        exact = (width, height) == tuple(size)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (width, height), got {size!r}") from None
    if not (exact and 16 <= width <= largest[0] and 16 <= height <= largest[1]):
        raise ValueError(
            f"{name} must be integers (width, height) within 16x16 .. {largest[0]}x{largest[1]}, got {size!r}"
        )
    return width, height


def as_optics_mapping(settings: OpticalSettings | Mapping[str, OpticalSettings]) -> dict:
    """Accept one OpticalSettings for both cameras, or a {camera: settings} mapping."""
    if isinstance(settings, OpticalSettings):
        return {cam: settings for cam in CAMERAS}
    if not isinstance(settings, Mapping):
        raise TypeError(
            f"optics must be an OpticalSettings or a {{camera: OpticalSettings}} dict, got {type(settings).__name__}"
        )
    for cam, s in settings.items():
        check_camera(cam)
        if not isinstance(s, OpticalSettings):
            raise TypeError(f"optics[{cam!r}] must be an OpticalSettings, got {type(s).__name__}")
    return dict(settings)
