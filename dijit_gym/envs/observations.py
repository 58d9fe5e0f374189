"""Observation spaces and their contents for each `obs_mode`; image helpers for render()."""

from __future__ import annotations

import cv2
import numpy as np
from gymnasium import spaces

from dijit_gym.head import CAMERAS, MOTOR_HI, MOTOR_LO, Head, OpticalSettings

OBS_MODES = ("features", "pixels", "both")


def observation_space(mode: str, image_size, obs_image_size) -> spaces.Dict:
    width, height = image_size
    lo = np.array([[-width, -height]] * 2, np.float32)
    hi = np.array([[2 * width, 2 * height]] * 2, np.float32)
    out = {"motors": spaces.Box(MOTOR_LO.astype(np.float32), MOTOR_HI.astype(np.float32), dtype=np.float32)}
    if mode in ("features", "both"):
        out["target_px"] = spaces.Box(lo, hi, dtype=np.float32)
        out["target_visible"] = spaces.Box(0.0, 1.0, (2,), np.float32)
        out["imu"] = spaces.Box(-180.0, 180.0, (2, 3), np.float32)
    if mode in ("pixels", "both"):
        w, h = obs_image_size
        for cam in CAMERAS:
            out[cam] = spaces.Box(0, 255, (h, w, 3), np.uint8)
    return spaces.Dict(out)


def build(mode: str, head: Head, pixels: dict, images: dict | None) -> dict:
    """The observation dict; every array is a fresh copy (check_env rejects reused buffers)."""
    state = head.state
    obs = {"motors": state.motor_command.astype(np.float32)}
    if mode in ("features", "both"):
        width, height = head.image_size
        px, seen = [], []
        for cam in CAMERAS:
            p = pixels.get(cam)
            if p is None:
                px.append(((width - 1) / 2, (height - 1) / 2))
            else:
                u, v = p.tolist() if isinstance(p, np.ndarray) else p
                px.append((min(max(u, -width), 2 * width), min(max(v, -height), 2 * height)))
            seen.append(0.0 if p is None else 1.0)
        obs["target_px"] = np.array(px, np.float32)
        obs["target_visible"] = np.array(seen, np.float32)
        obs["imu"] = np.minimum(np.maximum(state.imu_euler_deg, -180), 180).astype(np.float32)
    if images is not None:
        for cam in CAMERAS:
            obs[cam] = np.array(images[cam], dtype=np.uint8, copy=True)
    return obs


def resize_images(images: dict, size) -> dict:
    return {cam: cv2.resize(img, tuple(size), interpolation=cv2.INTER_AREA) for cam, img in images.items()}


def side_by_side(images: dict, gap: int = 4) -> np.ndarray:
    """Both eyes in one frame, left eye on the left, a crosshair at each image centre."""
    frames = []
    for cam in CAMERAS:
        img = np.ascontiguousarray(images[cam]).copy()
        h, w = img.shape[:2]
        c = (w // 2, h // 2)
        size = max(4, w // 40)
        cv2.line(img, (c[0] - size, c[1]), (c[0] + size, c[1]), (255, 40, 40), 1)
        cv2.line(img, (c[0], c[1] - size), (c[0], c[1] + size), (255, 40, 40), 1)
        frames.append(img)
    spacer = np.full((frames[0].shape[0], gap, 3), 255, np.uint8)
    return np.concatenate([frames[0], spacer, frames[1]], axis=1)


def _span(a: float, lo: float, hi: float, log: bool) -> float:
    """-1..1 onto [lo, hi], linearly or on a log scale; -1 and +1 give lo and hi exactly, and the
    result is clipped to [lo, hi] (the log map's rounding may land an ulp outside the range that
    OpticalSettings enforces)."""
    t = (float(a) + 1.0) / 2.0
    if t <= 0.0 or t >= 1.0:
        return lo if t <= 0.0 else hi
    value = float(np.exp(np.log(lo) + t * (np.log(hi) - np.log(lo)))) if log else lo + t * (hi - lo)
    return min(max(value, lo), hi)


def optics_from_action(row: np.ndarray) -> OpticalSettings:
    """One camera's optics from six values in [-1, 1]: focus and exposure on a log scale, gain
    linear in dB, white-balance gains on a log scale."""
    s = OpticalSettings
    return OpticalSettings(
        focus_m=_span(row[0], *s.FOCUS_RANGE, log=True),
        exposure_ms=_span(row[1], *s.EXPOSURE_RANGE, log=True),
        gain_db=_span(row[2], *s.GAIN_RANGE, log=False),
        white_balance=tuple(_span(x, *s.WB_RANGE, log=True) for x in row[3:6]),
    )
