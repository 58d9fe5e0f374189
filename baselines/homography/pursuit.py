"""`homography-pursuit`: the homography controller made to follow a moving target (`Dijit/Pursuit-v3`).

Each tick, per eye, the (delayed) detection is mapped through the calibrated homography map to
the motor state that would have fixated it: the nearest c_k from the eye's state when the frame
was taken, refined by the map's local Jacobian (`CameraMapping.locate`). Those states, one per
tick, trace the target in motor space; a line fitted to the last few of them gives its position
and velocity there. The command is the predicted state at the time the command takes effect:
the latest position plus velocity times (visual latency + the eye's own command delay + one
tick) -- a saccade to the latency-compensated prediction, with velocity feed-forward. A jump
away from the fitted line (a target step) restarts the fit, so the next command is a catch-up
saccade. An eye whose target is not visible holds.

The policy knows only what a user of the real head knows: the observation, its calibration, the
env's configured visual latency and the paper's 33 ms right-eye delay.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from baselines.frame_batch import frame_batch
from baselines.homography.calibration_file import Calibration
from baselines.homography.mapping import SaccadeMapping
from dijit_gym.envs.actions import MotorActionMapping
from dijit_gym.head import CAMERAS, MOTOR_HI, MOTOR_LO, PAN_TILT, TICK_HZ

# paper: "The right camera starts moving 33 ms after the left camera" (2 ticks at 60 Hz)
COMMAND_DELAY_TICKS = {"left": 0, "right": round(0.033 * TICK_HZ)}
# Tuned on build 0 (the first 8 episodes of `dijit evaluate --task pursuit --seed 0`, default
# latency): a shorter fit, a smaller jump or a larger hold made the right eye (33 ms later, so a
# longer loop) oscillate on the servos' play.
FIT_TICKS = 10  # estimate: 167 ms of detections for the line fit
HOLD_DEG = 0.8  # estimate: an eye moves when its aim is most of a motor step away (hysteresis)
JUMP_DEG = 6.0  # estimate: a detection this far (motor deg) off the fitted line is a new target path


class _EyeTrack:
    """One eye's recent target states (motor space), one per tick, and the line through them."""

    def __init__(self, fit_ticks: int = FIT_TICKS):
        self.ticks: deque = deque(maxlen=fit_ticks)
        self.states: deque = deque(maxlen=fit_ticks)

    def add(self, tick: int, state: np.ndarray) -> None:
        if self.states and np.max(np.abs(self.predict(tick) - state)) > JUMP_DEG:
            self.ticks.clear()
            self.states.clear()
        self.ticks.append(tick)
        self.states.append(state)

    def line(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(tick, state, velocity per tick) of the least-squares line through the kept states,
        at their mean tick (the latest state and no velocity with fewer than 3)."""
        if len(self.ticks) < 3:
            return self.ticks[-1], self.states[-1], np.zeros(2)
        t = np.asarray(self.ticks, dtype=np.float64)
        x = np.asarray(self.states)
        t_mean, x_mean = t.mean(), x.mean(axis=0)
        return t_mean, x_mean, ((t - t_mean) @ (x - x_mean)) / float((t - t_mean) @ (t - t_mean))

    def predict(self, tick: int) -> np.ndarray:
        t0, x0, velocity = self.line()
        return x0 + velocity * (tick - t0)


class HomographyPursuitPolicy:
    """stable-baselines3's `predict()` for `Dijit/Pursuit-v3`; see the module docstring."""

    def __init__(self, calibration: Calibration, action_mapping: MotorActionMapping, *, latency_ticks: int):
        if latency_ticks < 0:
            raise ValueError(f"latency_ticks must be >= 0, got {latency_ticks!r}")
        self.calibration = calibration
        self.mapping = SaccadeMapping(calibration)
        self.action_mapping = action_mapping
        self.latency_ticks = int(latency_ticks)
        self._episodes: dict[int, dict] = {}

    @classmethod
    def from_env(cls, env, *, calibration: Calibration | None = None, path=None, progress: bool = False):
        """For a `Dijit/Pursuit-v3` env: its head's stored calibration (calibrating it if none)."""
        from baselines.homography.policy import load_or_calibrate
        from dijit_gym.sim import twin_version_of

        base = env.unwrapped
        latency = getattr(base.task_model, "latency_ticks", None)
        if base.task != "pursuit" or latency is None:
            raise ValueError(f"homography-pursuit drives task 'pursuit' (Dijit/Pursuit-v3), not task {base.task!r}")
        calibration = calibration or load_or_calibrate(base.head, path=path, progress=progress)
        calibration.check_matches(base.head.build_id, tuple(base.head.image_size), twin_version_of(base.head))
        return cls(calibration, base.action_mapping, latency_ticks=latency)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """One observation or a batch; `state` counts each env's ticks (SB3's recurrent slot)."""
        f = frame_batch(observation, state, episode_start)
        actions = []
        for b in range(f.n):
            current = np.rint(f.motors[b]).astype(np.int64)
            command = self.motor_command(b, int(f.ticks[b]), f.target_px[b], f.visible[b], current, bool(f.starts[b]))
            actions.append(self.action_mapping.to_action(command, current))
        action = np.stack(actions)
        return (action if f.batched else action[0]), f.ticks + 1

    def motor_command(self, env_index: int, tick: int, target_px, visible, current: np.ndarray, start: bool):
        """The 9-motor command at `tick` of this env's episode from its (delayed) detections."""
        if start or env_index not in self._episodes:
            self._episodes[env_index] = {
                "motors": deque(maxlen=self.latency_ticks + max(COMMAND_DELAY_TICKS.values()) + 1),
                "tracks": {},
            }
        episode = self._episodes[env_index]
        history = episode["motors"]
        history.append(current)
        out = current.copy()
        seen_at = tick - self.latency_ticks  # the tick the detections were taken at
        for e, cam in enumerate(CAMERAS):
            track = episode["tracks"].setdefault(cam, _EyeTrack(FIT_TICKS))
            delay = COMMAND_DELAY_TICKS[cam]
            if visible[e] > 0.5:
                # The eye's pose when the frame was taken: the command sent `delay` ticks before it.
                back = min(self.latency_ticks + delay, len(history) - 1)
                pose = history[-1 - back]
                ip, it = PAN_TILT[cam]
                target_state, _ = self.mapping.cameras[cam].locate(target_px[e], float(pose[ip]), float(pose[it]))
                track.add(seen_at, target_state)
            if not track.states:
                continue  # nothing seen yet: hold this eye
            ip, it = PAN_TILT[cam]
            aim = track.predict(tick + 1 + delay)
            for motor, value in zip((ip, it), aim.tolist()):
                if abs(value - current[motor]) >= HOLD_DEG:  # within it, hold: no dithering on the 1 deg steps
                    out[motor] = round(value)
        return np.clip(out, MOTOR_LO, MOTOR_HI)
