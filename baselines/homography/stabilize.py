"""`homography-stabilize`: counter-rotation of the eyes against the neck (`Dijit/Stabilize-v3`),
the vestibulo-ocular reflex made of the head's own parts, through the calibrated homography map.

Per eye and tick, all in the camera's world orientation as its IMU reports it (yaw: pan, pitch:
tilt, positive looking down):
- where the target is: from each (late) detection, the IMU reading of the tick its frame was
  taken at plus the detection's angle off the image centre (nominal intrinsics); kept between
  detections, since the target stands still;
- where the camera points now: the IMU now;
- how much further the head turns before the eye's command takes effect: the neck commands
  (seen in `motors`) over the coming ticks, the neck running `NECK_LAG_TICKS` behind its
  command, converted to head yaw and pitch by the neck's nominal kinematics;
- the command: the eye state that turns the camera by (target - now - head turn to come),
  found by the calibrated map from the eye's pose now (`CameraMapping.locate`, as a saccade to
  the pixel that rotation would centre).
The IMUs close the loop on what the neck really did; the late detections correct what the IMUs
and the open-loop neck model get wrong (parallax: the eyes sit in front of the neck's axes).

Its eyes move in whole motor steps (about 0.7 deg of camera pan each, a 43 deg/s slip in the
tick it lands): it holds the error near 1 deg but its slip exceeds a still eye's, which slips at
the head's own speed. Smoother stabilisation is left to learned policies.

The policy knows only what a user of the real head knows: the observation, its calibration, the
env's configured visual latency, the paper's 33 ms right-eye delay and the neck's design.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from baselines.frame_batch import frame_batch
from baselines.homography.calibration_file import Calibration
from baselines.homography.mapping import SaccadeMapping
from baselines.homography.pursuit import COMMAND_DELAY_TICKS
from dijit_gym.camera_model import CameraIntrinsics
from dijit_gym.envs.actions import MotorActionMapping
from dijit_gym.head import CAMERAS, MOTOR_HI, MOTOR_INDEX, MOTOR_LO, PAN_TILT

NECK_PAN, NECK_LEFT, NECK_RIGHT = (MOTOR_INDEX[n] for n in ("neck_pan", "neck_left", "neck_right"))
# The neck's nominal kinematics (design): pan is direct drive; the side servos pitch the head
# through levers of ratio 0.75 (horn / lever radius: estimate), both positive pitching it up.
YAW_PER_PAN_DEG = 1.0
PITCH_PER_SIDE_DEG = -0.75  # IMU pitch is positive looking down
# Tuned on build 0 (a grid over the first 3 episodes of `dijit evaluate --task stabilize --seed 0`;
# a deadbeat gain of 1 made the eyes jitter by whole motor steps, which costs slip):
NECK_LAG_TICKS = 2  # estimate: the loaded neck servo runs about two ticks behind its command
HOLD_DEG = 0.6  # estimate: an eye moves when its aim is most of a motor step away (hysteresis)
FEEDBACK_GAIN = 0.5  # estimate: the share of the IMU-measured error corrected per tick (1: deadbeat, jitters)
IMU_ROW = {"yaw": 2, "pitch": 1}


class HomographyStabilizePolicy:
    """stable-baselines3's `predict()` for `Dijit/Stabilize-v3`; see the module docstring."""

    def __init__(
        self,
        calibration: Calibration,
        action_mapping: MotorActionMapping,
        image_size: tuple[int, int],
        *,
        latency_ticks: int,
    ):
        if latency_ticks < 0:
            raise ValueError(f"latency_ticks must be >= 0, got {latency_ticks!r}")
        self.calibration = calibration
        self.mapping = SaccadeMapping(calibration)
        self.action_mapping = action_mapping
        self.intrinsics = CameraIntrinsics.from_sensor(*image_size)
        self.latency_ticks = int(latency_ticks)
        self._episodes: dict[int, dict] = {}

    @classmethod
    def from_env(cls, env, *, calibration: Calibration | None = None, path=None, progress: bool = False):
        """For a `Dijit/Stabilize-v3` env: its head's stored calibration (calibrating it if none)."""
        from baselines.homography.policy import load_or_calibrate
        from dijit_gym.sim import twin_version_of

        base = env.unwrapped
        if base.task != "stabilize":
            raise ValueError(
                f"homography-stabilize drives task 'stabilize' (Dijit/Stabilize-v3), not task {base.task!r}"
            )
        calibration = calibration or load_or_calibrate(base.head, path=path, progress=progress)
        calibration.check_matches(base.head.build_id, tuple(base.head.image_size), twin_version_of(base.head))
        return cls(
            calibration, base.action_mapping, tuple(base.head.image_size), latency_ticks=base.task_model.latency_ticks
        )

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """One observation or a batch; `state` counts each env's ticks (SB3's recurrent slot)."""
        f = frame_batch(observation, state, episode_start)
        actions = []
        for b in range(f.n):
            current = np.rint(f.motors[b]).astype(np.int64)
            command = self.motor_command(b, f.target_px[b], f.visible[b], current, f.imu[b], bool(f.starts[b]))
            actions.append(self.action_mapping.to_action(command, current))
        action = np.stack(actions)
        return (action if f.batched else action[0]), f.ticks + 1

    def motor_command(self, env_index: int, target_px, visible, current: np.ndarray, imu, start: bool) -> np.ndarray:
        """The 9-motor command from this tick's observation (the neck's part is the task's)."""
        depth = self.latency_ticks + max(COMMAND_DELAY_TICKS.values()) + NECK_LAG_TICKS + 2
        if start or env_index not in self._episodes:
            self._episodes[env_index] = {"motors": deque(maxlen=depth), "imu": deque(maxlen=depth), "aim": {}}
        episode = self._episodes[env_index]
        episode["motors"].append(current)
        episode["imu"].append(imu)
        motors, imus, aims = episode["motors"], episode["imu"], episode["aim"]
        k = self.intrinsics
        out = current.copy()
        for e, cam in enumerate(CAMERAS):
            if visible[e] > 0.5:  # the target's world direction, from the frame's tick
                then = imus[-1 - min(self.latency_ticks, len(imus) - 1)][e]
                right = math.degrees(math.atan((target_px[e][0] - k.cx) / k.fx))
                down = math.degrees(math.atan((target_px[e][1] - k.cy) / k.fy))
                aims[cam] = (then[IMU_ROW["yaw"]] - right, then[IMU_ROW["pitch"]] + down)
            if cam not in aims:
                continue  # nothing seen yet: hold this eye
            delay = COMMAND_DELAY_TICKS[cam]
            yaw_turn, pitch_turn = _head_turn(motors, 1 + delay)
            turn_yaw = FEEDBACK_GAIN * _wrap(aims[cam][0] - imu[e][IMU_ROW["yaw"]]) - yaw_turn
            turn_pitch = FEEDBACK_GAIN * (aims[cam][1] - imu[e][IMU_ROW["pitch"]]) - pitch_turn
            pixel = (
                k.cx - k.fx * math.tan(math.radians(turn_yaw)),
                k.cy + k.fy * math.tan(math.radians(turn_pitch)),
            )
            ip, it = PAN_TILT[cam]
            pose = motors[-1 - min(delay, len(motors) - 1)]  # the eye's pose now: its command `delay` ago
            state, _ = self.mapping.cameras[cam].locate(pixel, float(pose[ip]), float(pose[it]))
            for motor, value in zip((ip, it), state.tolist()):
                if abs(value - current[motor]) >= HOLD_DEG:
                    out[motor] = round(value)
        return np.clip(out, MOTOR_LO, MOTOR_HI)


def _head_turn(motors: deque, ahead: int) -> tuple[float, float]:
    """How far (yaw, pitch deg) the head turns over the next `ahead` ticks: the neck, running
    `NECK_LAG_TICKS` behind its commands, covers the commands from then to now (extrapolated by
    their latest velocity where `ahead` reaches past the last command)."""

    def neck_at(offset: int) -> np.ndarray:  # the neck command `offset` ticks from now (<= 0: seen)
        latest = len(motors) - 1
        index = latest + offset
        if index <= latest:
            m = motors[max(index, 0)]
            return np.array([m[NECK_PAN], (m[NECK_LEFT] + m[NECK_RIGHT]) / 2], dtype=np.float64)
        now, before = neck_at(0), neck_at(-1)
        return now + (now - before) * (index - latest)

    delta = neck_at(ahead - NECK_LAG_TICKS) - neck_at(-NECK_LAG_TICKS)
    return YAW_PER_PAN_DEG * float(delta[0]), PITCH_PER_SIDE_DEG * float(delta[1])


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0
