"""A unit's build identified from its calibration sweep: raw observations in the calibration file,
`dijit identify`, the build file, and a build file wherever a seed is accepted.

One real calibration of a seeded build (real renderer, OpenCV ChArUco detection) at 320x216 over the
default 5 deg grid is shared by the module; the full sweep with lens distortion is `slow`.
"""

import argparse
import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the env ids)
from baselines.homography import calibration_file as cf
from baselines.homography.calibration import CalibrationConfig, calibrate, fit_board_homography
from baselines.homography.mapping import SaccadeMapping
from dijit_gym.checked_json import checksum
from dijit_gym.cli import main
from dijit_gym.evaluation.cli import add_build_arguments, build_of
from dijit_gym.head import CAMERAS
from dijit_gym.identify.fit import IdentificationError, check_observations, identify, reprojection_rms
from dijit_gym.identify.parameters import PARAMETERS, design_build, from_vector, to_vector
from dijit_gym.sim import BuildParams, SimHead, make_build
from dijit_gym.sim.build import parse_build
from dijit_gym.sim.build_file import BuildFileError, load_build, save_build
from dijit_gym.sim.eye_geometry import CameraPoses

SEED = 3
SIZE = (320, 216)
# The default 5 deg grid: from a 10 deg one the fit stops 1.3-5x above the detector's floor on every
# build tried (its one landing offset per stop cannot follow the servos there: docs/your_head.md).
SMALL_SWEEP = CalibrationConfig()
# The fixation env under whichever twin version is registered (the ids carry it: -vN).
FIXATION_ID = next(name for name in gym.registry if name.startswith("Dijit/Fixation-v"))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """(calibration file, calibration, true build) of one seeded unit."""
    with SimHead(SEED, image_size=SIZE) as head:
        cal = calibrate(head, SMALL_SWEEP, progress=False)
    path = cf.save_calibration(cal, tmp_path_factory.mktemp("cal") / "cal.json")
    return path, cal, BuildParams.from_seed(SEED)


@pytest.fixture(scope="module")
def identified(sweep, tmp_path_factory):
    """`dijit identify` run on the sweep: (exit code, build file)."""
    path, _, _ = sweep
    out = tmp_path_factory.mktemp("build") / "unit.json"
    return main(["identify", "--calibration", str(path), "--out", str(out), "--no-progress"]), out


def _v1_copy(path, tmp_path):
    """The calibration written as format version 1 did (no raw observations)."""
    doc = json.loads(path.read_text())
    del doc["calibration"]["observations"]
    doc["format_version"] = 1
    doc["sha256"] = checksum(doc["calibration"])
    v1 = tmp_path / "v1.json"
    v1.write_text(json.dumps(doc))
    return v1


def test_the_calibration_file_keeps_every_view_s_raw_observations(sweep):
    path, cal, _ = sweep
    obs = cf.load_calibration(path).observations
    pan, tilt = SMALL_SWEEP.nodes()
    assert len(obs.views) == pan.size * tilt.size and obs.approach_deg == SMALL_SWEEP.approach_deg
    assert obs.board_pose is not None and np.allclose(obs.board_pose.rotation, cal.observations.board_pose.rotation)
    grid = {(int(p), int(t)) for p in pan for t in tilt}
    assert {(int(v.motors[0]), int(v.motors[1])) for v in obs.views} == grid  # left pan, left tilt
    for cam in CAMERAS:
        c = cal.cameras[cam]
        by_state = {(int(v.motors[0]), int(v.motors[1])): v.cameras[cam] for v in obs.views}
        for i, p in enumerate(pan):
            for j, t in enumerate(tilt):
                view = by_state[(int(p), int(t))]
                assert view.corner_ids.size == c.n_corners[i, j]
                assert np.allclose(view.imu_euler_deg, c.imu_euler_deg[i, j])
                if c.valid[i, j]:  # the stored corners are the ones the homography was fitted to
                    g, _, _ = fit_board_homography(view.corner_ids, view.corner_px)
                    assert np.allclose(g, c.board_to_image[i, j], rtol=1e-9, atol=1e-9)


def test_a_version_1_file_still_serves_the_homography_controller(sweep, tmp_path):
    path, cal, _ = sweep
    old = cf.load_calibration(_v1_copy(path, tmp_path), build_id=cal.build_id, image_size=SIZE)
    assert old.observations is None
    target = np.array([170.0, 95.0])
    new_plan = SaccadeMapping(cal).plan_eye("left", target, np.zeros(9, dtype=np.int64))
    old_plan = SaccadeMapping(old).plan_eye("left", target, np.zeros(9, dtype=np.int64))
    assert (old_plan.pan, old_plan.tilt) == (new_plan.pan, new_plan.tilt)


def test_camera_poses_are_the_simulated_head_s():
    build = BuildParams.from_seed(SEED)
    with SimHead(build, image_size=(64, 48)) as head:
        head.move(np.array([12, -7, 2, -9, 15, -1, 0, 0, 0]))
        out = head.ground_truth(cameras=False)["servo_output_deg"]
        poses = CameraPoses().poses(build, out[None])
        for cam in CAMERAS:
            rot, centre = head.camera_pose(cam)
            assert np.allclose(poses[cam][0][0], rot, atol=1e-8) and np.allclose(poses[cam][1][0], centre, atol=1e-10)
    assert np.array_equal(to_vector(from_vector(design_build(), to_vector(build))), to_vector(build))


def test_the_fit_s_jacobian_is_the_residuals_derivative(sweep):
    """The structured Jacobian (chain rule through the joints, one column per motor value for the
    landing offsets, the prior rows) against plain forward differences of the residuals."""
    from dijit_gym.identify.fit import _Problem, sweep_servo_outputs
    from dijit_gym.markers import BOARD

    _, cal, _ = sweep
    base = design_build()
    problem = _Problem(cal.observations, SIZE, BOARD, sweep_servo_outputs(cal.observations, base))
    problem.start(base, problem.initial_board_pose(base), np.full(len(problem.landing), 0.2))
    problem.prior_px = 0.7
    rng = np.random.default_rng(0)
    z = rng.normal(0, 0.3, problem.n_z)
    landing0 = problem.n_build + 6
    names = [p.name for p in PARAMETERS]
    columns = np.array(
        [names.index("left.pan_bar.phase_deg"), names.index("right.distortion.k1"), problem.n_build + 2]
        + [landing0, landing0 + 5, problem.n_z - 1]  # landing offsets: left pan's first and sixth, right tilt's last
    )
    jac = problem.jacobian(z, columns)
    r0, h = problem.residuals(z), 1e-6
    for k, c in enumerate(columns):
        dz = z.copy()
        dz[c] += h
        numeric = (problem.residuals(dz) - r0) / h
        assert np.allclose(jac[:, k], numeric, atol=1e-3 * np.abs(numeric).max()), c
    assert np.count_nonzero(jac[: problem.prior_rows.start, 3]) > 0  # the offset moves its views' corners
    assert jac[problem.prior_rows.start, 3] == 0.7  # and its prior row


def test_identify_recovers_the_seeded_build_and_beats_the_design_build(sweep, identified):
    path, cal, true = sweep
    code, out = identified
    assert code == 0
    report = json.loads(out.read_text())["payload"]["identification"]
    floor = reprojection_rms(cal.observations, SIZE, true)  # the true build, board and landing refitted
    for cam in CAMERAS:
        assert report["rms_px"][cam] < 0.35 * report["design_rms_px"][cam]
        assert report["rms_px"][cam] < 1.25 * floor[cam]
        # the servos land at each stop by their own amounts (track error, overshoot along the travel)
        assert 0.03 < report["landing_rms_deg"][cam]["pan"] < 1.0
    truth = dict(zip([p.name for p in PARAMETERS], to_vector(true)))
    observed = [p for p in report["parameters"] if p["observed"]]
    assert len(observed) >= 12
    within = [abs(p["value"] - truth[p["name"]]) < 3 * p["se"] for p in observed]
    assert np.mean(within) >= 0.9, [p["name"] for p, ok in zip(observed, within) if not ok]
    for p in report["parameters"]:
        if not p["observed"]:
            assert p["value"] == p["design"]


def test_the_build_file_is_a_build_everywhere_a_seed_is(identified, tmp_path):
    _, out = identified
    build = load_build(out)
    assert build.build_id == json.loads(out.read_text())["payload"]["build_id"]
    assert make_build(str(out)) == build and parse_build(str(out)) == str(out)
    with SimHead(str(out), image_size=(64, 48)) as head:
        assert head.build_id == build.build_id
    again = save_build(build, tmp_path / "again.json")
    assert load_build(again) == build
    assert main(["render", "--build", str(out), "--size", "64", "48", "--out", str(tmp_path / "eyes.png")]) == 0
    env = gym.make(FIXATION_ID, build=str(out), image_size=(64, 48))
    try:
        env.reset(seed=0)
        assert env.unwrapped.head.build_id == build.build_id
    finally:
        env.close()
    parser = argparse.ArgumentParser()
    add_build_arguments(parser)
    assert build_of(parser.parse_args(["--build", str(out)])) == str(out)


def test_bad_inputs_are_one_line_errors(sweep, identified, tmp_path, capsys):
    path, cal, _ = sweep
    out = tmp_path / "b.json"
    assert main(["identify", "--calibration", str(_v1_copy(path, tmp_path)), "--out", str(out)]) == 2
    assert "no raw observations (a format version 1 file)" in capsys.readouterr().err
    few = dataclasses.replace(cal, observations=dataclasses.replace(cal.observations, views=cal.observations.views[:5]))
    few_path = cf.save_calibration(few, tmp_path / "few.json")
    assert main(["identify", "--calibration", str(few_path), "--out", str(out), "--no-progress"]) == 2
    assert "too few views to identify a build" in capsys.readouterr().err
    doc = json.loads(path.read_text())
    doc["calibration"]["twin_version"] += 1
    doc["sha256"] = checksum(doc["calibration"])
    (tmp_path / "other_twin_cal.json").write_text(json.dumps(doc))
    assert main(["identify", "--calibration", str(tmp_path / "other_twin_cal.json"), "--out", str(out)]) == 2
    assert "was taken on twin version" in capsys.readouterr().err
    assert main(["identify", "--calibration", str(path), "--out", str(tmp_path / "b.txt")]) == 2
    assert "must end in one of .json" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(IdentificationError, match="format version 1"):
        check_observations(None)
    # build files: damaged, foreign, of another twin version, missing
    _, good = identified
    doc = json.loads(good.read_text())
    doc["payload"]["build"]["eyes"]["left"]["linkage"]["roll_gain"] += 1e-3
    (tmp_path / "edited.json").write_text(json.dumps(doc))
    with pytest.raises(BuildFileError, match="checksum"):
        load_build(tmp_path / "edited.json")
    doc = json.loads(good.read_text())
    doc["payload"]["twin_version"] += 1
    doc["sha256"] = checksum(doc["payload"])
    (tmp_path / "other_twin.json").write_text(json.dumps(doc))
    with pytest.raises(BuildFileError, match="identified on twin version"):
        make_build(str(tmp_path / "other_twin.json"))
    (tmp_path / "cal_as_build.json").write_text(path.read_text())
    with pytest.raises(BuildFileError, match="not a dijit-gym build file"):
        load_build(tmp_path / "cal_as_build.json")
    with pytest.raises(BuildFileError, match="no build file"):
        SimHead(str(tmp_path / "missing.json"))


@pytest.mark.slow
def test_a_full_sweep_recovers_lens_distortion(tmp_path):
    """The default sweep of a build with a strong lens (k1 -0.1): distortion observed and recovered."""
    seeded = BuildParams.from_seed(7)
    lens = {"left": (-0.10, 0.03, 0.0015, -0.001, 0.0), "right": (-0.06, 0.01, -0.001, 0.0015, 0.0)}
    true = dataclasses.replace(
        seeded, eyes={cam: dataclasses.replace(seeded.eyes[cam], distortion=lens[cam]) for cam in CAMERAS}
    )
    with SimHead(true, image_size=SIZE) as head:
        cal = calibrate(head, progress=False)
    result = identify(cal.observations, SIZE, progress=False)
    floor = reprojection_rms(cal.observations, SIZE, true)
    estimates = {p.name: p for p in result.parameters}
    for cam in CAMERAS:
        assert result.rms_px[cam] < 1.25 * floor[cam] and result.rms_px[cam] < 0.3 * result.design_rms_px[cam]
        k1 = estimates[f"{cam}.distortion.k1"]
        assert k1.observed and abs(k1.value - lens[cam][0]) < 3 * k1.se and k1.se < 0.04
    truth = dict(zip([p.name for p in PARAMETERS], to_vector(true)))
    observed = [p for p in result.parameters if p.observed]
    assert np.mean([abs(p.value - truth[p.name]) < 3 * p.se for p in observed]) >= 0.9
