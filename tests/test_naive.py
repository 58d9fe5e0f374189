"""The naive precise-robot controller: its gimbal algebra, its signs on the twin, what it costs."""

import gymnasium as gym
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
from baselines.homography.synthetic import SyntheticEye, gimbal_rotation
from baselines.naive import NaiveSaccadePolicy, gimbal_angles, gimbal_direction, naive_angles
from dijit_gym.camera_model import CameraIntrinsics, angle_from_center
from dijit_gym.envs.actions import MotorActionMapping
from dijit_gym.head import CAMERAS, MOTOR_HOME, MOTOR_INDEX, PAN_TILT

K = CameraIntrinsics.from_sensor(640, 432)


def test_gimbal_direction_is_the_pan_tilt_rotation_and_angles_invert_it():
    rng = np.random.default_rng(0)
    for _ in range(50):
        p, t = rng.uniform(-40, 40), rng.uniform(-45, 45)
        ray = rng.normal(size=3)
        assert np.allclose(gimbal_direction(p, t, ray), gimbal_rotation(p, t) @ ray)
        assert np.allclose(gimbal_angles(gimbal_direction(p, t, np.array([0, 0, 1.0]))), (p, t))


def test_from_home_along_one_axis_it_is_minus_atan():
    u = K.center[0] + 100.0
    pan, tilt = naive_angles(K, (u, K.center[1]), 0.0, 0.0)
    assert pan == pytest.approx(-np.degrees(np.arctan(100.0 / K.fx))) and tilt == pytest.approx(0.0, abs=1e-12)
    pan, tilt = naive_angles(K, (K.center[0], K.center[1] - 60.0), 0.0, 0.0)
    assert tilt == pytest.approx(np.degrees(np.arctan(60.0 / K.fy))) and pan == pytest.approx(0.0, abs=1e-12)


def test_on_a_precise_robot_it_is_exact_from_any_start():
    eye = SyntheticEye(K)
    rng = np.random.default_rng(1)
    for _ in range(100):
        p0, t0 = rng.uniform(-25, 25), rng.uniform(-25, 25)
        px = rng.uniform([20, 20], [620, 412])
        p, t = naive_angles(K, px, p0, t0)
        point = eye.rotation(p0, t0) @ np.array([*(px - K.center) / (K.fx, K.fy), 1.0])
        assert angle_from_center(K, eye.project(p, t, point)).total_deg < 1e-6


def test_on_an_imprecise_robot_its_error_grows_with_the_saccade():
    eye = SyntheticEye(K, pan_gain=1.08, tilt_from_pan=-0.06, axis_roll_deg=2.5)
    errors = []
    for amplitude in (2.0, 6.0, 12.0, 18.0):
        px = K.center + (K.fx * np.tan(np.radians(amplitude)), 0.0)
        point = eye.rotation(0, 0) @ np.array([*(px - K.center) / (K.fx, K.fy), 1.0])
        errors.append(angle_from_center(K, eye.project(*naive_angles(K, px, 0, 0), point)).total_deg)
    assert np.all(np.diff(errors) > 0) and errors[-1] > 1.0


def test_predict_returns_the_naive_command_as_an_action():
    motors = tuple(MOTOR_INDEX[n] for n in ("left_pan", "left_tilt", "right_pan", "right_tilt"))
    mapping = MotorActionMapping(motors, "absolute")
    policy = NaiveSaccadePolicy(mapping, K)
    start = MOTOR_HOME.copy()
    start[list(motors)] = [5, -3, 4, -3]
    px = np.array([[420.0, 150.0], [200.0, 300.0]], np.float32)
    obs = {"target_px": px, "target_visible": np.ones(2, np.float32), "motors": start.astype(np.float32)}
    action, state = policy.predict(obs, episode_start=np.array([True]))
    values = mapping.to_motor_values(action, start)
    for e, cam in enumerate(CAMERAS):
        ip, it = PAN_TILT[cam]
        p, t = naive_angles(K, px[e], start[ip], start[it])
        assert (values[ip], values[it]) == (round(p), round(t))
    assert state.tolist() == [1]


def test_signs_match_the_simulated_head():
    """A target right of and below centre needs negative pan (left is positive) and negative tilt."""
    env = gym.make("Dijit/Fixation-v3", build="nominal", image_size=(320, 216))
    try:
        policy = NaiveSaccadePolicy.from_env(env)
        obs, _ = env.reset(
            seed=0,
            options={
                "start": "home",
                "target": {"amplitude_deg": 6.0, "direction_deg": -45.0, "depth_m": 0.9},
            },
        )
        centre = env.unwrapped.head.intrinsics("left").center
        assert obs["target_px"][0][0] > centre[0] and obs["target_px"][0][1] > centre[1]
        action, _ = policy.predict(obs, episode_start=np.array([True]))
        values = env.unwrapped.action_mapping.to_motor_values(action, MOTOR_HOME)
        for cam in CAMERAS:
            pan, tilt = values[list(PAN_TILT[cam])]
            assert pan < 0 and tilt < 0
        _, _, _, _, info = env.step(action)
        assert info["left_error_deg"] < 1.0 and info["right_error_deg"] < 1.0
    finally:
        env.close()
