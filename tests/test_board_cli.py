"""`dijit board`: the calibration board as a PNG that prints at its true size, and that OpenCV
reads back as the board the calibration detects."""

import cv2
import numpy as np
import pytest
from PIL import Image

from baselines.homography.calibration import detect_corners
from dijit_gym.cli import main
from dijit_gym.markers import BOARD, board_corners_local


def test_the_board_prints_at_its_true_size_and_detects_whole(tmp_path, capsys):
    out = tmp_path / "board.png"
    assert main(["board", "--out", str(out), "--dpi", "60"]) == 0
    assert "1100 x 770 mm" in capsys.readouterr().out
    with Image.open(out) as im:
        (dpi_x, dpi_y), size = im.info["dpi"], im.size
        grey = np.asarray(im.convert("L"))
    printed_mm = np.array(size) / np.array([dpi_x, dpi_y]) * 25.4
    assert np.allclose(printed_mm, np.array(BOARD.size_m) * 1000, rtol=1e-3), printed_mm
    assert abs(dpi_x - 60) < 60 / (2 * 130)  # the nearest whole number of pixels per square (130 at 60 dpi)
    framed = cv2.copyMakeBorder(grey, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)  # the sheet's margin
    ids, _ = detect_corners(framed)
    assert sorted(ids.tolist()) == list(range(len(board_corners_local())))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--dpi", "1e300"], "--dpi must be a number in [50, 600]"),
        (["--dpi", "nan"], "--dpi must be a number in [50, 600]"),
        (["--dpi", "10"], "--dpi must be a number in [50, 600]"),
        (["--out", "board.jpg"], "must end in one of .png"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["board", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []
