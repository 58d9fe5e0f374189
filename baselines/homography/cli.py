"""`dijit calibrate`: collect the homography calibration of one head and store it.

Every output path is checked before the sweep; against a head on a serial port (`--backend
hardware`) the camera source is chosen with `--cameras` (twin for `dijit emulator`).
"""

from __future__ import annotations

import argparse
import math


def register(subparsers) -> None:
    from baselines.homography import defaults
    from dijit_gym.evaluation.cli import add_backend_arguments, add_build_arguments

    p = subparsers.add_parser(
        "calibrate",
        help="calibrate a head for the homography saccade controller",
        description="Step both eyes' pan and tilt motors over a grid with the ChArUco board in view, "
        "detect its corners, fit one homography per view and store the calibration of this build "
        "(default: the user cache, ~/.cache/dijit-gym/calibrations).",
    )
    add_build_arguments(p)
    p.add_argument(
        "--out",
        "--calibration",
        dest="out",
        default=None,
        metavar="PATH",
        help="where to write the calibration file (default: the user cache)",
    )
    p.add_argument(
        "--step-deg",
        type=int,
        default=defaults.STEP_DEG,
        help=f"motor step between views (default {defaults.STEP_DEG})",
    )
    p.add_argument(
        "--pan-range",
        type=int,
        nargs=2,
        default=defaults.PAN_RANGE,
        metavar=("LOW", "HIGH"),
        help=f"pan motor values to cover (default {defaults.PAN_RANGE[0]} {defaults.PAN_RANGE[1]})",
    )
    p.add_argument(
        "--tilt-range",
        type=int,
        nargs=2,
        default=defaults.TILT_RANGE,
        metavar=("LOW", "HIGH"),
        help=f"tilt motor values to cover (default {defaults.TILT_RANGE[0]} {defaults.TILT_RANGE[1]})",
    )
    p.add_argument(
        "--landing-approach",
        type=int,
        default=0,
        metavar="DEG",
        help="also capture every view after a longer approach from DEG below (4-10; doubles the "
        "sweep), so that `dijit identify` can fit how far each servo lands short at each stop "
        "(default 0: one approach, 3 deg)",
    )
    p.add_argument(
        "--board-wait-s",
        type=positive_seconds,
        default=60.0,
        metavar="S",
        help="on a head without simulation access (the real one): how long to wait, at home, for the "
        "ChArUco board to be seen before failing (default 60)",
    )
    add_backend_arguments(p)
    p.add_argument("--save-images", default=None, metavar="DIR", help="also keep every view's images (PNG)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text!r}")
    return value


def run(args) -> int:
    import gymnasium as gym

    from baselines.homography.calibration import CalibrationConfig, calibrate
    from baselines.homography.calibration_file import default_calibration_path, save_calibration
    from dijit_gym import FIXATION_ID  # importing dijit_gym registers the ids
    from dijit_gym.atomic import check_output_dir, check_output_file
    from dijit_gym.evaluation.cli import build_of, hardware_env_kwargs
    from dijit_gym.sim import twin_version_of

    config = CalibrationConfig(
        step_deg=args.step_deg,
        pan_range=tuple(args.pan_range),
        tilt_range=tuple(args.tilt_range),
        landing_approach_deg=args.landing_approach,
    )
    env_kw = hardware_env_kwargs(args)
    if args.out is not None:
        check_output_file(args.out, "calibration file")
    if args.save_images is not None:
        check_output_dir(args.save_images, "image folder", replaceable=lambda _: True)
    build = build_of(args)
    build_kw = {} if env_kw else ({"build": build} if isinstance(build, str) else {"build_seed": build})
    env = gym.make(FIXATION_ID, image_size=tuple(args.image_size), backend=args.backend, **build_kw, **env_kw)
    try:
        head = env.unwrapped.head
        path = check_output_file(
            args.out or default_calibration_path(head.build_id, head.image_size, twin_version_of(head)),
            "calibration file",
        )
        cal = calibrate(
            head, config, progress=not args.no_progress, image_dir=args.save_images, board_wait_s=args.board_wait_s
        )
    finally:
        env.close()
    path = save_calibration(cal, path)
    n_views = sum(c.valid.size for c in cal.cameras.values())
    print(
        f"calibrated build {cal.build_id} in {cal.duration_s:.1f} s: "
        f"{n_views - len(cal.skipped)} of {n_views} camera views usable"
    )
    for s in cal.skipped:
        print(f"  skipped {s['camera']} pan {s['pan']:+d} tilt {s['tilt']:+d}: {s['reason']}")
    print(f"wrote {path}")
    return 0
