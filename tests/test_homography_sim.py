"""Calibration through the Head interface on the simulated head, and the controller on the env."""

import argparse

import gymnasium as gym
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
from baselines.homography.calibration import CalibrationConfig, CalibrationError, calibrate
from baselines.homography.calibration_file import load_calibration
from baselines.homography.mapping import CameraMapping
from baselines.homography.policy import HomographySaccadePolicy
from baselines.naive import NaiveSaccadePolicy
from dijit_gym.head import CAMERAS, MOTOR_HOME, PAN_TILT

QUIET = {"sensor_noise": False, "imu_noise": False, "detection_noise_px": 0.0}
GRID = CalibrationConfig(pan_range=(-10, 10), tilt_range=(-10, 10))


@pytest.fixture(scope="module")
def nominal_env():
    env = gym.make("Dijit/Fixation-v3", build="nominal", head_kwargs=QUIET, corrective="never")
    yield env
    env.close()


@pytest.fixture(scope="module")
def nominal_calibration(nominal_env):
    return calibrate(nominal_env.unwrapped.head, GRID, progress=False)


def test_calibration_records_every_view_and_hides_the_board_again(nominal_env, nominal_calibration):
    cal = nominal_calibration
    head = nominal_env.unwrapped.head
    assert cal.build_id == head.build_id and cal.image_size == head.image_size
    assert cal.skipped == ()
    for cam in CAMERAS:
        c = cal.cameras[cam]
        assert c.valid.all() and c.n_corners.min() >= 12
        assert np.nanmax(c.rms_px) < 0.5  # sub-pixel corners, one homography per view
        assert np.isfinite(c.imu_euler_deg).all()
    assert not head.scene.board_visible
    assert np.array_equal(head.state.motor_command, MOTOR_HOME)


def test_nominal_homographies_match_the_pure_rotation_ground_truth(nominal_env, nominal_calibration):
    """c_k = H_k(centre) from the detected board against K R_s^T R_k K^-1 from the true poses."""
    head = nominal_env.unwrapped.head
    for cam in CAMERAS:
        c = nominal_calibration.cameras[cam]
        mapping = CameraMapping(c, nominal_calibration.image_size)
        k = head.true_intrinsics(cam).matrix
        rot = {}
        for p in c.pan_nodes:
            for t in c.tilt_nodes:
                values = MOTOR_HOME.copy()
                values[list(PAN_TILT[cam])] = p, t
                head.move(values)
                rot[p, t] = head.camera_pose(cam)[0]
        head.home()
        centre = np.array([*mapping.centre, 1.0])
        errors = []
        for (sp, st), rs in rot.items():
            predicted = mapping.centres(sp, st).reshape(mapping.cand_pan.size, mapping.cand_tilt.size, 2)
            for (kp, kt), rk in rot.items():
                x = k @ rs.T @ rk @ np.linalg.inv(k) @ centre
                got = predicted[np.flatnonzero(mapping.cand_pan == kp)[0], np.flatnonzero(mapping.cand_tilt == kt)[0]]
                errors.append(np.linalg.norm(got - x[:2] / x[2]))
        errors = np.array(errors)
        assert np.median(errors) < 0.3, cam  # pixels; 1 px is about 0.07 deg here
        assert errors.max() < 2.0, cam


def test_controllers_reach_targets_on_the_nominal_build_within_motor_resolution(nominal_env, nominal_calibration):
    policies = {
        "homography": HomographySaccadePolicy.from_env(nominal_env, calibration=nominal_calibration),
        "naive": NaiveSaccadePolicy.from_env(nominal_env),
    }
    rng = np.random.default_rng(4)
    nominal_env.reset(seed=4)
    targets = [
        {"amplitude_deg": rng.uniform(1, 7), "direction_deg": rng.uniform(0, 360), "depth_m": 0.9} for _ in range(12)
    ]
    for name, policy in policies.items():
        totals = []
        for target in targets:
            obs, _ = nominal_env.reset(options={"start": "home", "target": target})
            action, _ = policy.predict(obs, episode_start=np.array([True]))
            _, _, _, _, info = nominal_env.step(action)
            for cam in CAMERAS:
                # 1 deg motor steps (nearest state within half a step per axis) plus the servo
                # driver's 0.37 deg pulse quantisation.
                assert info[f"{cam}_error_h_deg"] < 0.75 and info[f"{cam}_error_v_deg"] < 0.75, (name, target)
                totals.append(info[f"{cam}_error_deg"])
        assert np.mean(totals) < 0.6, name


def test_a_board_out_of_view_is_a_clear_error():
    from dijit_gym.sim import SimHead

    with SimHead("nominal", image_size=(320, 216), **QUIET) as head:
        with pytest.raises(CalibrationError, match="board was found in only 0 of 4 views.*none at all"):
            calibrate(head, CalibrationConfig(pan_range=(0, 5), tilt_range=(0, 5)), progress=False, show_board=False)


def test_calibrate_command_writes_a_file_for_this_build(tmp_path, capsys):
    from baselines.homography import cli

    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers(dest="command"))
    path = tmp_path / "cal.json"
    args = parser.parse_args(
        [
            "calibrate",
            "--build",
            "nominal",
            "--image-size",
            "320x216",
            "--pan-range",
            "-5",
            "5",
            "--tilt-range",
            "-5",
            "5",
            "--out",
            str(path),
            "--save-images",
            str(tmp_path / "views"),
            "--no-progress",
        ]
    )
    assert args.func(args) == 0
    cal = load_calibration(path)
    assert cal.build_id.startswith("nominal-") and cal.image_size == (320, 216)
    assert cal.cameras["left"].pan_nodes.tolist() == [-5, 0, 5]
    assert "18 of 18 camera views usable" in capsys.readouterr().out
    views = sorted(p.name for p in (tmp_path / "views").iterdir())
    assert len(views) == 18 and "left_p-05_t+05.png" in views
