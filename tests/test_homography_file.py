"""The calibration file: versioned, checksummed, written atomically, tied to one build."""

import json

import numpy as np
import pytest

from baselines.homography.calibration_file import (
    READABLE_VERSIONS,
    CalibrationFileError,
    CalibrationMismatchError,
    default_calibration_path,
    load_calibration,
    save_calibration,
)
from baselines.homography.synthetic import ideal_eyes, synthetic_calibration
from dijit_gym.markers import BoardSpec


@pytest.fixture()
def calibration():
    return synthetic_calibration(ideal_eyes(pan_gain=1.05), skip={"right": [(20, 20)]}, build_id="seed3-abc")


def test_roundtrip_keeps_every_array_and_the_skipped_views(tmp_path, calibration):
    path = save_calibration(calibration, tmp_path / "cal.json")
    back = load_calibration(path, build_id="seed3-abc", image_size=(640, 432))
    assert back.build_id == calibration.build_id and back.image_size == calibration.image_size
    for cam, c in calibration.cameras.items():
        b = back.cameras[cam]
        for name in ("pan_nodes", "tilt_nodes", "n_corners"):
            assert np.array_equal(getattr(b, name), getattr(c, name))
        assert np.allclose(b.board_to_image, c.board_to_image, equal_nan=True, rtol=1e-15, atol=0)
        assert np.array_equal(b.valid, c.valid)
    assert not back.cameras["right"].valid[-1, -1]
    assert [p.name for p in tmp_path.iterdir()] == ["cal.json"]  # no temporary file left behind


def test_another_build_or_image_size_is_refused(tmp_path, calibration):
    path = save_calibration(calibration, tmp_path / "cal.json")
    with pytest.raises(CalibrationMismatchError, match="not of this head's build 'seed4-def'.*recalibrate"):
        load_calibration(path, build_id="seed4-def")
    with pytest.raises(CalibrationMismatchError, match="640x432 pixels, this head captures 320x216"):
        load_calibration(path, build_id="seed3-abc", image_size=(320, 216))


def test_damaged_files_are_refused(tmp_path, calibration):
    path = save_calibration(calibration, tmp_path / "cal.json")
    text = path.read_text()
    path.write_text(text[: len(text) // 2])  # truncated
    with pytest.raises(CalibrationFileError, match="damaged"):
        load_calibration(path)
    doc = json.loads(text)
    doc["calibration"]["cameras"]["left"]["board_to_image"][0][0][0][0] += 1e-3  # one number changed
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationFileError, match="checksum"):
        load_calibration(path)
    doc = json.loads(text)
    doc["format_version"] = max(READABLE_VERSIONS) + 1
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationFileError, match="format version"):
        load_calibration(path)
    path.write_text(json.dumps({"hello": 1}))
    with pytest.raises(CalibrationFileError, match="not a dijit-gym homography calibration"):
        load_calibration(path)
    with pytest.raises(CalibrationFileError, match="run `dijit calibrate`"):
        load_calibration(tmp_path / "missing.json")


def test_the_default_place_is_a_per_user_cache_named_by_build(tmp_path, monkeypatch):
    monkeypatch.setenv("DIJIT_GYM_CACHE", str(tmp_path))
    path = default_calibration_path("seed3/abc", (640, 432))
    # a real head's: no twin version; every name says the board, so a new default board recalibrates
    assert path == tmp_path / "calibrations" / "seed3_abc_640x432_charuco20x14_55mm.json"
    assert default_calibration_path("seed3/abc", (640, 432), 1).name == "seed3_abc_640x432_twin1_charuco20x14_55mm.json"
    old_board = BoardSpec(squares_x=12, squares_y=9, square_m=0.06, marker_m=0.045)
    old_name = default_calibration_path("seed3/abc", (640, 432), 3, old_board).name
    assert old_name == "seed3_abc_640x432_twin3_charuco12x9_60mm.json"
    monkeypatch.delenv("DIJIT_GYM_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_calibration_path("nominal-1", (84, 84)).parent == tmp_path / "xdg" / "dijit-gym" / "calibrations"
