"""Servo behaviour the saccade problem depends on: speed, 1 deg steps, deadband, backlash, lag."""

import mujoco
import numpy as np
import pytest

from conftest import motor_vector
from dijit_gym.head import MOTOR_INDEX, validate_motor_values
from dijit_gym.sim import SimHead
from dijit_gym.sim.servo import SERVOS, TRACK_GRID_DEG, pulse_quantised_deg, track_reading_error

LEFT_PAN = MOTOR_INDEX["left_pan"]


def test_20_deg_eye_step_peaks_near_600_dps_and_settles():
    head = SimHead("nominal", imu_noise=False, sensor_noise=False)
    model, data = head.model, head.data
    qvel = head.index.servo_dof[LEFT_PAN]
    data.ctrl[head.index.actuators[LEFT_PAN]] = np.radians(20)
    speeds, angles = [], []
    for _ in range(int(0.2 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        speeds.append(np.degrees(data.qvel[qvel]))
        angles.append(np.degrees(data.qpos[head.index.servo_qpos[LEFT_PAN]]))
    peak = max(speeds)
    assert abs(peak - 600) <= 60, peak
    assert SERVOS["MG90S"].no_load_speed_dps == pytest.approx(600)
    assert abs(angles[-1] - 20) < 0.01 and abs(speeds[-1]) < 1.0
    assert max(angles) < 20.5  # no more than a small overshoot
    head.close()


def test_motor_values_are_whole_degrees():
    with pytest.raises(ValueError, match="integers"):
        validate_motor_values(motor_vector(left_pan=10) + np.eye(9)[0] * 0.4)
    with pytest.raises(ValueError, match="left_pan value 99 outside"):
        validate_motor_values(motor_vector(left_pan=99))
    with pytest.raises(ValueError, match="shape"):
        validate_motor_values([1, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        validate_motor_values(np.full(9, np.nan))


def test_one_motor_step_moves_the_camera_by_about_one_degree(nominal_head):
    """Consecutive motor values give camera angles one step apart and nothing in between."""
    nominal_head.reset(seed=0)
    pans = []
    for v in (10, 11, 12):
        nominal_head.move(motor_vector(left_pan=v))
        pans.append(nominal_head.ground_truth()["joint_deg"][0])
    steps = np.diff(pans)
    # PCA9685 pulses are 4.07 us = 0.37 deg apart, so whole degrees land within 0.19 deg.
    assert np.all(np.abs(steps - 1.0) < 0.38), steps
    assert np.all(np.abs(np.array(pans) - pulse_quantised_deg(np.array([10, 11, 12]))) < 0.02)


def _settle_from(head: SimHead, start: int, target: int) -> dict:
    head.reset(seed=0, motor_values=motor_vector(left_pan=start))
    head.move(motor_vector(left_pan=target))
    return head.ground_truth()


@pytest.fixture(scope="module")
def play_head():
    """Build seed 1 with its load effects off and 1.5 deg of pan play (wider than drawn, so that the
    servo's small overshoot does not take it all back): deadband and backlash decide the landing."""
    import dataclasses

    from dijit_gym.head import N_MOTORS
    from dijit_gym.sim import BuildParams, SimHead
    from dijit_gym.sim.build import LOAD_EFFECT_RANGES, per_motor

    off = {field: (0.0,) * N_MOTORS for field in LOAD_EFFECT_RANGES}
    play = per_motor(pan=1.5, tilt=0.7, roll=0.7, neck=1.0)
    head = SimHead(dataclasses.replace(BuildParams.from_seed(1), name="play", backlash_deg=play, **off))
    yield head
    head.close()


def test_deadband_and_backlash_depend_on_the_approach_direction(play_head):
    real_head = play_head
    deadband = real_head.build.deadband_deg[LEFT_PAN]
    backlash = real_head.build.backlash_deg[LEFT_PAN]
    assert deadband > 0.3 and backlash > 0.5
    below = _settle_from(real_head, 0, 10)
    above = _settle_from(real_head, 20, 10)
    shaft_gap = above["servo_shaft_deg"][LEFT_PAN] - below["servo_shaft_deg"][LEFT_PAN]
    assert shaft_gap == pytest.approx(deadband, abs=0.05)  # each stops half a band short
    # The linkage trails the shaft inside the play, less what the servo's small overshoot took back.
    for truth, sign in ((below, -1), (above, +1)):
        lag = truth["servo_output_deg"][LEFT_PAN] - truth["servo_shaft_deg"][LEFT_PAN]
        assert 0.1 < sign * lag <= backlash / 2 + 1e-9, lag
    camera_gap = above["joint_deg"][0] - below["joint_deg"][0]
    assert camera_gap > deadband + 0.2


def test_play_operator_is_backlash():
    from dijit_gym.sim.linkage import play

    width = np.array([1.0])
    out = np.array([0.0])
    trace = []
    for driver in (0.4, 2.0, 1.8, 1.2, 0.5, 0.9):
        out = play(out, np.array([driver]), width)
        trace.append(float(out[0]))
    # Inside the gap nothing moves; pushed by an edge it follows half the gap behind.
    assert trace == pytest.approx([0.0, 1.5, 1.5, 1.5, 1.0, 1.0])


def test_a_change_inside_the_deadband_does_not_move_the_servo(play_head):
    real_head = play_head
    real_head.reset(seed=0, motor_values=motor_vector(left_pan=0))
    real_head.move(motor_vector(left_pan=10))
    before = real_head.ground_truth()["servo_shaft_deg"][LEFT_PAN]
    # A 1 deg step back moves; the shaft is then inside the band of a 0 deg step.
    real_head.move(motor_vector(left_pan=10))
    assert real_head.ground_truth()["servo_shaft_deg"][LEFT_PAN] == pytest.approx(before, abs=1e-3)


def test_the_right_eye_starts_about_33_ms_after_the_left(nominal_head):
    nominal_head.reset(seed=0)
    nominal_head.send_motor_command(motor_vector(left_pan=20, right_pan=20))
    started = {}
    for tick in range(1, 10):
        nominal_head.tick()
        shaft = nominal_head.ground_truth()["servo_shaft_deg"]
        for cam, i in (("left", 0), ("right", 3)):
            if cam not in started and shaft[i] > 0.5:
                started[cam] = tick
    lag_s = (started["right"] - started["left"]) / 60
    assert lag_s == pytest.approx(0.033, abs=0.001)


def test_imus_follow_the_camera_frames(nominal_head):
    nominal_head.reset(seed=0)
    yaw0 = nominal_head.state.imu_euler_deg[:, 2].copy()
    state = nominal_head.move(motor_vector(left_pan=15, right_tilt=-10))
    assert state.imu_euler_deg[0, 2] - yaw0[0] == pytest.approx(15, abs=0.4)
    assert state.imu_euler_deg[1, 1] == pytest.approx(10, abs=0.4)  # tilting down = pitch up
    assert state.imu_time_s == pytest.approx(state.tick / 60)


def test_track_reading_error_is_np_interp_bit_for_bit():
    """The one-pass interpolation must give np.interp's bits for every row: off-grid angles,
    whole degrees, the grid's ends, beyond them, and a hair below a node."""
    rng = np.random.default_rng(3)
    table = rng.normal(0.0, 1e-3, (9, TRACK_GRID_DEG.size))
    for _ in range(300):
        deg = np.concatenate(
            [
                rng.uniform(-130.0, 130.0, 4),
                rng.integers(-101, 102, 3).astype(float),
                np.nextafter(rng.integers(-100, 101, 2).astype(float), 0.0),
            ]
        )
        angle = np.radians(deg)
        clipped = np.clip(np.degrees(angle), TRACK_GRID_DEG[0], TRACK_GRID_DEG[-1])
        expected = np.array([np.interp(d, TRACK_GRID_DEG, row) for d, row in zip(clipped, table)])
        assert np.array_equal(track_reading_error(table, angle).view(np.int64), expected.view(np.int64))
