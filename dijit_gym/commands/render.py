"""`dijit render`: both eye views of a simulated build, side by side, to a PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def register(subparsers) -> None:
    p = subparsers.add_parser("render", help="render both eye views of a simulated head to a PNG")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("eyes.png"),
        help=f"image to write, {'/'.join(IMAGE_SUFFIXES)} (default: eyes.png)",
    )
    p.add_argument("--build", default="0", help="'nominal' or a build seed (default: 0)")
    p.add_argument("--size", type=int, nargs=2, default=(640, 432), metavar=("W", "H"))
    p.add_argument(
        "--scene",
        choices=("target", "board"),
        default="target",
        help="show the ArUco target (default) or the ChArUco calibration board",
    )
    p.add_argument("--pan", type=int, default=0, help="both eyes' pan motor value (deg)")
    p.add_argument("--tilt", type=int, default=0, help="both eyes' tilt motor value (deg)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from dijit_gym.atomic import atomic_write_bytes, check_output_file
    from dijit_gym.envs.observations import side_by_side
    from dijit_gym.head import MOTOR_HOME, PAN_TILT
    from dijit_gym.sim import SimHead
    from dijit_gym.sim.build import parse_build

    out = check_output_file(args.out, "image file", suffixes=IMAGE_SUFFIXES)
    if not cv2.haveImageWriter(str(out)):
        raise ValueError(f"image file {out}: this OpenCV cannot write {out.suffix} images; use .png")
    build = parse_build(args.build)
    with SimHead(build, image_size=tuple(args.size)) as head:
        values = MOTOR_HOME.copy()
        for pan, tilt in PAN_TILT.values():
            values[pan], values[tilt] = args.pan, args.tilt
        head.move(values)
        scene = head.simulation()
        if args.scene == "board":
            scene.show_board(True)
        else:
            scene.place_target(scene.eye_midpoint + np.array([0.9, 0.05, 0.03]))
        frame = side_by_side(head.capture())
    ok, data = cv2.imencode(out.suffix, cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError(f"OpenCV could not encode {out}")
    atomic_write_bytes(out, data.tobytes())
    print(f"wrote {out} ({frame.shape[1]}x{frame.shape[0]}, build {head.build_id})")
    return 0
