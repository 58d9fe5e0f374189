"""`dijit board`: the calibration ChArUco board as a PNG to print at its true size.

The PNG's resolution (its pHYs chunk) is set so that printed at 100 % scale the squares have the
board's size (`dijit_gym.markers.BOARD`: 20 x 14 squares of 55 mm, 1.10 x 0.77 m, an A0 sheet).
The pixels per square are a whole number, so the resolution written is the nearest to `--dpi`
that gives one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

DPI_RANGE = (50, 600)
MM_PER_INCH = 25.4


def register(subparsers) -> None:
    p = subparsers.add_parser("board", help="write the calibration ChArUco board as a PNG to print at its true size")
    p.add_argument("--out", type=Path, default=Path("charuco_board.png"), help="PNG to write (default: %(default)s)")
    p.add_argument(
        "--dpi",
        type=float,
        default=150.0,
        help=f"print resolution, {DPI_RANGE[0]}-{DPI_RANGE[1]} (default 150; the nearest with whole pixels per square)",
    )
    p.set_defaults(func=run)


def board_print(dpi: float):
    """(grey image, the dpi it prints at true size with) for the default board near `dpi`."""
    import math

    from dijit_gym.markers import BOARD, board_image

    lo, hi = DPI_RANGE
    if not (isinstance(dpi, int | float) and math.isfinite(dpi) and lo <= dpi <= hi):
        raise ValueError(f"--dpi must be a number in [{lo}, {hi}], got {dpi!r}")
    square_mm = BOARD.square_m * 1000
    px_per_square = max(1, round(dpi * square_mm / MM_PER_INCH))
    return board_image(BOARD, px_per_square=px_per_square), px_per_square * MM_PER_INCH / square_mm


def run(args: argparse.Namespace) -> int:
    import io

    from PIL import Image

    from dijit_gym.atomic import atomic_write_bytes, check_output_file
    from dijit_gym.markers import BOARD

    out = check_output_file(args.out, "board image", suffixes=(".png",))
    image, dpi = board_print(args.dpi)
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG", dpi=(dpi, dpi))
    atomic_write_bytes(out, buffer.getvalue())
    width_mm, height_mm = (1000 * x for x in BOARD.size_m)
    print(
        f"wrote {out}: {BOARD.squares_x} x {BOARD.squares_y} squares of {BOARD.square_m * 1000:g} mm, "
        f"{width_mm:g} x {height_mm:g} mm at {dpi:.2f} dpi ({image.shape[1]} x {image.shape[0]} px); "
        "print it at 100 % scale (A0), mount it flat and check a square's size with a ruler"
    )
    return 0
