"""`dijit identify`: fit one unit's build to the raw observations its calibration file keeps.

Reads a calibration file of format version 2 (`dijit calibrate` writes them), fits the build
(`dijit_gym.identify`) and writes it as a build file that `--build FILE` / `build="FILE"` loads
wherever a seed is accepted. Every input and the output path are checked before the fit.
"""

from __future__ import annotations

import dataclasses

from dijit_gym.head import MOTORS

NOT_FITTED = (
    "servo deadband, play, repeatability and load effects (a one-sided static sweep cannot tell them "
    "from the horn offsets; where each servo lands at each of the sweep's stops is fitted as a nuisance, "
    "not kept) and the neck (at home throughout the sweep): design values; the twin's IMUs therefore read "
    "the design neck's head pose, so train this unit's agents with --no-imu (docs/your_head.md)"
)
NOT_FITTED_WITH_TABLES = (
    "servo deadband, play, repeatability, breakaway and preload (both approaches come from below) and "
    "the neck (at home throughout the sweep): design values; each swept servo's overshoot share and "
    "potentiometer track error at the sweep's stops are the unit's (landing tables); the twin's IMUs read "
    "the design neck's head pose, so train this unit's agents with --no-imu (docs/your_head.md)"
)


def not_fitted(build) -> str:
    return NOT_FITTED_WITH_TABLES if build.landing_tables else NOT_FITTED


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "identify",
        help="fit a build's parameters to its calibration sweep (a per-unit twin)",
        description="Fit the link geometry, horn offsets, axis tilts, camera mounts, optical-centre offsets, "
        "principal points and lens distortion of the unit a calibration was taken on (and, from a sweep with a "
        "second approach, `dijit calibrate --landing-approach 10`, each swept servo's overshoot share and "
        "track error at the sweep's stops), by least squares on the ChArUco corners' reprojection error, "
        "and write the build file (load it with --build FILE).",
    )
    p.add_argument("--calibration", required=True, metavar="FILE", help="calibration file (`dijit calibrate`)")
    p.add_argument("--out", required=True, metavar="FILE", help="build file to write (.json)")
    p.add_argument("--name", default="identified", help="the build's name, the start of its build id")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def report(result, calibration) -> dict:
    """What the build file keeps of the identification."""
    return {
        "calibration_build_id": calibration.build_id,
        "image_size": list(calibration.image_size),
        "rms_px": result.rms_px,
        "design_rms_px": result.design_rms_px,
        "n_views": result.n_views,
        "n_corners": result.n_corners,
        "landing_rms_deg": result.landing_rms_deg,
        "duration_s": round(result.duration_s, 2),
        "parameters": [dataclasses.asdict(p) for p in result.parameters],
        "board_pose": {  # fitted, head base frame (OpenCV's ChArUco object frame)
            "rotation": result.board_pose.rotation.tolist(),
            "origin": result.board_pose.origin.tolist(),
        },
        "landing_tables": [
            {"motor": MOTORS[m].name, "stops": len(stops)} for m, stops, _, _ in result.build.landing_tables
        ],
        "not_fitted": not_fitted(result.build),
    }


def run(args) -> int:
    from baselines.homography.calibration_file import CalibrationMismatchError, load_calibration
    from dijit_gym.atomic import check_output_file
    from dijit_gym.identify.fit import check_observations, identify
    from dijit_gym.markers import BoardSpec
    from dijit_gym.sim import TWIN_VERSION
    from dijit_gym.sim.build_file import SUFFIX, save_build

    out = check_output_file(args.out, "build file", suffixes=(SUFFIX,))
    cal = load_calibration(args.calibration)
    if cal.twin_version is not None and cal.twin_version != TWIN_VERSION:  # None: taken on a real head
        raise CalibrationMismatchError(
            f"calibration file {args.calibration} was taken on twin version {cal.twin_version}, this is twin "
            f"version {TWIN_VERSION}; recalibrate (`dijit calibrate`)"
        )
    check_observations(cal.observations)
    board = BoardSpec(**cal.board) if cal.board else BoardSpec()
    result = identify(cal.observations, cal.image_size, board, name=args.name, progress=not args.no_progress)
    save_build(result.build, out, identification=report(result, cal))
    print(f"identified build {result.build.build_id} from calibration of {cal.build_id} in {result.duration_s:.1f} s")
    for cam in result.rms_px:
        print(
            f"  {cam}: reprojection RMS {result.rms_px[cam]:.2f} px (design build {result.design_rms_px[cam]:.2f} px), "
            f"{result.n_views[cam]} views, {result.n_corners[cam]} corners; servo landing at the sweep's stops "
            f"RMS {result.landing_rms_deg[cam]['pan']:.2f} deg pan, {result.landing_rms_deg[cam]['tilt']:.2f} deg tilt"
        )
    print(f"  {'parameter':34s} {'design':>11s} {'fitted':>11s} {'std err':>10s}")
    for p in result.parameters:
        if p.observed:
            print(f"  {p.name:34s} {p.design:11.5g} {p.value:11.5g} {p.se:10.3g} {p.unit}")
    hidden = [p.name for p in result.parameters if not p.observed]
    if hidden:
        print(f"  not observed by this sweep, kept at design: {', '.join(hidden)}")
    if result.build.landing_tables:
        fitted = ", ".join(f"{MOTORS[m].name} ({len(stops)} stops)" for m, stops, _, _ in result.build.landing_tables)
        print(f"  servo landing tables (overshoot share and track error at each stop): {fitted}")
    else:
        print("  servo landing tables: not fitted (one approach per view; `dijit calibrate --landing-approach 10`)")
    print(f"  not fitted: {not_fitted(result.build)}")
    print(f"wrote {out}")
    return 0
