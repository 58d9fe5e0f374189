"""Gymnasium wrappers the agents train behind: scaled features, and protocol-planned resets.

`scale_features` is a pure function of the env's raw observation, so a loaded policy applies
exactly what training applied (`agents.policy`), on a single observation or a batch.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.config import FEATURE_KEYS
from dijit_gym.camera_model import CameraIntrinsics
from dijit_gym.evaluation.protocol import ProtocolConfig, place_target
from dijit_gym.head import MOTOR_HI, MOTOR_LO

# Scaled offsets reach +/-1 at the horizontal image edge (half the ~40 deg field of view).
HALF_FOV_TAN = float(np.tan(np.radians(20.0)))
IMU_SCALE_DEG = 45.0
FEATURE_NORM_KEYS = ("target_offset", "motors", "imu")  # target_visible is a flag: left as it is


def motor_scale() -> tuple[np.ndarray, np.ndarray]:
    """Each motor's range centre and half-width, degrees (dijit_gym.head.MOTOR_LO, MOTOR_HI)."""
    centre = (MOTOR_LO + MOTOR_HI).astype(np.float32) / 2
    half = (MOTOR_HI - MOTOR_LO).astype(np.float32) / 2
    return centre, half


def scale_features(obs: dict, image_size: tuple[int, int], keys: tuple[str, ...] = FEATURE_KEYS) -> dict:
    """Raw features (pixels, servo degrees, IMU degrees) -> numbers of order one.

    target_offset: (target pixel - image centre) / fx / tan(20 deg), per eye, the tangent of the
    target's angle off the nominal optical axis, as the paper takes the image centre for the
    principal point; motors: over each motor's range; imu: deg / 45. Works on batches too.
    `keys`: the features to keep (FEATURE_KEYS: all).
    """
    k = CameraIntrinsics.from_sensor(*image_size)
    centre = np.array(k.center, dtype=np.float32)
    focal = np.array([k.fx, k.fy], dtype=np.float32)
    m_centre, m_half = motor_scale()
    scaled = {
        "target_offset": ((np.asarray(obs["target_px"], np.float32) - centre) / focal / HALF_FOV_TAN).astype(
            np.float32
        ),
        "target_visible": np.asarray(obs["target_visible"], np.float32),
        "motors": ((np.asarray(obs["motors"], np.float32) - m_centre) / m_half).astype(np.float32),
        "imu": (np.asarray(obs["imu"], np.float32) / IMU_SCALE_DEG).astype(np.float32),
    }
    return {key: scaled[key] for key in keys}


def scaled_feature_space(keys: tuple[str, ...] = FEATURE_KEYS) -> spaces.Dict:
    big = 5.0  # offsets of a target up to a whole image outside the view, as the env may report
    boxes = {
        "target_offset": spaces.Box(-big, big, (2, 2), np.float32),
        "target_visible": spaces.Box(0.0, 1.0, (2,), np.float32),
        "motors": spaces.Box(-1.0, 1.0, (9,), np.float32),
        "imu": spaces.Box(-4.0, 4.0, (2, 3), np.float32),
    }
    return spaces.Dict({key: boxes[key] for key in keys})


class ScaledFeatures(gym.ObservationWrapper):
    """The features agent's view: `scale_features` of a features-mode `Dijit/Fixation-v3`."""

    def __init__(self, env: gym.Env, keys: tuple[str, ...] = FEATURE_KEYS):
        super().__init__(env)
        if set(env.observation_space.spaces) != {"target_px", "target_visible", "motors", "imu"}:
            raise ValueError("ScaledFeatures needs obs_mode='features'")
        self.image_size = tuple(env.unwrapped.head.image_size)
        self.keys = tuple(keys)
        self.observation_space = scaled_feature_space(self.keys)

    def observation(self, observation):
        return scale_features(observation, self.image_size, self.keys)


class DropInfos(gym.Wrapper):
    """Empty infos. For RLlib's training, which reads none: a Dijit step's info (ground truth,
    reward terms, per-eye errors) would otherwise be merged by the vector env, stored in every
    episode and shipped from the env runners to the learner."""

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed, options=options)[0], {}

    def step(self, action):
        return (*self.env.step(action)[:4], {})


class HistoryStack:
    """The last `length` observations of one env, stacked per key on a new first axis (oldest
    first); after a reset the first observation fills every slot."""

    def __init__(self, length: int):
        self.length = length
        self._stack: dict[str, np.ndarray] | None = None

    def push(self, obs: dict, start: bool) -> dict:
        if start or self._stack is None:
            self._stack = {k: np.repeat(np.asarray(v)[None], self.length, axis=0) for k, v in obs.items()}
        else:
            for k, v in obs.items():
                self._stack[k] = np.concatenate([self._stack[k][1:], np.asarray(v)[None]], axis=0)
        return {k: v.copy() for k, v in self._stack.items()}


def stacked_space(space: spaces.Dict, length: int) -> spaces.Dict:
    """`space` with each Box repeated `length` times along a new first axis."""
    return spaces.Dict(
        {
            k: spaces.Box(np.repeat(b.low[None], length, 0), np.repeat(b.high[None], length, 0), dtype=b.dtype)
            for k, b in space.spaces.items()
        }
    )


class FeatureHistory(gym.Wrapper):
    """The features agent's view with memory: its last `length` scaled observations (a target that
    moves, seen late, needs more than the latest frame)."""

    def __init__(self, env: gym.Env, length: int):
        super().__init__(env)
        self.stack = HistoryStack(length)
        self.observation_space = stacked_space(env.observation_space, length)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.stack.push(obs, start=True), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self.stack.push(obs, start=False), reward, terminated, truncated, info


class WideAmplitudes(gym.Wrapper):
    """Training targets: with probability `prob`, an amplitude uniform in `amplitude_deg` instead of
    the paper's bins (58 % below 6 deg), so the large saccades get their share of the data."""

    def __init__(self, env: gym.Env, prob: float, amplitude_deg=(0.3, 20.0), tries: int = 8):
        super().__init__(env)
        if not 0 <= prob <= 1:
            raise ValueError(f"wide-amplitude probability must be in [0, 1], got {prob!r}")
        self.prob, self.amplitude_deg, self.tries = float(prob), tuple(amplitude_deg), int(tries)

    def reset(self, *, seed=None, options=None):
        if seed is not None or options or self.prob == 0 or self.np_random.random() >= self.prob:
            return self.env.reset(seed=seed, options=options)
        for _ in range(self.tries):
            target = {"amplitude_deg": float(self.np_random.uniform(*self.amplitude_deg))}
            try:
                return self.env.reset(options={"target": target})
            except ValueError:  # not in view of both cameras from this start: another amplitude
                continue
        return self.env.reset()


class ProtocolResets(gym.Wrapper):
    """Resets follow a trial plan of the paper's protocol (`plan_trials`), cycling through it.

    Each reset places the planned target from the planned start (home or the previous fixation);
    a target the env cannot place from there is placed as the evaluation harness places it
    (`place_target`: other directions, then other depths and amplitudes of its bin, then from
    home). Used by the evaluation during training.
    """

    def __init__(self, env: gym.Env, plan: list[dict], seed: int = 0, config=None):
        super().__init__(env)
        if not plan:
            raise ValueError("ProtocolResets needs a non-empty trial plan")
        self.plan = list(plan)
        self.config = config or ProtocolConfig()
        self._next = 0
        self._rng = np.random.default_rng([seed, 31])
        self._seeded = False

    def reset(self, *, seed=None, options=None):
        if not self._seeded or seed is not None:
            self.env.reset(seed=seed)  # seed the head once; trials continue from there
            self._seeded = True
        spec = self.plan[self._next % len(self.plan)]
        self._next += 1
        target = {key: spec[key] for key in ("amplitude_deg", "direction_deg", "depth_m")}
        obs, info, _used = place_target(self.env, spec["start"], target, self._rng, self.config, spec.get("bin"))
        return obs, info

    def restart(self) -> None:
        """Back to the first trial of the plan (each evaluation scores the same trials)."""
        self._next = 0
