"""Up-front checks for DijitEnv's arguments, reset options and actions.

Each raises one clear error naming what is allowed: TypeError for a value of the wrong kind,
ValueError for a value out of its range, before the env does any work with it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

import numpy as np
from gymnasium import spaces

from dijit_gym.envs.targets import AMPLITUDE_RANGE_DEG, DEPTH_RANGE_M

TARGET_KEYS = ("amplitude_deg", "direction_deg", "depth_m", "amplitude_bin_deg")
STARTS = ("home", "previous")


def brief(value, limit: int = 100) -> str:
    """A value's repr on one line, cut to `limit` characters (error messages stay one line)."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_choice(name: str, value, allowed: tuple) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {brief(value)}")


def check_real(name: str, value, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False) -> float:
    """A finite real number in [lo, hi] (or (lo, hi] with `lo_open`), as a float."""
    if math.isfinite(hi):
        allowed = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
    elif math.isfinite(lo):
        allowed = f"a finite number {'>' if lo_open else '>='} {lo:g}"
    else:
        allowed = "a finite number"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be {allowed}, got {brief(value)}")
    v = float(value)
    if not (math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi):
        raise ValueError(f"{name} must be {allowed}, got {brief(value)}")
    return v


def check_range(name: str, value, limits: tuple[float, float], positive: bool = False) -> tuple[float, float]:
    """(lo, hi) with lo <= hi inside `limits` (lo > 0 where `positive`)."""
    allowed = f"(lo, hi) with {limits[0]:g} {'<' if positive else '<='} lo <= hi <= {limits[1]:g}"
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {allowed}, got {brief(value)}") from None
    lo = check_real(name, lo, limits[0], limits[1], lo_open=positive)
    hi = check_real(name, hi, limits[0], limits[1], lo_open=positive)
    if lo > hi:
        raise ValueError(f"{name} must be {allowed}, got {brief(value)}")
    return lo, hi


def check_int(name: str, value, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {brief(value)}")
    return int(value)


def check_bool(name: str, value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {brief(value)}")
    return bool(value)


def check_optional_dict(name: str, value) -> dict:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be a dict of keyword arguments or None, got {type(value).__name__}")
    return dict(value)


def check_depth_range(value) -> tuple[float, float]:
    """target_depth_m: (near, far) with near <= far, both within DEPTH_RANGE_M."""
    near, far = DEPTH_RANGE_M
    allowed = f"(near, far) in metres with {near:g} <= near <= far <= {far:g}"
    try:
        pair = tuple(value)
    except TypeError:
        raise TypeError(f"target_depth_m must be {allowed}, got {brief(value)}") from None
    if len(pair) != 2:
        raise ValueError(f"target_depth_m must be {allowed}, got {brief(value)}")
    lo, hi = (check_real("target_depth_m", v, near, far) for v in pair)
    if lo > hi:
        raise ValueError(f"target_depth_m must be {allowed}, got {brief(value)}")
    return lo, hi


def check_reset_options(options, check_target=None) -> dict:
    """reset()'s options: {"start": "home"|"previous", "target": {...}}, every value checked
    (the target by `check_target`, the task's own check; fixation's `check_target_spec` by default)."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"reset options must be a dict with keys 'start', 'target', got {type(options).__name__}")
    unknown = set(options) - {"start", "target"}
    if unknown:
        raise ValueError(f"unknown reset options {sorted(map(str, unknown))}; allowed: 'start', 'target'")
    out = dict(options)
    if out.get("start") is not None:
        check_choice("start", out["start"], STARTS)
    if out.get("target") is not None:
        out["target"] = (check_target or check_target_spec)(out["target"])
    return out


def check_target_spec(spec) -> dict:
    """A target option: {"amplitude_deg", "direction_deg", "depth_m", "amplitude_bin_deg"} (any
    subset) or {"position"}."""
    shapes = f"{{{', '.join(map(repr, TARGET_KEYS))}}} (any of them) or {{'position': (x, y, z)}}"
    if not isinstance(spec, Mapping):
        raise TypeError(f"reset option 'target' must be a dict {shapes}, got {brief(spec)}")
    keys = set(spec)
    if "position" in keys:
        if keys != {"position"}:
            raise ValueError(f"reset option 'target' with 'position' takes no other keys; allowed: {shapes}")
        try:
            position = np.asarray(spec["position"])
        except ValueError:
            position = np.asarray(None)
        if position.shape != (3,) or position.dtype.kind not in "iuf" or not np.all(np.isfinite(position)):
            raise ValueError(f"target position must be 3 finite numbers (x, y, z world metres), got {brief(position)}")
        return {"position": position.astype(np.float64)}
    unknown = keys - set(TARGET_KEYS)
    if unknown:
        raise ValueError(f"unknown target keys {sorted(map(str, unknown))}; allowed: {shapes}")
    out = {}
    if "amplitude_deg" in spec:
        out["amplitude_deg"] = check_real("target amplitude_deg", spec["amplitude_deg"], *AMPLITUDE_RANGE_DEG)
    if "direction_deg" in spec:
        out["direction_deg"] = check_real("target direction_deg", spec["direction_deg"])
    if "depth_m" in spec:
        out["depth_m"] = check_real("target depth_m", spec["depth_m"], *DEPTH_RANGE_M)
    if "amplitude_bin_deg" in spec:
        out["amplitude_bin_deg"] = _check_bin(spec["amplitude_bin_deg"])
    return out


def _check_bin(value) -> tuple[float, float]:
    allowed = "a pair (low, high) of degrees with 0 <= low < high"
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ValueError(f"target amplitude_bin_deg must be {allowed}, got {brief(value)}")
    lo = check_real("target amplitude_bin_deg low", value[0], 0.0, math.inf)
    hi = check_real("target amplitude_bin_deg high", value[1], 0.0, math.inf)
    if not lo < hi:
        raise ValueError(f"target amplitude_bin_deg must be {allowed}, got {brief(value)}")
    return lo, hi


def check_box_action(action, space: spaces.Box) -> tuple[np.ndarray, bool]:
    """The action as float64 in [-1, 1] (every action Box here spans that), and whether it was
    clipped. Real numbers of the Box's shape only: complex, boolean, text or object values, a
    wrong shape, NaN and infinities raise ValueError."""
    expected = f"real numbers of shape {space.shape}"
    try:
        arr = np.asarray(action)
    except ValueError:  # a ragged nesting
        raise ValueError(f"action must be {expected}, got {brief(action)}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"action must be {expected}, got dtype {arr.dtype}: {brief(action)}")
    if arr.shape != space.shape:
        raise ValueError(f"action must have shape {space.shape}, got {arr.shape}")
    arr = arr.astype(np.float64)
    top, bottom = float(arr.max()), float(arr.min())
    if not (math.isfinite(top) and math.isfinite(bottom)):
        raise ValueError(f"action must be finite numbers, got {brief(arr)}")
    if -1.0 <= bottom and top <= 1.0:
        return arr, False
    return np.minimum(np.maximum(arr, -1.0), 1.0), True
