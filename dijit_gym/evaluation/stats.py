"""The paper's statistics over per-trial records: pure functions, no env, no policy.

A trial record is a dict (it goes into report.json as is):
    {"index": int, "start": "home" | "previous", "steps": int, "bin": int (planned; optional),
     "left":  {"amplitude_deg", "primary_deg", "primary_h_deg", "primary_v_deg",
               "corrective_deg", "corrective_h_deg", "corrective_v_deg", "corrected": bool,
               "lost": None | "start" | "primary" | "corrective" (optional)},
     "right": {...}}
`corrective_*` is the error after the corrective saccade where one was made, else the primary
error (the paper's "after a corrective saccade" figures are over all trials). `lost`: the stage at
which the detector lost a target that was in the eye's image (`protocol`); such a trial is
counted in that eye's `n_lost` and left out of all of that eye's figures, primary and corrective
alike (so both are over the same trials); records without the key (older reports) are not lost.

A repeatability record is
    {"position": int, "repeat": int,
     "left": {"amplitude_deg", "home_h_deg", "home_v_deg", "error_deg", "error_h_deg", "error_v_deg"},
     "right": {...}}
with signed horizontal/vertical angles (target eccentricity at home, landing error after the
primary saccade), since a spread is asked of them; a record lost in an eye (its `lost` set) is
left out of that eye's figures and counted in its `n_lost`.

Standard deviations are sample SDs (ddof = 1); missing values (NaN: a target not seen) are left
out; undefined numbers (an empty bin) are None.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from dijit_gym.envs.targets import BIN_LABELS, amplitude_bin
from dijit_gym.head import CAMERAS

PHASES = ("primary", "corrective")


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _finite(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return x[np.isfinite(x)]


def _mean(x: np.ndarray) -> float | None:
    x = _finite(x)
    return _num(np.mean(x)) if x.size else None


def _median(x: np.ndarray) -> float | None:
    x = _finite(x)
    return _num(np.median(x)) if x.size else None


def _sd(x: np.ndarray) -> float | None:
    x = _finite(x)
    return _num(np.std(x, ddof=1)) if x.size >= 2 else None


def error_summary(total, horizontal, vertical, amplitude) -> dict:
    """Mean, SD and median error, horizontal and vertical, shares below 1 and 2 deg, per bin."""
    total, h, v, amp = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (total, horizontal, vertical, amplitude))
    if not (total.size == h.size == v.size == amp.size):
        raise ValueError("total, horizontal, vertical and amplitude must have one value per trial")
    bins = np.array([amplitude_bin(a) for a in amp], dtype=object)
    return {
        "n": int(total.size),
        "mean_deg": _mean(total),
        "std_deg": _sd(total),
        "median_deg": _median(total),
        "mean_h_deg": _mean(h),
        "std_h_deg": _sd(h),
        "median_h_deg": _median(h),
        "mean_v_deg": _mean(v),
        "std_v_deg": _sd(v),
        "median_v_deg": _median(v),
        "frac_lt_1": _mean((total < 1.0).astype(float)),
        "frac_lt_2": _mean((total < 2.0).astype(float)),
        "max_deg": _num(total.max()) if total.size else None,
        "bins": {
            label: {"n": int((bins == label).sum()), "mean_deg": _mean(total[bins == label])} for label in BIN_LABELS
        },
    }


def _column(records: Sequence[dict], cam: str, key: str) -> np.ndarray:
    return np.array([np.nan if r[cam][key] is None else float(r[cam][key]) for r in records], dtype=np.float64)


def is_lost(record: dict, cam: str) -> bool:
    """Whether the detector lost this record's target in `cam` (see the module docstring)."""
    return bool(record[cam].get("lost"))


def eye_summary(records: Sequence[dict], cam: str) -> dict:
    """One eye over trial records: primary and corrective summaries, amplitudes, share corrected,
    over the trials whose target that eye did not lose; `n_lost` counts the others."""
    kept = [r for r in records if not is_lost(r, cam)]
    n_lost = len(records) - len(kept)
    records = kept
    amp = _column(records, cam, "amplitude_deg")
    out = {}
    for phase in PHASES:
        out[phase] = error_summary(
            _column(records, cam, f"{phase}_deg"),
            _column(records, cam, f"{phase}_h_deg"),
            _column(records, cam, f"{phase}_v_deg"),
            amp,
        )
    corrected = np.array([bool(r[cam]["corrected"]) for r in records], dtype=float)
    out["amplitude"] = {
        "mean_deg": _mean(amp),
        "max_deg": _num(amp.max()) if amp.size else None,
        "bins": {label: _mean(np.array([amplitude_bin(a) == label for a in amp], dtype=float)) for label in BIN_LABELS},
    }
    out["frac_corrected"] = _mean(corrected)
    out["n_lost"] = n_lost
    return out


def trial_summary(records: Sequence[dict]) -> dict:
    """The `eyes` part of report.json, plus trial counts by start."""
    if not records:
        raise ValueError("no trial records to summarise")
    starts = [r["start"] for r in records]
    return {
        "trials": len(records),
        "starts": {s: starts.count(s) for s in ("home", "previous")},
        "eyes": {cam: eye_summary(records, cam) for cam in CAMERAS},
    }


def repeatability_summary(records: Sequence[dict]) -> dict:
    """The paper's repeatability figures per eye: mean amplitude and error, and the SDs (h/v) of
    the target's eccentricity at home and of the landing errors, per position, averaged."""
    if not records:
        return {"positions": 0, "repeats": 0, "eyes": {}}
    positions = sorted({int(r["position"]) for r in records})
    groups = {p: [r for r in records if int(r["position"]) == p] for p in positions}
    eyes = {}
    for cam in CAMERAS:
        kept = [r for r in records if not is_lost(r, cam)]
        kept_groups = {p: [r for r in g if not is_lost(r, cam)] for p, g in groups.items()}

        def mean_sd(key: str, cam=cam, kept_groups=kept_groups) -> float | None:
            sds = [_sd(_column(g, cam, key)) for g in kept_groups.values() if g]
            sds = [s for s in sds if s is not None]
            return _mean(np.array(sds)) if sds else None

        eyes[cam] = {
            "n_lost": len(records) - len(kept),
            "mean_amplitude_deg": _mean(_column(kept, cam, "amplitude_deg")),
            "mean_error_deg": _mean(_column(kept, cam, "error_deg")),
            "sd_home_h_deg": mean_sd("home_h_deg"),
            "sd_home_v_deg": mean_sd("home_v_deg"),
            "sd_landing_h_deg": mean_sd("error_h_deg"),
            "sd_landing_v_deg": mean_sd("error_v_deg"),
        }
    return {
        "positions": len(positions),
        "repeats": int(round(len(records) / len(positions))),
        "eyes": eyes,
    }
