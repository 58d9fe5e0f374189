"""The BNO085 model: Euler conventions, noise small enough to settle on, drift that grows, Q14."""

import mujoco
import numpy as np
import pytest

from dijit_gym.sim.imu import (
    Q14,
    YAW_DRIFT_DEG_PER_MIN,
    ImuModel,
    euler_deg_to_quat,
    quat_to_euler_deg,
)

TICK_S = 1.0 / 60.0


def axis_quat(axis, angle_deg) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, dtype=np.float64), np.radians(angle_deg))
    return q


def rot(axis: str, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


# ---- conventions ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "axis, angle, expected",
    [
        ((1, 0, 0), -15.0, (-15.0, 0.0, 0.0)),
        ((0, 1, 0), 20.0, (0.0, 20.0, 0.0)),
        ((0, 0, 1), 30.0, (0.0, 0.0, 30.0)),
        ((0, 0, 1), 179.0, (0.0, 0.0, 179.0)),
        ((0, 0, 1), -135.0, (0.0, 0.0, -135.0)),
    ],
)
def test_single_axis_rotations(axis, angle, expected):
    np.testing.assert_allclose(quat_to_euler_deg(axis_quat(axis, angle)), expected, atol=1e-9)


def test_euler_is_intrinsic_zyx_of_mujocos_body_to_world_quaternion():
    rng = np.random.default_rng(0)
    for _ in range(50):
        roll, pitch, yaw = rng.uniform([-170, -85, -170], [170, 85, 170])
        q = euler_deg_to_quat(roll, pitch, yaw)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q)
        expected = rot("z", yaw) @ rot("y", pitch) @ rot("x", roll)
        np.testing.assert_allclose(mat.reshape(3, 3), expected, atol=1e-12)
        np.testing.assert_allclose(quat_to_euler_deg(q), (roll, pitch, yaw), atol=1e-9)
        # q and -q are the same rotation; scale does not matter either
        np.testing.assert_allclose(quat_to_euler_deg(-3.0 * q), (roll, pitch, yaw), atol=1e-9)


def test_conversions_are_vectorised():
    angles = np.array([[10.0, -20.0, 30.0], [0.0, 45.0, -90.0], [-5.0, 0.0, 0.0]])
    q = euler_deg_to_quat(angles[:, 0], angles[:, 1], angles[:, 2])
    assert q.shape == (3, 4)
    np.testing.assert_allclose(quat_to_euler_deg(q), angles, atol=1e-9)


# ---- the model ------------------------------------------------------------------------------
def test_noise_off_reads_exact_values():
    imu = ImuModel(np.random.default_rng(0), noise=False)
    q = euler_deg_to_quat(3.0, -12.5, 47.0)
    for tick in range(5):
        np.testing.assert_allclose(imu.read(q, tick * TICK_S), (3.0, -12.5, 47.0), atol=1e-9)
    assert imu.accuracy_deg == 0.0


def test_still_head_reads_still_tick_to_tick():
    imu = ImuModel(np.random.default_rng(1))
    q = euler_deg_to_quat(2.0, -10.0, 25.0)
    reads = np.array([imu.read(q, i * TICK_S) for i in range(1200)])  # 20 s at 60 Hz
    steps = np.abs(np.diff(reads, axis=0))
    assert steps.max() < 0.1  # the head's settle() tolerance
    assert np.percentile(steps, 99) < 0.05
    # white noise of the order of 0.01 deg on every axis; errors far below the datasheet's degrees
    jitter = np.diff(reads, axis=0).std(axis=0) / np.sqrt(2)
    assert np.all(jitter > 0.003) and np.all(jitter < 0.03)
    assert np.abs(reads - (2.0, -10.0, 25.0)).max() < 1.5


def test_reads_are_q14_quaternions():
    imu = ImuModel(np.random.default_rng(2))
    q = euler_deg_to_quat(1.0, 2.0, 3.0)
    out = imu.read(q, 0.0)
    reported = imu.last_quaternion
    np.testing.assert_allclose(reported / Q14, np.round(reported / Q14), atol=1e-9)
    np.testing.assert_allclose(out, quat_to_euler_deg(reported), atol=1e-12)
    assert abs(np.linalg.norm(reported) - 1.0) < 4 * Q14


def test_heading_drifts_like_a_random_walk_and_tilt_stays_bounded():
    n_imus, minutes = 96, 4
    times = np.arange(0, 60 * minutes + 1, 2.0)  # a sample every 2 s is enough for the bias
    q = euler_deg_to_quat(0.0, 5.0, 0.0)
    errors = np.empty((n_imus, len(times), 3))
    for k in range(n_imus):
        imu = ImuModel(np.random.default_rng(100 + k))
        errors[k] = [imu.read(q, t) - (0.0, 5.0, 0.0) for t in times]
    spread = errors.std(axis=0)  # across IMUs, per time and axis
    at = {m: np.searchsorted(times, 60 * m) for m in (1, minutes)}
    # heading: 0.5 deg after a minute (datasheet), growing as sqrt(time)
    assert spread[at[1], 2] == pytest.approx(YAW_DRIFT_DEG_PER_MIN, rel=0.3)
    assert spread[at[minutes], 2] == pytest.approx(YAW_DRIFT_DEG_PER_MIN * np.sqrt(minutes), rel=0.3)
    assert spread[at[minutes], 2] > spread[at[1], 2] > spread[1, 2]
    # tilt wanders but gravity holds it: far below the heading spread, and not growing
    assert np.all(spread[at[minutes], :2] < 0.3)
    assert np.all(spread[at[minutes], :2] < 0.5 * spread[at[minutes], 2])


def test_accuracy_estimate_grows_with_time():
    imu = ImuModel(np.random.default_rng(3))
    q = euler_deg_to_quat(0.0, 0.0, 0.0)
    imu.read(q, 0.0)
    early = imu.accuracy_deg
    imu.read(q, 600.0)
    late = imu.accuracy_deg
    assert 0.0 < early < late
    assert late == pytest.approx(YAW_DRIFT_DEG_PER_MIN * np.sqrt(10), rel=0.1)


def test_seeded_reproducibility_and_reset():
    q = euler_deg_to_quat(4.0, -7.0, 60.0)
    times = [i * TICK_S for i in range(30)]
    a = ImuModel(np.random.default_rng(9))
    b = ImuModel(np.random.default_rng(9))
    ra = np.array([a.read(q, t) for t in times])
    rb = np.array([b.read(q, t) for t in times])
    np.testing.assert_array_equal(ra, rb)
    c = ImuModel(np.random.default_rng(10))
    assert np.any(np.array([c.read(q, t) for t in times]) != ra)
    # reset: the bias starts over and time may start again from zero
    a.reset()
    assert np.all(a.bias_rad == 0.0)
    a.read(q, 0.0)


def test_bad_inputs_are_rejected():
    imu = ImuModel(np.random.default_rng(0))
    with pytest.raises(ValueError, match="quat"):
        imu.read([1.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="quat"):
        imu.read([0.0, 0.0, 0.0, 0.0], 0.0)
    imu.read([1.0, 0.0, 0.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="backwards"):
        imu.read([1.0, 0.0, 0.0, 0.0], 0.5)


@pytest.mark.parametrize("white_deg", [0.01, 1.0])
def test_the_simulated_heads_imu_noise_is_the_one_asked_for(white_deg):
    """SimHead(imu_white_noise_deg=...) reaches both IMUs: their tick-to-tick jitter at rest scales with it."""
    from dijit_gym.sim import SimHead

    with SimHead(0, image_size=(64, 48), imu_white_noise_deg=white_deg) as head:
        head.reset()
        reads = np.array([head.tick().imu_euler_deg for _ in range(240)])
    for eye in range(2):
        series = reads[:, eye]
        jitter = np.diff(series, axis=0).std(axis=0) / np.sqrt(2)
        assert np.all(jitter > 0.3 * white_deg) and np.all(jitter < 3 * white_deg), (eye, jitter)
