"""report.json and the Markdown table that puts a policy's numbers beside the paper's.

report.json is a file a user keeps: it carries a format version, the build it was measured on,
the twin version it was measured on (`dijit_gym.sim.TWIN_VERSION`; null on a real head) and the
software that made it, holds every per-trial record (so the figures can be recomputed), and is
written atomically. `load_report` refuses a report of another twin version than the current one
(its figures describe a twin that behaves differently), unless told which version to accept.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from dijit_gym.atomic import atomic_write_text
from dijit_gym.evaluation import stats
from dijit_gym.head import CAMERAS

REPORT_FORMAT = "dijit-gym/evaluation-report"
REPORT_VERSION = 1

# The paper's figures (shared/paper/FACTS.md, from "Experimental Results"), real head, 175 trials.
PAPER = {
    "eyes": {
        "left": {
            "primary": {
                "mean_deg": 1.17,
                "std_deg": 0.86,
                "median_h_deg": 0.73,
                "median_v_deg": 0.29,
                "mean_h_deg": 1.03,
                "std_h_deg": 0.88,
                "mean_v_deg": 0.40,
                "std_v_deg": 0.36,
                "frac_lt_1": 0.55,
                "frac_lt_2": 0.85,
                "bins": {"0-6": 1.00, "6-12": 1.33, "12+": 1.56},
            },
            "corrective": {"mean_deg": 0.93, "bins": {"0-6": 0.82, "6-12": 0.98, "12+": 1.32}},
            "amplitude": {"max_deg": 19.08},
        },
        "right": {
            "primary": {
                "mean_deg": 1.14,
                "std_deg": 0.67,
                "median_h_deg": 0.80,
                "median_v_deg": 0.37,
                "mean_h_deg": 0.92,
                "std_h_deg": 0.69,
                "mean_v_deg": 0.49,
                "std_v_deg": 0.40,
                "frac_lt_1": 0.49,
                "frac_lt_2": 0.87,
                "bins": {"0-6": 0.92, "6-12": 1.50, "12+": 1.28},
            },
            "corrective": {"mean_deg": 0.95, "bins": {"0-6": 0.76, "6-12": 1.35, "12+": 1.16}},
            "amplitude": {"max_deg": 18.41},
        },
    },
    "repeatability": {
        "left": {
            "mean_amplitude_deg": 11.67,
            "mean_error_deg": 1.13,
            "sd_home_h_deg": 0.30,
            "sd_home_v_deg": 0.07,
            "sd_landing_h_deg": 0.36,
            "sd_landing_v_deg": 0.13,
        },
        "right": {
            "mean_amplitude_deg": 11.25,
            "mean_error_deg": 1.43,
            "sd_home_h_deg": 0.16,
            "sd_home_v_deg": 0.13,
            "sd_landing_h_deg": 0.22,
            "sd_landing_v_deg": 0.21,
        },
    },
    "compute_ms": 12.0,  # all four eye motors, AMD Ryzen 7 7700X
}


def build_report(
    *,
    policy: str,
    build_seed,
    build_id: str,
    trials: list[dict],
    repeatability: list[dict],
    protocol: dict,
    predict_ms: list[float] | None = None,
    extra: dict | None = None,
    twin_version: int | None = None,
) -> dict:
    """The report dict: summary figures, the paper's, and every record. `twin_version`: the
    simulated head's (`dijit_gym.sim.twin_version_of`), None for a real head."""
    summary = stats.trial_summary(trials)
    ms = sorted(predict_ms or [])
    timing = {
        "predict_calls": len(ms),
        "predict_mean_ms": _finite(sum(ms) / len(ms)) if ms else None,
        "predict_median_ms": _finite(ms[len(ms) // 2]) if ms else None,
        "predict_max_ms": _finite(ms[-1]) if ms else None,
    }
    return {
        "format": REPORT_FORMAT,
        "format_version": REPORT_VERSION,
        "policy": policy,
        "build_seed": build_seed,
        "build_id": build_id,
        "twin_version": twin_version,
        "trials": summary["trials"],
        "starts": summary["starts"],
        "eyes": summary["eyes"],
        "repeatability": stats.repeatability_summary(repeatability),
        "timing": timing,
        "protocol": protocol,
        "paper": PAPER,
        **(extra or {}),
        "records": trials,
        "repeatability_records": repeatability,
    }


def _finite(x):
    return x if isinstance(x, (int, float)) and math.isfinite(x) else None


def _jsonable(obj):
    """NaN and infinities as null (strict JSON), numpy scalars as Python numbers."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _jsonable(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def write_json(doc: dict, path: str | os.PathLike) -> Path:
    """Atomically: a temporary file in the same folder, then a rename."""
    return atomic_write_text(path, json.dumps(_jsonable(doc), indent=1, allow_nan=False))


CURRENT_TWIN = "current"


def load_report(path: str | os.PathLike, *, twin_version: int | str | None = CURRENT_TWIN) -> dict:
    """Read report.json; ValueError naming the file when it is not one, or when it was measured on
    another twin version than `twin_version` ("current": `dijit_gym.sim.TWIN_VERSION`; None:
    any). A real head's report (twin version null) is never refused for it."""
    path = Path(path)
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read evaluation report {path}: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != REPORT_FORMAT or doc.get("format_version") != REPORT_VERSION:
        raise ValueError(f"{path} is not a version-{REPORT_VERSION} dijit-gym evaluation report")
    # Reports written before twin versions were recorded have no field: all were measured on twin
    # version 0 (or on a real head).
    doc.setdefault("twin_version", 0)
    if twin_version == CURRENT_TWIN:
        from dijit_gym.sim import TWIN_VERSION

        twin_version = TWIN_VERSION
    measured = doc["twin_version"]
    if twin_version is not None and measured is not None and measured != twin_version:
        raise ValueError(
            f"evaluation report {path} was measured on twin version {measured}, not twin version "
            f"{twin_version}; re-evaluate (`dijit evaluate`) on this twin"
        )
    return doc


# ---- Markdown ----------------------------------------------------------------------------------

_ROWS = (
    ("mean error (deg)", "primary", "mean_deg", "deg"),
    ("std error (deg)", "primary", "std_deg", "deg"),
    ("median error (deg)", "primary", "median_deg", "deg"),
    ("mean horizontal (deg)", "primary", "mean_h_deg", "deg"),
    ("mean vertical (deg)", "primary", "mean_v_deg", "deg"),
    ("median horizontal (deg)", "primary", "median_h_deg", "deg"),
    ("median vertical (deg)", "primary", "median_v_deg", "deg"),
    ("share < 1 deg", "primary", "frac_lt_1", "pct"),
    ("share < 2 deg", "primary", "frac_lt_2", "pct"),
    ("mean, amplitude < 6 deg", "primary", ("bins", "0-6"), "deg"),
    ("mean, amplitude 6-12 deg", "primary", ("bins", "6-12"), "deg"),
    ("mean, amplitude > 12 deg", "primary", ("bins", "12+"), "deg"),
    ("after corrective: mean (deg)", "corrective", "mean_deg", "deg"),
    ("after corrective: < 6 deg", "corrective", ("bins", "0-6"), "deg"),
    ("after corrective: 6-12 deg", "corrective", ("bins", "6-12"), "deg"),
    ("after corrective: > 12 deg", "corrective", ("bins", "12+"), "deg"),
    ("after corrective: share < 2 deg", "corrective", "frac_lt_2", "pct"),
)

_REP_ROWS = (
    ("mean amplitude (deg)", "mean_amplitude_deg"),
    ("mean error (deg)", "mean_error_deg"),
    ("SD eccentricity at home, h (deg)", "sd_home_h_deg"),
    ("SD eccentricity at home, v (deg)", "sd_home_v_deg"),
    ("SD landing error, h (deg)", "sd_landing_h_deg"),
    ("SD landing error, v (deg)", "sd_landing_v_deg"),
)


def _get(summary: dict, phase: str, key):
    node = summary.get(phase, {})
    if isinstance(key, tuple):
        node = node.get(key[0], {}).get(key[1])
        return node.get("mean_deg") if isinstance(node, dict) else node
    return node.get(key)


def _fmt(x, kind: str = "deg") -> str:
    if x is None:
        return "n/a"
    return f"{100 * x:.0f} %" if kind == "pct" else f"{x:.2f}"


def markdown_table(report: dict) -> str:
    """The policy's figures beside the paper's, per eye; then repeatability."""
    eyes, paper = report["eyes"], PAPER["eyes"]
    head = f"### {report['policy']} on build {report['build_id']} ({report['trials']} trials"
    starts = report["starts"]
    head += f", {starts.get('home', 0)} from home, {starts.get('previous', 0)} from previous)\n\n"
    lines = [head, "| | paper left | sim left | paper right | sim right |", "|---|---|---|---|---|"]
    for label, phase, key, kind in _ROWS:
        cells = []
        for cam in CAMERAS:
            cells += [_fmt(_get(paper[cam], phase, key), kind), _fmt(_get(eyes[cam], phase, key), kind)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append(
        "| share corrected | n/a | "
        + _fmt(eyes["left"]["frac_corrected"], "pct")
        + " | n/a | "
        + _fmt(eyes["right"]["frac_corrected"], "pct")
        + " |"
    )
    lost = [eyes[cam].get("n_lost", 0) for cam in CAMERAS]
    lines.append(f"| trials lost by the detector (left out above) | n/a | {lost[0]} | n/a | {lost[1]} |")
    detector = report.get("detector") or report.get("protocol", {}).get("detector", "projection")
    lines += ["", f"Target detection: {detector}."]
    beyond = report.get("out_of_range_plans")
    if beyond is not None:
        counts = ", ".join(f"{cam} {beyond.get(cam, 0)}" for cam in CAMERAS)
        lines.append(f"Saccades planned beyond the calibrated range (all stages): {counts}.")
    rep = report.get("repeatability", {})
    if rep.get("positions"):
        lines += [
            "",
            f"Repeatability: {rep['positions']} positions x {rep['repeats']} saccades from home.",
            "",
            "| | paper left | sim left | paper right | sim right |",
            "|---|---|---|---|---|",
        ]
        for label, key in _REP_ROWS:
            cells = []
            for cam in CAMERAS:
                cells += [_fmt(PAPER["repeatability"][cam][key]), _fmt(rep["eyes"][cam][key])]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lost = [rep["eyes"][cam].get("n_lost", 0) for cam in CAMERAS]
        lines.append(f"| saccades lost by the detector (left out above) | n/a | {lost[0]} | n/a | {lost[1]} |")
    timing = report.get("timing", {})
    if timing.get("predict_mean_ms") is not None:
        lines += [
            "",
            f"predict(): mean {timing['predict_mean_ms']:.3f} ms, max {timing['predict_max_ms']:.3f} ms "
            f"per binocular saccade (paper: {PAPER['compute_ms']:.0f} ms on a Ryzen 7 7700X).",
        ]
    return "\n".join(lines) + "\n"


def write_markdown(report: dict, path: str | os.PathLike) -> Path:
    return atomic_write_text(path, markdown_table(report))
