"""Identification of realistic simulated builds from their default calibration sweep, as JSON.

For each build: the default sweep (5 deg steps, both cameras) at the given image size, then
`identify()`. Recorded per build: identification wall time (target, issue 11: both cameras at
most 60 s) and CPU time (this process's; on a shared machine the wall time counts others' work
too), per camera the reprojection RMS of the identified build beside the floor (the true build
with the board pose and the servos' landing offsets refitted as `identify` fits them, on the same
observations; target: within 1.2x) and the design build's, and
the share of observed parameters within one and within three reported standard errors of the
true ones (target: at least 90 % within their standard errors). With `--landing-approach DEG` the
sweep captures every view a second time after a longer approach and the servos' landing tables are
fitted too: per swept servo, the fitted overshoot share at the stops against the true one
(correlation, RMS error beside the true spread) and the track error at the stops (each less its
mean over the stops, which the horn offsets share). With `--homography` the paper's controller is
calibrated and scored (175 trials, seed 0, ArUco) on the identified build and on the true one
(target: mean primary errors within 0.1 deg).

Run: `MUJOCO_GL=egl .venv/bin/python benchmarks/bench_identify.py [--seeds 1 2 3] [--size 640 432]
[--landing-approach 10] [--homography] [--out results/identify.json]`.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from machine_info import emit, machine_info  # noqa: E402  (benchmarks/machine_info.py)

TARGET_WALL_S = 60.0
TARGET_RMS_RATIO = 1.2


def landing_table_errors(true, identified) -> dict:
    """Per fitted landing table (motor name): the fitted against the true share and track error at
    the stops."""
    from dijit_gym.head import MOTORS
    from dijit_gym.sim.servo import TRACK_GRID_DEG

    scale, track = true.overshoot_scale(), np.degrees(true.track_error_rad())
    out = {}
    for m, stops, factor, fitted_track in identified.landing_tables:
        at = np.searchsorted(TRACK_GRID_DEG, stops)
        share, fitted = true.overshoot[m] * scale[m, at], identified.overshoot[m] * np.asarray(factor)
        e_true, e_fit = track[m, at] - track[m, at].mean(), np.asarray(fitted_track) - np.mean(fitted_track)
        out[MOTORS[m].name] = {
            "stops": len(stops),
            "share_corr": round(float(np.corrcoef(share, fitted)[0, 1]), 3) if np.std(share) > 0 else None,
            "share_rms_error": round(float(np.sqrt(np.mean((fitted - share) ** 2))), 4),
            "share_sd_true": round(float(np.std(share)), 4),
            "track_rms_error_deg": round(float(np.sqrt(np.mean((e_fit - e_true) ** 2))), 3),
            "track_sd_true_deg": round(float(np.std(e_true)), 3),
        }
    return out


def homography_means(build) -> dict:
    """The homography's mean primary error per eye on `build`: calibrated afresh (the default
    sweep), the paper's 175 trials, seed 0, no repeatability protocol."""
    import tempfile

    from dijit_gym.evaluation.evaluate import evaluate
    from dijit_gym.evaluation.protocol import ProtocolConfig

    before = os.environ.get("DIJIT_GYM_CACHE")
    config = ProtocolConfig(repeat_positions=0, repeats=0)
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["DIJIT_GYM_CACHE"] = tmp  # a calibration of its own
        try:
            out_dir = os.path.join(tmp, "report")
            report, _ = evaluate("homography", build=build, out_dir=out_dir, config=config, progress=False)
        finally:
            if before is None:
                os.environ.pop("DIJIT_GYM_CACHE", None)
            else:
                os.environ["DIJIT_GYM_CACHE"] = before
    return {cam: round(report["eyes"][cam]["primary"]["mean_deg"], 4) for cam in ("left", "right")}


def run_one(seed: int, size: tuple[int, int], landing_approach: int = 0, homography: bool = False) -> dict:
    from baselines.homography.calibration import CalibrationConfig, calibrate
    from dijit_gym.identify.fit import identify, reprojection_rms
    from dijit_gym.identify.parameters import PARAMETERS, to_vector
    from dijit_gym.sim import BuildParams, SimHead

    true = BuildParams.from_seed(seed)
    with SimHead(true, image_size=size) as head:
        t0 = time.perf_counter()
        cal = calibrate(head, CalibrationConfig(landing_approach_deg=landing_approach), progress=False)
        calibrate_s = time.perf_counter() - t0
    cpu0 = time.process_time()
    result = identify(cal.observations, size, progress=False)
    identify_cpu_s = time.process_time() - cpu0  # this process's CPU time: less swayed by a shared machine
    floor = reprojection_rms(cal.observations, size, true)
    truth = dict(zip([p.name for p in PARAMETERS], to_vector(true)))
    observed = [p for p in result.parameters if p.observed]
    z = np.array([abs(p.value - truth[p.name]) / p.se for p in observed])
    row = {}
    if homography:
        on_twin, on_unit = homography_means(result.build), homography_means(true)
        row["homography_mean_deg"] = {"identified": on_twin, "true": on_unit}
        row["homography_gap_deg"] = {cam: round(on_twin[cam] - on_unit[cam], 4) for cam in on_unit}
    return row | {
        "build_seed": seed,
        "calibrate_s": round(calibrate_s, 2),
        "identify_s": round(result.duration_s, 2),
        "identify_cpu_s": round(identify_cpu_s, 2),
        "rms_px": {k: round(v, 3) for k, v in result.rms_px.items()},
        "floor_rms_px": {k: round(v, 3) for k, v in floor.items()},
        "design_rms_px": {k: round(v, 3) for k, v in result.design_rms_px.items()},
        "rms_over_floor": {k: round(result.rms_px[k] / floor[k], 3) for k in floor},
        "observed": len(observed),
        "of_parameters": len(result.parameters),
        "within_1_se": round(float(np.mean(z < 1)), 3),
        "within_3_se": round(float(np.mean(z < 3)), 3),
        # honest standard errors put 68 % within one and 90 % within 1.645 (the errors' RMS in SE: 1)
        "within_1645_se": round(float(np.mean(z < 1.645)), 3),
        "rms_error_in_se": round(float(np.sqrt(np.mean(z**2))), 3),
        "not_observed": [p.name for p in result.parameters if not p.observed],
        "landing_approach_deg": landing_approach,
        "landing_tables": landing_table_errors(true, result.build),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--size", type=int, nargs=2, default=(640, 432), metavar=("W", "H"))
    parser.add_argument("--landing-approach", type=int, default=0, metavar="DEG", help="second approach (0: none)")
    parser.add_argument("--homography", action="store_true", help="score the homography on both builds")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = [run_one(seed, tuple(args.size), args.landing_approach, args.homography) for seed in args.seeds]
    emit(
        {
            "benchmark": "identify",
            "machine": machine_info(),
            "image_size": list(args.size),
            "targets": {
                "identify_s": TARGET_WALL_S,
                "rms_over_floor": TARGET_RMS_RATIO,
                "within_1_se": 0.9,
                "homography_gap_deg": 0.1,
            },
            "builds": rows,
        },
        args.out,
    )


if __name__ == "__main__":
    main()
