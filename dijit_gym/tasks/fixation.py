"""The fixation task (`Dijit/Fixation-v3`, `Dijit/FixationFrames-v3`): a binocular saccade to an
ArUco marker placed in both views, scored by the paper's error (angle of the landing point
from the image centre), with the paper's corrective-saccade rule under saccade control."""

from __future__ import annotations

import logging
import math

import numpy as np

from dijit_gym.camera_model import PixelError, angle_from_center
from dijit_gym.envs.targets import TargetDistribution, gaze_basis, head_frame_angles, rotate_towards
from dijit_gym.head import CAMERAS, PAN_TILT, Head, simulation_access
from dijit_gym.markers import TARGET
from dijit_gym.tasks.base import ALL_ENV_KWARGS, EnvSettings, Metric, Task, TaskSpec

log = logging.getLogger(__name__)
EYE_MOTORS = ("left_pan", "left_tilt", "right_pan", "right_tilt")
NECK_MOTORS = ("neck_pan", "neck_left", "neck_right")


# The whole marker plate in view, as an experimenter places it: its half-diagonal (it may face
# the eyes at a slant) at the target's depth, never less than 6 % of the image width and never
# more than 30 % of its height: the whole plate down to ~0.45 m (the protocol's nearest depth);
# nearer, where the eyes' vergence alone puts a centred target 10 deg out, part of it may be cut.
PLATE_HALF_EXTENT = 0.75


def _in_view_margin_px(k, depth_m: float) -> float:
    """How far inside the image border a target's centre must be for its whole plate to show."""
    plate_px = PLATE_HALF_EXTENT * TARGET.plate_m / depth_m * k.fx
    return max(0.06 * k.width, min(plate_px, 0.3 * k.height))


class FixationTask(Task):
    """Arguments are checked by `DijitEnv` (their meaning: its docstring's Arguments table)."""

    takes_target_option = True
    env_kwargs = ALL_ENV_KWARGS
    metrics = (
        Metric("primary_error_deg", "deg", "the paper's error after the primary saccade", per="trial"),
        Metric(
            "final_error_deg", "deg", "the error after the corrective saccade (the primary's where none)", per="trial"
        ),
    )
    main_metric = "primary_error_deg"
    baseline_policy = "homography"

    @classmethod
    def from_env(cls, settings: EnvSettings, **kwargs) -> FixationTask:
        return cls(**{f: getattr(settings, f) for f in settings.__dataclass_fields__}, **kwargs)

    def episode_metrics(self, infos) -> dict[str, float]:
        """A trial's errors: after its first step (primary) and its last (final)."""
        out = {}
        for cam in CAMERAS:
            out[f"{cam}_primary_error_deg"] = float(infos[0][f"{cam}_error_deg"])
            out[f"{cam}_final_error_deg"] = float(infos[-1][f"{cam}_error_deg"])
        return out

    def __init__(
        self,
        *,
        control: str,
        neck: bool,
        corrective: str,
        corrective_threshold_deg: float,
        lost_target_error_deg: float,
        targets: TargetDistribution,
        target_wait_s: float,
    ):
        self.motors = EYE_MOTORS + (NECK_MOTORS if neck else ())
        self.control, self.corrective = control, corrective
        self.corrective_threshold_deg = corrective_threshold_deg
        self.lost_target_error_deg = lost_target_error_deg
        self.targets = targets
        self.target_wait_s = target_wait_s
        self._start = "home"
        self._primary_error: dict[str, float] = {}
        self._amplitude: dict[str, float] = {}

    # ---- Task hooks -----------------------------------------------------------------------
    def reset(self, head: Head, rng: np.random.Generator, target: dict | None, start: str) -> tuple[str, dict, dict]:
        self._start = start
        self._place_target(head, rng, target)
        if target and "amplitude_bin_deg" in target:
            self._check_amplitude_bin(head, target["amplitude_bin_deg"])
        pixels = head.locate_target()
        self._amplitude = {cam: self._error_of(head, cam, pixels.get(cam))[0].total_deg for cam in CAMERAS}
        return self._start, pixels, {"amplitude_deg": dict(self._amplitude)}

    def adjust_command(self, values: np.ndarray, current: np.ndarray, step: int) -> np.ndarray:
        if self.control == "saccade" and step == 1 and self.corrective == "if_needed":
            for cam in CAMERAS:  # an eye already on target holds still
                if self._primary_error.get(cam, np.inf) <= self.corrective_threshold_deg:
                    values[list(PAN_TILT[cam])] = current[list(PAN_TILT[cam])]
        return values

    def detect(self, head: Head) -> dict:
        return head.locate_target()

    def score(self, head: Head, pixels: dict, step: int) -> tuple[float, bool, dict]:
        info = {"saccade_index": step, "start": self._start}
        errors = {}
        for cam in CAMERAS:
            err, lost = self._error_of(head, cam, pixels.get(cam))
            errors[cam] = err.total_deg
            info[f"{cam}_error_deg"] = err.total_deg
            info[f"{cam}_error_h_deg"] = err.horizontal_deg
            info[f"{cam}_error_v_deg"] = err.vertical_deg
            info[f"{cam}_amplitude_deg"] = self._amplitude[cam]
            info[f"{cam}_target_lost"] = lost
        info["reward_terms"] = {f"{cam}_error": -errors[cam] / 2 for cam in CAMERAS}
        reward = float(sum(info["reward_terms"].values()))
        terminated = self._terminated(errors, step + 1)
        if step == 0:
            self._primary_error = errors
        return reward, terminated, info

    # ---- internals ------------------------------------------------------------------------
    def _terminated(self, errors: dict[str, float], steps_done: int) -> bool:
        if self.control == "frame":
            return False
        if steps_done >= 2 or self.corrective == "never":
            return True
        if self.corrective == "if_needed":
            return all(e <= self.corrective_threshold_deg for e in errors.values())
        return False

    def _error_of(self, head: Head, cam: str, pixel):
        """The paper's error for one eye; a lost target is charged its true angle when known."""
        lost = pixel is None
        access = simulation_access(head) if lost else None
        if access is not None:
            pixel = access.head.project(cam, access.target_position)
        if pixel is None:
            big = self.lost_target_error_deg
            return PixelError(big, big, big), True
        return angle_from_center(head.intrinsics(cam), pixel), lost

    def _place_target(self, head: Head, rng: np.random.Generator, spec: dict | None) -> None:
        scene = simulation_access(head)
        if scene is None:
            self._wait_for_target(head)  # the real head: the experimenter places the marker
            return
        spec = spec or {}  # checked by check_reset_options
        if "position" in spec:
            scene.place_target(spec["position"])
            return
        for attempt in range(30):
            if attempt == 1 and self._start == "previous":
                head.home()  # the gaze wandered where no target fits: start from home
                self._start = "home"
            position = self._sample_target(head, rng, spec)
            if position is not None:
                scene.place_target(position)
                return
        raise ValueError(
            f"no target position with {spec} is in view of both cameras and inside "
            f"the target region {self.targets.region_deg} deg"
        )

    def _check_amplitude_bin(self, head: Head, bin_deg: tuple[float, float]) -> None:
        """TargetOutsideBin unless each eye's true amplitude is in the bin, give or take
        BIN_TOLERANCE_DEG; checked before the (costly) capture and detection. Without simulation
        access (the real head: the person placed the marker) there is nothing to check."""
        access = simulation_access(head)
        if access is None:
            return
        lo, hi = bin_deg
        for cam in CAMERAS:
            pixel = access.head.project(cam, access.target_position)
            amplitude = math.inf if pixel is None else angle_from_center(head.intrinsics(cam), pixel).total_deg
            if not lo - BIN_TOLERANCE_DEG <= amplitude < hi + BIN_TOLERANCE_DEG:
                raise TargetOutsideBin(f"the {cam} eye's amplitude {amplitude:.2f} deg is outside {lo:g}-{hi:g} deg")

    def _wait_for_target(self, head: Head) -> None:
        """A head without simulation access: wait until the person's marker is in both views."""
        for tick in range(max(1, int(self.target_wait_s * head.tick_hz))):
            if all(p is not None for p in head.locate_target().values()):
                return
            if tick == 0:
                log.warning(
                    "waiting up to %g s for the ArUco target marker in view of both cameras; place it "
                    "in front of the head",
                    self.target_wait_s,
                )
            head.tick()
        raise RuntimeError(
            f"no target marker seen by both cameras within {self.target_wait_s} s; place the ArUco "
            "marker (dijit_gym.markers.TARGET) in view of both cameras"
        )

    def _sample_target(self, head: Head, rng: np.random.Generator, spec: dict, tries: int = 12) -> np.ndarray | None:
        """Draw up to `tries` candidate positions and return the first that fits, or None.

        A candidate lies `amplitude` deg from the cyclopean gaze towards image direction
        `direction`, at `depth`. It fits when both cameras see it, it is inside the target
        region, and (when no amplitude is given) the eyes' mean amplitude falls in the drawn bin:
        the bins then hold per eye, vergence included. (One candidate at a time, in plain
        floats: from home three in four fit, so this is far cheaper than a numpy batch.)
        """
        sim = simulation_access(head).head  # only called where _place_target found the access
        lo, hi = self.targets.sample_bin(rng)
        # Vergence adds to the cyclopean amplitude, so propose a little below the bin as well.
        amp_lo = max(0.0, lo - 3.0)
        depth_lo, depth_hi = self.targets.depth_m
        region_pan, region_tilt = self.targets.region_deg
        (rot_l, centre_l), (rot_r, centre_r) = (sim.camera_pose(cam) for cam in CAMERAS)
        cos_divergence = float(rot_l[:, 2] @ rot_r[:, 2])
        rot_l, rot_r, centre_l, centre_r = rot_l.tolist(), rot_r.tolist(), centre_l.tolist(), centre_r.tolist()
        optical_axis_l, optical_axis_r = [row[2] for row in rot_l], [row[2] for row in rot_r]
        basis = gaze_basis(
            [a + b for a, b in zip(optical_axis_l, optical_axis_r)], [-(a[1] + b[1]) for a, b in zip(rot_l, rot_r)]
        )
        eye_x, eye_y, eye_z = ((a + b) / 2 for a, b in zip(centre_l, centre_r))
        head_rot = sim.head_rotation().tolist()
        gaze_pan, gaze_tilt = head_frame_angles(basis[0], head_rot)
        reach = (spec["amplitude_deg"] if "amplitude_deg" in spec else hi) + 2.0  # 2 deg: sphere vs plane
        if math.hypot(max(abs(gaze_pan) - region_pan, 0.0), max(abs(gaze_tilt) - region_tilt, 0.0)) > reach:
            return None  # the gaze is too far out for any candidate to land inside the region
        # Eyes whose axes diverge by more than twice the bin (plus the most vergence a target at the
        # near depth asks for) cannot both land within it: each is off by half the divergence.
        divergence = math.degrees(math.acos(min(1.0, cos_divergence)))
        max_vergence = 2 * math.degrees(math.atan(math.dist(centre_l, centre_r) / 2 / depth_lo))
        if "amplitude_deg" not in spec and divergence > 2 * hi + max_vergence + 2.0:
            return None
        intrinsics = [head.intrinsics(cam) for cam in CAMERAS]
        for u_amp, u_dir, u_depth in rng.random((tries, 3)).tolist():
            amp = spec["amplitude_deg"] if "amplitude_deg" in spec else amp_lo + u_amp * (hi - amp_lo)
            direction = spec["direction_deg"] if "direction_deg" in spec else 360.0 * u_dir
            depth = float(spec["depth_m"] if "depth_m" in spec else depth_lo + u_depth * (depth_hi - depth_lo))
            ray = rotate_towards(basis, float(amp), float(direction))
            pan, tilt = head_frame_angles(ray, head_rot)
            if abs(pan) > region_pan or abs(tilt) > region_tilt:
                continue
            position = (eye_x + depth * ray[0], eye_y + depth * ray[1], eye_z + depth * ray[2])
            amplitudes = []
            for cam, k in zip(CAMERAS, intrinsics):
                pixel = sim.project_floats(cam, position)
                if pixel is None or not k.in_image(pixel, margin=_in_view_margin_px(k, depth)):
                    break
                amplitudes.append(angle_from_center(k, pixel).total_deg)
            else:
                if "amplitude_deg" in spec or lo <= (amplitudes[0] + amplitudes[1]) / 2 < hi:
                    return np.array(position)
        return None


class TargetOutsideBin(ValueError):
    """A reset's target landed outside its `amplitude_bin_deg` (the target was placed)."""


# The protocol tests the detected amplitude against the bin after the reset; the true one checked
# here differs from it by the detector's error (hundredths of a degree), far below this.
BIN_TOLERANCE_DEG = 0.5

SPEC = TaskSpec(name="fixation", task=FixationTask, env_name="Dijit/Fixation", paper_protocol=True)
