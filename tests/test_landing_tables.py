"""A unit's own servo landing: the tables a build can carry, the sweep with a second approach that
observes them, and `dijit identify` fitting them (real renderer and ChArUco detection, a small sweep)."""

import dataclasses
import json

import numpy as np
import pytest

from baselines.homography import calibration_file as cf
from baselines.homography.calibration import CalibrationConfig, calibrate
from dijit_gym.cli import main
from dijit_gym.head import MOTOR_LO, MOTORS, PAN_TILT
from dijit_gym.identify.fit import LandingGroup, landing_tables
from dijit_gym.identify.parameters import design_build
from dijit_gym.identify.spread import build_around
from dijit_gym.sim import BuildParams, SimHead
from dijit_gym.sim.build_file import load_build, save_build
from dijit_gym.sim.servo import TRACK_GRID_DEG

SEED = 1
SIZE = (320, 216)
TWO_APPROACHES = CalibrationConfig(landing_approach_deg=10, pan_range=(-20, 20), tilt_range=(-15, 15))
LEFT_PAN = PAN_TILT["left"][0]


def test_the_tables_replace_the_drawn_ones_for_their_motors_only():
    drawn = BuildParams.from_seed(SEED)
    table = (LEFT_PAN, (-10, 0, 10), (0.5, 2.0, 1.0), (0.1, -0.3, 0.2))
    unit = dataclasses.replace(drawn, landing_tables=(table,))
    scale, track = unit.overshoot_scale(), np.degrees(unit.track_error_rad())
    at = {int(d): i for i, d in enumerate(TRACK_GRID_DEG)}
    assert scale[LEFT_PAN, at[-10]] == 0.5 and scale[LEFT_PAN, at[0]] == 2.0 and scale[LEFT_PAN, at[5]] == 1.5
    assert scale[LEFT_PAN, at[-60]] == 0.5 and scale[LEFT_PAN, at[60]] == 1.0  # held beyond the end stops
    assert np.allclose(track[LEFT_PAN, [at[-10], at[0], at[10]]], [0.1, -0.3, 0.2])
    assert np.allclose(track[LEFT_PAN, at[3]], 0.0) and np.allclose(track[LEFT_PAN, at[-50]], 0.0)  # their mean
    others = [m for m in range(len(MOTORS)) if m != LEFT_PAN]
    assert np.array_equal(scale[others], drawn.overshoot_scale()[others])
    assert np.array_equal(track[others], np.degrees(drawn.track_error_rad())[others])
    assert unit.build_id != drawn.build_id
    assert dataclasses.replace(drawn, landing_tables=()).build_id == drawn.build_id  # ids of builds without


def test_bad_tables_are_one_line_errors(tmp_path):
    drawn = BuildParams.from_seed(SEED)
    bad = {
        "stops must increase": [(0, (5, 5), (1, 1), (0, 0))],
        "distinct motor": [(0, (5,), (1,), (0,)), (0, (6,), (1,), (0,))],
        "motor indices": [(9, (5,), (1,), (0,))],
        "one factor and one track": [(0, (5, 6), (1,), (0, 0))],
        "factors must lie": [(0, (5,), (float("nan"),), (0,))],
        "track errors": [(0, (5,), (1,), (1e300,))],
        "increase within": [(0, (2**63,), (1,), (0,))],
        "(motor, stops, factor, track_deg)": ["left_pan"],
        "a landing table is": [(0, (5.5,), (1,), (0,))],  # stops are integer degrees
        "a tuple of tables": None,
    }
    for words, tables in bad.items():
        with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")) as err:
            dataclasses.replace(drawn, landing_tables=tables)
        assert "\n" not in str(err.value)
    unit = dataclasses.replace(drawn, landing_tables=[(3, [-5, 5], [1, 2], [0.1, 0.2])])  # lists, as JSON has
    assert unit.landing_tables == ((3, (-5, 5), (1.0, 2.0), (0.1, 0.2)),)
    path = save_build(unit, tmp_path / "unit.json")
    assert load_build(path) == unit and load_build(path).build_id == unit.build_id
    assert json.loads(path.read_text())["format_version"] == 2  # a reader of version 1 cannot hold tables
    plain = json.loads(save_build(drawn, tmp_path / "drawn.json").read_text())
    assert plain["format_version"] == 1 and "landing_tables" not in plain["payload"]["build"]


def test_two_move_sizes_give_the_share_and_the_track_error_at_each_stop():
    """The algebra: offset(t, d) = (s(t) - s0) d - e(t) after a move of d to t, for two d."""
    base = design_build()
    s0 = base.overshoot[LEFT_PAN]
    stops = np.array([-35, -20, 0, 15, 30])
    share = s0 * np.array([0.2, 1.0, 2.5, 0.0, 1.3])
    track = np.array([0.1, -0.2, 0.05, 0.0, 0.3])
    views = np.full(len(stops), -1)
    groups, offsets = [], []
    for a in (3, 10):
        d = stops - np.maximum(stops - a, MOTOR_LO[LEFT_PAN])
        groups.append(LandingGroup("left", LEFT_PAN, a, views, stops))
        offsets.append((share - s0) * d - track)
    ((motor, got_stops, factor, got_track),) = landing_tables(groups, offsets, 3, base)
    assert motor == LEFT_PAN and got_stops == tuple(stops)
    assert np.allclose(np.array(factor) * s0, share) and np.allclose(got_track, track)
    assert landing_tables(groups[:1], offsets[:1], 3, base) == ()  # one approach: nothing to tell apart


def test_the_calibration_option_is_checked_before_any_work(capsys):
    for bad in (3, 2, 11, -1):
        with pytest.raises(ValueError, match="landing_approach_deg"):
            CalibrationConfig(landing_approach_deg=bad)
    with pytest.raises(ValueError, match="approach_deg of at least 1"):
        CalibrationConfig(approach_deg=0, landing_approach_deg=5)
    assert main(["calibrate", "--build-seed", "1", "--landing-approach", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "landing_approach_deg" in err and "\n" not in err


@pytest.fixture(scope="module")
def two_approach_sweep(tmp_path_factory):
    with SimHead(SEED, image_size=SIZE) as head:
        cal = calibrate(head, TWO_APPROACHES, progress=False)
    return cf.save_calibration(cal, tmp_path_factory.mktemp("cal") / "cal.json"), cal


def test_a_second_approach_captures_every_view_twice_and_keeps_the_homographies_one_sided(two_approach_sweep):
    path, cal = two_approach_sweep
    views = cal.observations.views
    pan, tilt = TWO_APPROACHES.nodes()
    assert len(views) == 2 * pan.size * tilt.size
    for first, second in zip(views[::2], views[1::2]):
        assert np.array_equal(first.motors, second.motors)
        assert first.approach_deg is None and second.approach_deg == 10
        assert cal.observations.approach_of(first) == 3 and cal.observations.approach_of(second) == 10
    for cam in cal.cameras.values():
        assert cam.n_corners.shape == (pan.size, tilt.size)  # one homography per view, from the first
    again = cf.load_calibration(path)
    assert [v.approach_deg for v in again.observations.views] == [v.approach_deg for v in views]
    # a reader of version 2 would take every view for the first approach: the file says version 3
    doc = json.loads(path.read_text())
    assert doc["format_version"] == cf.TWO_APPROACH_VERSION
    from dijit_gym.checked_json import checksum

    for bad in (True, 1e300, 2**63, -1, "10", [10]):  # valid-checksum mutants of one view's approach
        mutant = json.loads(json.dumps(doc))
        mutant["calibration"]["observations"]["views"][1]["approach_deg"] = bad
        mutant["sha256"] = checksum(mutant["calibration"])
        damaged = path.with_name("mutant.json")
        damaged.write_text(json.dumps(mutant))
        with pytest.raises(cf.CalibrationFileError, match="damaged"):
            cf.load_calibration(damaged)


def test_identify_fits_each_swept_servo_s_landing_at_the_stops(two_approach_sweep, tmp_path, capsys):
    path, cal = two_approach_sweep
    out = tmp_path / "unit.json"
    assert main(["identify", "--calibration", str(path), "--out", str(out), "--no-progress"]) == 0
    assert "servo landing tables (overshoot share and track error at each stop)" in capsys.readouterr().out
    unit, true = load_build(out), BuildParams.from_seed(SEED)
    swept = sorted(m for cam in PAN_TILT.values() for m in cam[:2])
    assert [t[0] for t in unit.landing_tables] == swept
    report = json.loads(out.read_text())["payload"]["identification"]
    assert {t["motor"] for t in report["landing_tables"]} == {MOTORS[m].name for m in swept}
    spread = build_around(out, 1.0, 0, servos=True)  # --build-spread 1 --servo-spread
    assert spread.landing_tables == unit.landing_tables
    assert [spread.overshoot[m] for m in swept] == [unit.overshoot[m] for m in swept]
    for m, stops, factor, _ in unit.landing_tables:
        if true.overshoot_cv[m] == 0:
            continue  # tilt: one share everywhere, nothing to follow
        at = np.searchsorted(TRACK_GRID_DEG, stops)
        true_share = true.overshoot[m] * true.overshoot_scale()[m, at]
        fitted = unit.overshoot[m] * np.array(factor)
        assert np.corrcoef(true_share, fitted)[0, 1] > 0.8, MOTORS[m].name
        assert np.sqrt(np.mean((fitted - true_share) ** 2)) < 0.5 * np.std(true_share)


def test_damaged_landing_tables_in_a_checksummed_build_file_are_one_line_errors(tmp_path):
    """Valid-checksum mutants of a build file's tables: each loads as the build it says, or is
    refused as damaged; never another exception, never a build with other tables."""
    from dijit_gym.checked_json import checksum
    from dijit_gym.sim.build_file import BuildFileError

    unit = dataclasses.replace(
        BuildParams.from_seed(SEED), landing_tables=[(0, [-5, 0, 5], [1, 2, 0.5], [0.1, 0, -0.1])]
    )
    path = save_build(unit, tmp_path / "unit.json")
    doc = json.loads(path.read_text())
    rng = np.random.default_rng(0)
    weird = [None, True, "x", [], [[]], 1e300, -1e300, -(2**63), 2**63, 0.5, 7, {"a": 1}]  # JSON has no inf
    for _ in range(200):
        mutant = json.loads(json.dumps(doc))
        tables = mutant["payload"]["build"]["landing_tables"]
        where = rng.integers(4)
        value = weird[rng.integers(len(weird))]
        if where == 0:
            tables[0][0] = value
        elif isinstance(tables[0][where], list):
            tables[0][where][rng.integers(3)] = value
        mutant["sha256"] = checksum(mutant["payload"])
        path.write_text(json.dumps(mutant))
        try:
            loaded = load_build(path)
        except BuildFileError as err:
            assert "\n" not in str(err)
        else:  # what still holds valid tables is the build it describes (its id checked on loading)
            assert loaded.build_id == mutant["payload"]["build_id"]
