"""The shape of the homography controller's error against the targets of issue 10, per build.

Runs the paper's protocol (`evaluate("homography", ...)` and `evaluate("naive", ...)`) on each
build as drawn, or as a variant (`VARIANTS`, or `--set` for single values per motor kind), and
prints JSON: per build and eye, each target statistic, its band and whether it is met, and the
same averaged over the builds. About a minute a build here with ArUco detection (each calibrates
afresh); `--detector projection` is faster.

Usage: python benchmarks/shape_targets.py BUILD... [--variant NAME] [--detector D] [--set KEY=VALUE ...]
  BUILD: a build seed or 'nominal'; KEY: one of SETTINGS (a value per motor kind).
"""

import argparse
import contextlib
import dataclasses
import json
import os
import sys
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")


from dijit_gym.evaluation.evaluate import evaluate  # noqa: E402
from dijit_gym.evaluation.protocol import DETECTORS, ProtocolConfig  # noqa: E402
from dijit_gym.evaluation.report import PAPER  # noqa: E402
from dijit_gym.head import MOTORS  # noqa: E402
from dijit_gym.sim.build import BuildParams, make_build, motor_kind, parse_build, per_motor  # noqa: E402

# What `--set` can change: build field and motor kind.
SETTINGS = {
    "overtravel_pan": ("overtravel", "pan"),
    "overtravel_tilt": ("overtravel", "tilt"),
    "preload_tilt": ("preload", "tilt"),
    "overshoot_pan": ("overshoot", "pan"),
    "overshoot_tilt": ("overshoot", "tilt"),
    "overshoot_cv_pan": ("overshoot_cv", "pan"),
    "overshoot_cv_tilt": ("overshoot_cv", "tilt"),
    "track_pan_deg": ("track_sd_deg", "pan"),
    "track_tilt_deg": ("track_sd_deg", "tilt"),
    "breakaway_pan_deg": ("breakaway_deg", "pan"),
    "breakaway_tilt_deg": ("breakaway_deg", "tilt"),
    "repeatability_pan_deg": ("repeatability_deg", "pan"),
    "repeatability_tilt_deg": ("repeatability_deg", "tilt"),
    "backlash_pan_deg": ("backlash_deg", "pan"),
}
# Named variants: settings applied on top of each build as drawn.
VARIANTS = {
    "drawn": {},
    # The frame's inertial overtravel in the play (zero in drawn builds: it lowers the error).
    "overtravel": {"overtravel_pan": 0.05, "overtravel_tilt": 0.05},
}
# The paper's figures, as the evaluation report quotes them.
PAPER_MEAN = {cam: PAPER["eyes"][cam]["primary"]["mean_deg"] for cam in ("left", "right")}
REPEAT_SDS = ("sd_home_h_deg", "sd_home_v_deg", "sd_landing_h_deg", "sd_landing_v_deg")
PAPER_REPEAT = {cam: {key: PAPER["repeatability"][cam][key] for key in REPEAT_SDS} for cam in ("left", "right")}
EYES = ("left", "right")


def apply_settings(build: BuildParams, settings: dict, label: str) -> BuildParams:
    """`build` with each setting's motor kind set to its value, under a name of its own."""
    if not settings:
        return build
    changes = {}
    for key, value in settings.items():
        field, kind = SETTINGS[key]
        current = changes.get(field, getattr(build, field))
        changes[field] = tuple(
            float(value) if motor_kind(spec.name) == kind else current[i] for i, spec in enumerate(MOTORS)
        )
    return dataclasses.replace(build, name=f"{build.name}-{label}", **changes)


def _stat(value: float, lo: float | None, hi: float | None) -> dict:
    met = (lo is None or value >= lo) and (hi is None or value <= hi)
    return {"value": round(value, 4), "band": [lo, hi], "met": bool(met)}


def eye_statistics(report: dict, naive: dict, cam: str) -> dict:
    """Each target statistic of one eye, with its band (issue 10, Targets) and whether it is met."""
    primary = report["eyes"][cam]["primary"]
    mean = primary["mean_deg"]
    bins = primary["bins"]
    out = {
        "primary_mean_deg": _stat(mean, PAPER_MEAN[cam] - 0.2, PAPER_MEAN[cam] + 0.25),
        "fig5_ratio_12+_over_0-6": _stat(bins["12+"]["mean_deg"] / bins["0-6"]["mean_deg"], 1.25, None),
        "corrective_mean_deg": _stat(report["eyes"][cam]["corrective"]["mean_deg"], 0.75, 1.10),
        "frac_lt_1": _stat(primary["frac_lt_1"], 0.42, 0.65),
        "frac_lt_2": _stat(primary["frac_lt_2"], 0.75, 0.95),
        "std_over_mean": _stat(primary["std_deg"] / mean, 0.58, None),
    }
    repeat = report["repeatability"]["eyes"][cam]
    for key, paper in PAPER_REPEAT[cam].items():
        out[key] = _stat(repeat[key], 0.5 * paper, 2.0 * paper)
    out["naive_over_homography"] = _stat(naive["eyes"][cam]["primary"]["mean_deg"] / mean, 2.0, None)
    out["max_deg"] = {"value": round(primary["max_deg"], 3)}
    # Not a target, a diagnosis: the trials that got a corrective saccade, before and after it.
    corrected = [r[cam] for r in report["records"] if r[cam].get("corrected")]
    out["corrected_share"] = {"value": round(len(corrected) / max(1, len(report["records"])), 4)}
    for key, field in (("corrected_primary_mean_deg", "primary_deg"), ("corrected_after_mean_deg", "corrective_deg")):
        values = [r[field] for r in corrected]
        out[key] = {"value": round(sum(values) / len(values), 4) if values else float("nan")}
    return out


@contextlib.contextmanager
def fresh_calibration_cache():
    """A temporary folder as the calibration cache (every variant calibrated afresh, no files
    kept); the caller's DIJIT_GYM_CACHE is restored afterwards."""
    before = os.environ.get("DIJIT_GYM_CACHE")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["DIJIT_GYM_CACHE"] = tmp
        try:
            yield tmp
        finally:
            if before is None:
                os.environ.pop("DIJIT_GYM_CACHE", None)
            else:
                os.environ["DIJIT_GYM_CACHE"] = before


def run(builds: list, settings: dict, label: str, detector: str = ProtocolConfig.detector) -> dict:
    out = {"variant": label, "settings": settings, "detector": detector, "builds": {}}
    config = ProtocolConfig(detector=detector)
    with fresh_calibration_cache() as tmp:
        for b in builds:
            build = apply_settings(make_build(b), settings, label)
            reports = {}
            for policy in ("homography", "naive"):
                where = os.path.join(tmp, f"{build.name}-{policy}")
                reports[policy], _ = evaluate(policy, build=build, out_dir=where, config=config, progress=False)
            stats = {cam: eye_statistics(reports["homography"], reports["naive"], cam) for cam in EYES}
            out["builds"][build.name] = {"build_id": build.build_id, "eyes": stats}
    out["mean_over_builds"] = _mean_over_builds(out["builds"])
    return out


def _mean_over_builds(per_build: dict) -> dict:
    first = next(iter(per_build.values()))["eyes"]
    mean = {}
    for cam in EYES:
        mean[cam] = {}
        for key, stat in first[cam].items():
            value = sum(b["eyes"][cam][key]["value"] for b in per_build.values()) / len(per_build)
            mean[cam][key] = _stat(value, *stat["band"]) if "band" in stat else {"value": round(value, 4)}
        mean[cam]["targets_met"] = sum(s["met"] for s in mean[cam].values() if "met" in s)
    return mean


def _setting(text: str) -> tuple[str, float]:
    key, _, value = text.partition("=")
    if key not in SETTINGS:
        raise ValueError(f"--set key must be one of {sorted(SETTINGS)}, got {key!r}")
    try:
        return key, float(value)
    except ValueError:
        raise ValueError(f"--set {key} needs a number, got {value!r}") from None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("builds", nargs="+", help="build seeds or 'nominal'")
    parser.add_argument("--variant", default="drawn", help=f"one of {sorted(VARIANTS)}")
    parser.add_argument(
        "--detector", default=ProtocolConfig.detector, choices=DETECTORS, help="the protocol's detector"
    )
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=f"KEY: {sorted(SETTINGS)}")
    args = parser.parse_args(argv)
    try:
        if args.variant not in VARIANTS:
            raise ValueError(f"--variant must be one of {sorted(VARIANTS)}, got {args.variant!r}")
        builds = [parse_build(b) for b in args.builds]
        extra = dict(_setting(s) for s in args.set)
        settings = {**VARIANTS[args.variant], **extra}
        label = args.variant + "".join(f"-{k}{v:g}" for k, v in extra.items())
        for field in {SETTINGS[k][0] for k in settings}:  # check values before any protocol runs
            apply_settings(make_build(builds[0]), {k: v for k, v in settings.items() if SETTINGS[k][0] == field}, "x")
    except ValueError as exc:
        print(f"shape_targets: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(run(builds, settings, label, args.detector), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["VARIANTS", "SETTINGS", "apply_settings", "eye_statistics", "per_motor", "run"]
