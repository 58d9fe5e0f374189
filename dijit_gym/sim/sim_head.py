"""The simulated DIJIT: MuJoCo servo physics, the build's linkages and optics, and its IMUs.

Each 60 Hz tick: due motor commands reach the servos (the right eye's two ticks after the left's,
as the paper measured 33 ms), each servo's electronics turn the pulse into a drive target
(PWM quantisation, deadband), MuJoCo steps the servo rotors for 1/60 s and backlash moves the
servo outputs (`tick_loop`: a whole settling saccade in one call). When the state is read, the
linkages turn the servo outputs into neck and eye joint angles and the IMUs read the camera frames.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dijit_gym.camera_model import CameraIntrinsics, distort
from dijit_gym.head import (
    CAMERAS,
    MOTOR_HOME,
    MOTOR_INDEX,
    N_MOTORS,
    TICK_HZ,
    Head,
    HeadNotConnectedError,
    HeadState,
    OpticalSettings,
    check_camera,
    check_image_size,
    validate_motor_values,
)
from dijit_gym.sim.build import BuildParams, make_build
from dijit_gym.sim.eye_geometry import OPENCV_FROM_MUJOCO_CAM, eye_intrinsics
from dijit_gym.sim.imu import WHITE_NOISE_DEG, ImuModel
from dijit_gym.sim.lens import LensMaps
from dijit_gym.sim.linkage import HeadLinkage, ServoPlay
from dijit_gym.sim.model import ModelIndex, load_model
from dijit_gym.sim.optics import SensorModel
from dijit_gym.sim.render import BinocularRenderer
from dijit_gym.sim.scene import SimScene
from dijit_gym.sim.servo import ServoElectronics, pulse_quantised_rad
from dijit_gym.sim.tick_loop import JointMap, ServoBank, make_tick_loop

RIGHT_EYE_DELAY_S = 0.033  # paper: "The right camera starts moving 33 ms after the left camera"
RIGHT_EYE_MOTORS = np.array([MOTOR_INDEX[n] for n in ("right_pan", "right_tilt", "right_roll")])
_RIGHT_EYE = np.isin(np.arange(N_MOTORS), RIGHT_EYE_MOTORS)  # commanded second
_FIRST = ~_RIGHT_EYE  # the left eye and the neck
TARGET_DETECTORS = ("projection", "aruco")
# Below this width the thin-lens blur of anything beyond 0.25 m stays under about a pixel, so
# "auto" skips the depth pass that defocus needs.
DEFOCUS_MIN_WIDTH = 160


class SimHead(Head):
    """A `Head` over the MuJoCo digital twin of one DIJIT build.

    build: "nominal" (the ideal head), a build seed (one realistic unit), or BuildParams.
    seed: the noise stream (IMU, sensor, detector), independent of the build.
    imu_white_noise_deg: each IMU's white noise per reading (an estimate; raised, it asks how much
        an agent leans on its IMUs).
    target_detector: "projection" reports the target's true image position plus detector noise
        (fast, no rendering); "aruco" renders and detects the marker with OpenCV, as the paper.
    defocus: "auto" renders depth for the thin-lens blur only where blur can exceed a pixel.
    tick_loop: "auto" (the compiled C loop where it can run, else the numpy reference after one
        warning), "c" or "python" (the numpy reference); both give identical results.
    """

    def __init__(
        self,
        build: str | int | BuildParams | None = 0,
        image_size: tuple[int, int] = (640, 432),
        seed: int | None = 0,
        *,
        imu_noise: bool = True,
        imu_white_noise_deg: float = WHITE_NOISE_DEG,
        sensor_noise: bool = True,
        detection_noise_px: float = 0.1,
        target_detector: str = "projection",
        defocus: bool | str = "auto",
        right_eye_delay_s: float = RIGHT_EYE_DELAY_S,
        tick_loop: str | None = None,
    ):
        width, height = check_image_size(image_size)
        if target_detector not in TARGET_DETECTORS:
            raise ValueError(f"target_detector must be one of {TARGET_DETECTORS}, got {target_detector!r}")
        if defocus not in (True, False, "auto"):
            raise ValueError(f"defocus must be True, False or 'auto', got {defocus!r}")
        if not 0 <= right_eye_delay_s <= 1.0:
            raise ValueError(f"right_eye_delay_s must be in [0, 1], got {right_eye_delay_s!r}")
        if not detection_noise_px >= 0:
            raise ValueError(f"detection_noise_px must be >= 0, got {detection_noise_px!r}")
        if not 0 <= imu_white_noise_deg < 90:
            raise ValueError(f"imu_white_noise_deg must be in [0, 90), got {imu_white_noise_deg!r}")
        self.build = make_build(build)
        self._size = (width, height)
        self.model = load_model(self.build, self._size)
        self.data = mujoco.MjData(self.model)
        self.index = ModelIndex.of(self.model)
        # Views into MjData (the servo joints and actuators are contiguous in the MJCF).
        self._servo_dof = _contiguous(self.index.servo_dof)
        self._shaft = self.data.qpos[_contiguous(self.index.servo_qpos)]
        self._ctrl = self.data.ctrl[_contiguous(self.index.actuators)]
        self.scene = SimScene(self, self.model, self.data, self.index)
        self._substeps = max(1, round(1.0 / TICK_HZ / self.model.opt.timestep))
        self._right_delay_ticks = round(right_eye_delay_s * TICK_HZ)
        play = ServoPlay(np.radians(self.build.backlash_deg), self.build.preload, self.build.overtravel)
        self._electronics = ServoElectronics(
            np.radians(self.build.deadband_deg),
            np.radians(self.build.repeatability_deg),
            np.random.default_rng(0),
            play,
            np.asarray(self.build.overshoot),
            self.build.track_error_rad(),
            np.radians(self.build.breakaway_deg),
            self.build.overshoot_scale(),
        )
        self._servo_out_rad = np.zeros(N_MOTORS)  # updated in place by the tick loop
        self._bank = ServoBank(
            model=self.model,
            data=self.data,
            substeps=self._substeps,
            pulse=self._electronics.pulse,
            pot_error=self._electronics.pot_error,
            half_band=self._electronics.half_band,
            limit=self._electronics.limit,
            drive_target=self._electronics.drive_target,
            ctrl=self._ctrl,
            shaft=self._shaft,
            shaft_vel=self.data.qvel[self._servo_dof],
            output=self._servo_out_rad,
            play_lo=play.lo,
            play_hi=play.hi,
            next_play_lo=play.next_lo,
            next_play_hi=play.next_hi,
        )
        head_lo, head_hi = self.index.head_range_deg.T.copy()
        joints = JointMap(
            HeadLinkage([self.build.eyes[cam].linkage for cam in CAMERAS], self.build.neck),
            head_lo,
            head_hi,
            self.index.head_qpos,
            self.index.head_dof,
        )
        self._loop = make_tick_loop(self._bank, joints, tick_loop)
        self._imu_body = dict(self.index.imu_bodies)
        self._imu_noise, self._sensor_noise = imu_noise, sensor_noise
        self._imu_white_noise_deg = float(imu_white_noise_deg)
        self._detection_noise_px = float(detection_noise_px)
        self._target_detector = target_detector
        self._defocus = defocus
        self._renderers: dict[tuple[int, int], BinocularRenderer] = {}
        self._sensors: dict[tuple[int, int], SensorModel] = {}
        self._lenses: dict[tuple[int, int], LensMaps] = {}
        self._optics = {cam: OpticalSettings() for cam in CAMERAS}
        self._closed = False
        self._poses = None
        self._intrinsics = {cam: self._build_intrinsics(cam, self._size) for cam in CAMERAS}
        # Per camera, the lens's distortion coefficients, or None for a pinhole (the fast path).
        self._distortion = {cam: k.distortion if k.is_distorted else None for cam, k in self._intrinsics.items()}
        self.reset(seed)

    # ---- lifecycle ------------------------------------------------------------------------
    def reset(self, seed: int | None = None, motor_values=None) -> HeadState:
        """Back to time zero with every servo at rest at `motor_values` (home by default)."""
        self._check_open()
        start = MOTOR_HOME if motor_values is None else validate_motor_values(motor_values)
        self.rng = np.random.default_rng(seed)
        mujoco.mj_resetData(self.model, self.data)
        shaft = pulse_quantised_rad(start)
        self._shaft[:] = shaft
        self._ctrl[:] = shaft
        self._electronics.reset(shaft, self.rng)
        self._servo_out_rad[:] = shaft
        self._command = start.copy()
        self._applied = start.copy()
        self._pending: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._tick = 0
        self._imus = {
            cam: ImuModel(self.rng, noise=self._imu_noise, white_noise_deg=self._imu_white_noise_deg) for cam in CAMERAS
        }
        self.scene.hide_target()
        self.scene.show_board(False)
        self._update_head_joints()
        self._state = self._read_state()
        return self._state

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
        self._closed = True

    def _check_open(self) -> None:
        if getattr(self, "_closed", False):
            raise HeadNotConnectedError("this SimHead was closed; create a new one")

    # ---- Head interface -------------------------------------------------------------------
    @property
    def image_size(self) -> tuple[int, int]:
        return self._size

    @property
    def build_id(self) -> str:
        return self.build.build_id

    @property
    def twin_version(self) -> int:
        """The behaviour version of this twin (`dijit_gym.sim.TWIN_VERSION`), which files made on it record."""
        from dijit_gym.sim import TWIN_VERSION

        return TWIN_VERSION

    def simulation(self) -> SimScene:
        """The scene (board, target, ground truth): `dijit_gym.head.SimulationAccess`."""
        return self.scene

    @property
    def target_detector(self) -> str:
        """How `locate_target` finds the marker: "projection" or "aruco" (see the class docstring)."""
        return self._target_detector

    @property
    def state(self) -> HeadState:
        return self._state

    def send_motor_command(self, values) -> np.ndarray:
        """Queue targets; the right eye's reach its servos `right_eye_delay_s` later."""
        self._check_open()
        values = validate_motor_values(values)
        self._command = values
        self._pending.append((self._tick, _FIRST, values))
        self._pending.append((self._tick + self._right_delay_ticks, _RIGHT_EYE, values))
        return values.copy()

    def tick(self) -> HeadState:
        self._check_open()
        self._apply_due_commands()
        self._advance(1, settle=False)
        return self._finish_tick()

    def settle(self, *, max_ticks: int = 90, still_ticks: int = 2, tol_deg: float = 0.1) -> HeadState:
        """Tick until every command is applied and every servo has stopped.

        The simulation knows its rotors' speeds, so it judges stillness from them (below
        `tol_deg` per tick) and updates the joints, cameras and IMUs once, at the end: one call
        into the tick loop instead of a Python loop over ticks. The real head (and `Head.settle`)
        judges stillness from its IMUs, which may stop a tick or two apart from this, so the
        servos rest a few thousandths of a degree apart (tests/test_hw_env.py bounds it).
        """
        self._check_open()
        if not (max_ticks >= 1 and still_ticks >= 1):
            raise ValueError(f"max_ticks and still_ticks must be >= 1, got {max_ticks!r}, {still_ticks!r}")
        max_ticks, still_ticks = int(max_ticks), int(still_ticks)
        tol = float(np.radians(tol_deg * TICK_HZ))
        left, switch_at = max_ticks, -1
        while left > 0 and self._pending:
            self._apply_due_commands()
            if not self._pending:
                break  # every command has reached its servos: from this tick on, stillness counts
            next_due = min(due for due, _, _ in self._pending)
            if len(self._pending) == 1 and next_due - self._tick < left:
                # The last one (the right eye's) is sure to arrive within this run: hand it to
                # the loop, which switches to it on its tick. Its potentiometer draws happen
                # now, exactly as they would on arrival (nothing else draws in between).
                _, mask, values = self._pending.pop()
                np.copyto(self._applied, values, where=mask)
                self._bank.next_pulse[:], self._bank.next_pot_error[:] = self._electronics.plan_pulse(
                    pulse_quantised_rad(self._applied)
                )
                switch_at = next_due - self._tick
                break
            left -= self._advance(min(left, next_due - self._tick), settle=False)
        if left > 0:
            self._advance(left, settle=True, still_ticks=still_ticks, tol=tol, switch_at=switch_at)
        return self._finish_tick()

    def _advance(self, ticks: int, settle: bool, still_ticks: int = 1, tol: float = 0.0, switch_at: int = -1) -> int:
        """Up to `ticks` ticks of servo physics and backlash (stopping early once still, with
        `settle`); joints, cameras and IMUs are left stale. Returns the ticks run."""
        ran = self._loop.run(ticks, settle, still_ticks, tol, switch_at)
        self._tick += ran
        return ran

    def _finish_tick(self) -> HeadState:
        self._update_head_joints()
        self._state = self._read_state()
        return self._state

    def capture(self) -> dict[str, np.ndarray]:
        return self.capture_resized(self._size)

    def capture_resized(self, size: tuple[int, int]) -> dict[str, np.ndarray]:
        """Render both cameras directly at `size` (same field of view, other pixel count)."""
        self._check_open()
        size = check_image_size(size)
        sensor = self._sensor(size)
        want_depth = self._defocus is True or (self._defocus == "auto" and size[0] >= DEFOCUS_MIN_WIDTH)
        mujoco.mj_camlight(self.model, self.data)
        frames = self._renderer(size).render(self.data, depth=want_depth)
        lens = self._lens(size)
        if not lens.identity:  # a distorting lens: the wider pinhole frames through its remap
            frames = {cam: lens.apply(cam, rgb, depth) for cam, (rgb, depth) in frames.items()}
        return {cam: sensor.apply(rgb, depth, self._optics[cam], self.rng) for cam, (rgb, depth) in frames.items()}

    def set_optics(self, camera: str, settings: OpticalSettings) -> None:
        check_camera(camera)
        if not isinstance(settings, OpticalSettings):
            raise TypeError(f"settings must be OpticalSettings, got {type(settings).__name__}")
        self._optics[camera] = settings

    def optics(self, camera: str) -> OpticalSettings:
        return self._optics[check_camera(camera)]

    def locate_target(self) -> dict[str, np.ndarray | None]:
        if self._target_detector == "aruco":
            return super().locate_target()
        out = dict.fromkeys(CAMERAS)
        if not self.scene.target_visible:
            return out
        target, (nx, ny, nz) = self.scene.target_position.tolist(), self.scene.target_normal.tolist()
        for cam in CAMERAS:
            pixel = self.project_floats(cam, target)
            cx, cy, cz = self._pose(cam)[1]
            # The marker is found only from its printed side.
            if pixel is not None and nx * (cx - target[0]) + ny * (cy - target[1]) + nz * (cz - target[2]) > 0:
                u, v = pixel
                if self._detection_noise_px:
                    du, dv = self.rng.normal(0.0, self._detection_noise_px, 2).tolist()
                    u, v = u + du, v + dv
                k = self._intrinsics[cam]
                if 2 <= u <= k.width - 3 and 2 <= v <= k.height - 3:  # as in_image(margin=2)
                    out[cam] = np.array([u, v])
        return out

    # ---- simulation-only ground truth -----------------------------------------------------
    def true_intrinsics(self, camera: str, size: tuple[int, int] | None = None) -> CameraIntrinsics:
        """The build's real intrinsics (its principal point is not at the image centre, its lens
        may distort)."""
        if size is None or tuple(size) == self._size:
            return self._intrinsics[check_camera(camera)]
        return self._build_intrinsics(check_camera(camera), size)

    def _build_intrinsics(self, camera: str, size: tuple[int, int]) -> CameraIntrinsics:
        return eye_intrinsics(self.build, camera, size)

    def camera_pose(self, camera: str) -> tuple[np.ndarray, np.ndarray]:
        """(R, c): world-from-camera rotation in OpenCV convention and optical centre, world frame."""
        rot, centre = self._pose(check_camera(camera))
        return np.array(rot), np.array(centre)

    def _pose(self, camera: str) -> tuple[list[list[float]], list[float]]:
        """Cached camera poses as plain floats (R's rows, c), recomputed only after the joints
        moved (not copies: read only)."""
        if self._poses is None:
            mujoco.mj_camlight(self.model, self.data)
            xmat, xpos = self.data.cam_xmat.tolist(), self.data.cam_xpos.tolist()
            sx, sy, sz = OPENCV_FROM_MUJOCO_CAM.tolist()
            self._poses = {
                cam: ([[m[r] * sx, m[r + 1] * sy, m[r + 2] * sz] for r in (0, 3, 6)], xpos[i])
                for cam, i in self.index.cameras.items()
                for m in (xmat[i],)
            }
        return self._poses[camera]

    def project_floats(self, camera: str, point) -> tuple[float, float] | None:
        """`project` in plain floats, through the lens, without checks (it runs for every target
        candidate and detection): `camera` "left" or "right", `point` three floats."""
        rot, (cx, cy, cz) = self._pose(camera)
        dx, dy, dz = point[0] - cx, point[1] - cy, point[2] - cz
        r0, r1, r2 = rot
        z = dx * r0[2] + dy * r1[2] + dz * r2[2]  # camera frame: (p - c) @ R
        if z <= 1e-6:
            return None
        x, y = dx * r0[0] + dy * r1[0] + dz * r2[0], dx * r0[1] + dy * r1[1] + dz * r2[1]
        k = self._intrinsics[camera]
        coefficients = self._distortion[camera]
        if coefficients is not None:
            x, y = distort(coefficients, x / z, y / z)
            return k.fx * x + k.cx, k.fy * y + k.cy
        return k.fx * x / z + k.cx, k.fy * y / z + k.cy

    def head_rotation(self) -> np.ndarray:
        """World-from-head rotation (x forward, y left, z up), which the neck sets."""
        return self.data.xmat[self.index.head_body].reshape(3, 3).copy()

    def project(self, camera: str, point_world) -> np.ndarray | None:
        """True pixel of a world point in `camera`, or None when it is behind the camera."""
        pixel = self.project_floats(check_camera(camera), np.asarray(point_world, dtype=np.float64).tolist())
        return None if pixel is None else np.array(pixel)

    def ground_truth(self, cameras: bool = True) -> dict:
        """Everything a policy must not see: joint, rotor and output angles, the target's
        position, and (with `cameras`) each camera's pose and true intrinsics."""
        out = {
            "joint_deg": np.degrees(self.data.qpos[self.index.head_qpos]),
            "servo_shaft_deg": np.degrees(self._shaft),
            "servo_output_deg": np.degrees(self._servo_out_rad),
            "target_position": self.scene.target_position,
            "build_id": self.build_id,
        }
        for cam in CAMERAS if cameras else ():
            rot, centre = self.camera_pose(cam)
            out[cam] = {"R_world_cam": rot, "position": centre, "intrinsics": self.true_intrinsics(cam)}
        return out

    # ---- internals ------------------------------------------------------------------------
    def _apply_due_commands(self) -> None:
        """Commands due by now reach their servos (new pulses, new potentiometer draws)."""
        if not self._pending:
            return
        keep = []
        for due, mask, values in self._pending:
            if due <= self._tick:
                np.copyto(self._applied, values, where=mask)
            else:
                keep.append((due, mask, values))
        self._pending = keep
        self._electronics.set_pulse(pulse_quantised_rad(self._applied))

    def _update_head_joints(self) -> None:
        self._loop.update_joints()
        self._poses = None

    def _read_state(self) -> HeadState:
        t = self._tick / TICK_HZ
        xquat = self.data.xquat
        imu = np.array([self._imus[cam].read(xquat[self._imu_body[cam]], t) for cam in CAMERAS])
        return HeadState(
            time_s=t,
            tick=self._tick,
            motor_command=self._command.copy(),
            motor_applied=self._applied.copy(),
            imu_euler_deg=imu,
            imu_time_s=t,
        )

    def _renderer(self, size: tuple[int, int]) -> BinocularRenderer:
        if size not in self._renderers:
            margin = self._lens(size).margin
            self._renderers[size] = BinocularRenderer(self.model, size[0], size[1], CAMERAS, margin=margin)
        return self._renderers[size]

    def _lens(self, size: tuple[int, int]) -> LensMaps:
        if size not in self._lenses:
            self._lenses[size] = LensMaps({cam: self.true_intrinsics(cam, size) for cam in CAMERAS})
        return self._lenses[size]

    def _sensor(self, size: tuple[int, int]) -> SensorModel:
        if size not in self._sensors:
            self._sensors[size] = SensorModel(size[0], size[1], noise=self._sensor_noise)
        return self._sensors[size]


def _contiguous(indices: np.ndarray) -> slice:
    """A slice over consecutive indices, so that indexing MjData gives a live view."""
    start = int(indices[0])
    if not np.array_equal(indices, np.arange(start, start + len(indices))):
        raise ValueError("the servo joints and actuators must be declared consecutively in the MJCF")
    return slice(start, start + len(indices))
