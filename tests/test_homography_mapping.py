"""The homography mapping on closed-form eyes: interpolation, nearest c_k, range, predict()."""

import warnings

import numpy as np
import pytest

from baselines.homography.interpolation import extrapolate_missing, interpolate_grid
from baselines.homography.mapping import CameraMapping, SaccadeMapping, TargetOutOfRangeError
from baselines.homography.policy import HomographySaccadePolicy
from baselines.homography.synthetic import gimbal_rotation, ideal_eyes, synthetic_calibration
from baselines.naive import naive_angles
from dijit_gym.camera_model import angle_from_center
from dijit_gym.envs.actions import MotorActionMapping
from dijit_gym.head import MOTOR_HI, MOTOR_HOME, MOTOR_INDEX, MOTOR_LO, PAN_TILT

DISTORTED = dict(
    pan_gain=1.1,
    tilt_gain=0.92,
    pan_from_tilt=0.08,
    tilt_from_pan=-0.06,
    quadratic=0.004,
    pan_offset_deg=1.5,
    tilt_offset_deg=-1.0,
    axis_roll_deg=3.0,
)
FIXATION_MOTORS = tuple(MOTOR_INDEX[n] for n in ("left_pan", "left_tilt", "right_pan", "right_tilt"))


def motors(lp=0, lt=0, rp=0, rt=0):
    m = MOTOR_HOME.copy()
    m[list(FIXATION_MOTORS)] = [lp, lt, rp, rt]
    return m


def target_in_view(eye, pan, tilt, amplitude_deg, direction_deg, depth=0.9):
    """A world point at this angle from the eye's current optical axis, and its pixel."""
    a, d = np.radians(amplitude_deg), np.radians(direction_deg)
    ray = np.array([np.tan(a) * np.cos(d), np.tan(a) * np.sin(d), 1.0])
    point = eye.rotation(pan, tilt) @ ray * depth
    return point, eye.project(pan, tilt, point)


def landing_error(eye, pan, tilt, point):
    return angle_from_center(eye.intrinsics, eye.project(pan, tilt, point)).total_deg


# ---- interpolation -----------------------------------------------------------------------------


def test_interpolation_is_exact_on_nodes_and_continuous_between():
    rng = np.random.default_rng(0)
    pan, tilt = np.arange(-20, 21, 5), np.array([-20, -12, -5, 0, 7, 20])
    values = rng.normal(size=(pan.size, tilt.size, 2))
    at_nodes = interpolate_grid(values, pan, tilt, pan, tilt)
    assert np.allclose(at_nodes, values, atol=1e-12)
    fine_p, fine_t = np.linspace(-20, 20, 401), np.linspace(-20, 20, 401)
    fine = interpolate_grid(values, pan, tilt, fine_p, fine_t)
    # Continuity: neighbouring samples 0.1 deg apart differ by at most slope * 0.1.
    slope = max(np.abs(np.diff(values, axis=0)).max() / 5, np.abs(np.diff(values, axis=1)).max() / 5)
    assert np.abs(np.diff(fine, axis=0)).max() <= slope * 0.1 + 1e-9
    assert np.abs(np.diff(fine, axis=1)).max() <= slope * 0.1 + 1e-9
    # Bilinear: the midpoint of a cell is the mean of its corners.
    mid = interpolate_grid(values, pan, tilt, [2.5], [3.5])[0, 0]
    assert np.allclose(mid, values[4:6, 3:5].mean(axis=(0, 1)))


def test_an_unknown_view_only_spoils_what_leans_on_it():
    pan, tilt = np.arange(0, 20, 5), np.arange(0, 20, 5)
    values = np.ones((4, 4))
    values[2, 2] = np.nan
    out = interpolate_grid(values, pan, tilt, np.arange(0, 16), np.arange(0, 16))
    assert np.isnan(out[10, 10]) and np.isnan(out[8, 12])  # the node itself and its cells
    assert out[5, 5] == 1.0 and out[10, 5] == 1.0 and out[15, 15] == 1.0


def test_extrapolation_fills_an_edge_column_exactly_for_linear_data():
    pan, tilt = np.arange(-20, 21, 5), np.arange(-10, 11, 5)
    pp, tt = np.meshgrid(pan, tilt, indexing="ij")
    values = np.stack([3 * pp + 1, -2 * tt + 0.5 * pp], axis=-1).astype(float)
    known = np.ones(pp.shape, bool)
    known[-1, :] = False  # the board left the image at the last pan column
    known[0, 0] = False
    holed = np.where(known[..., None], values, np.nan)
    filled, ok = extrapolate_missing(holed, known, pan, tilt)
    assert ok.all()
    assert np.allclose(filled, values)


# ---- the mapping -------------------------------------------------------------------------------


def test_composed_homographies_are_the_pure_rotation_ones():
    eyes = ideal_eyes()
    cal = synthetic_calibration(eyes)
    m = CameraMapping(cal.cameras["left"], cal.image_size)
    k = eyes["left"].intrinsics.matrix
    centre = np.array([*m.centre, 1.0])
    grids = m._grids.reshape(9, 9, m.cand_pan.size, m.cand_tilt.size, 2)
    for (si, sj), (ki, kj) in [((4, 4), (6, 2)), ((0, 8), (3, 3)), ((7, 1), (7, 1))]:
        rs = gimbal_rotation(cal.cameras["left"].pan_nodes[si], cal.cameras["left"].tilt_nodes[sj])
        rk = gimbal_rotation(cal.cameras["left"].pan_nodes[ki], cal.cameras["left"].tilt_nodes[kj])
        h = k @ rs.T @ rk @ np.linalg.inv(k)
        c = h @ centre
        qi, qj = 5 * ki, 5 * kj  # integer candidate index of that node
        assert np.allclose(grids[si, sj, qi, qj], c[:2] / c[2], atol=1e-6)


@pytest.mark.parametrize("distortion", [{}, DISTORTED], ids=["ideal", "distorted"])
def test_saccades_land_within_motor_resolution(distortion):
    eyes = ideal_eyes(**distortion)
    mapping = SaccadeMapping(synthetic_calibration(eyes))
    eye = eyes["left"]
    rng = np.random.default_rng(3)
    errors, naive_errors = [], []
    for _ in range(150):
        sp, st = (int(x) for x in rng.integers(-8, 9, 2))  # mostly between nodes
        point, px = target_in_view(eye, sp, st, rng.uniform(0, 11), rng.uniform(0, 360))
        plan = mapping.plan_eye("left", px, motors(sp, st))
        assert plan.in_range and plan.message == ""
        errors.append(landing_error(eye, plan.pan, plan.tilt, point))
        p, t = naive_angles(eye.intrinsics, px, sp, st)
        naive_errors.append(landing_error(eye, round(p), round(t), point))
    errors = np.array(errors)
    # 1 deg motor steps: the nearest state is at most half a step away on each axis (0.71 deg).
    assert errors.max() < 0.8
    assert errors.mean() < 0.5
    if distortion:
        assert np.mean(naive_errors) > 1.5 * errors.mean()  # what the homography method buys


def test_a_target_outside_the_calibrated_range_is_reported():
    eyes = ideal_eyes()
    mapping = SaccadeMapping(synthetic_calibration(eyes, pan_nodes=range(-10, 11, 5), tilt_nodes=range(-10, 11, 5)))
    _, px = target_in_view(eyes["left"], 8, 0, 12.0, 180.0)  # needs pan about 20 (image left = +pan)
    plan = mapping.plan_eye("left", px, motors(8, 0))
    assert not plan.in_range and plan.pan == 10
    assert "outside the calibrated range" in plan.message
    with pytest.raises(TargetOutOfRangeError, match="calibrate a wider range"):
        mapping.command({"left": px, "right": None}, motors(8, 0), strict=True)
    inside = mapping.plan_eye("left", target_in_view(eyes["left"], 0, 0, 4.0, 30.0)[1], motors())
    assert inside.in_range


def test_a_start_outside_the_grid_is_clamped_with_a_message():
    eyes = ideal_eyes()
    mapping = SaccadeMapping(synthetic_calibration(eyes, pan_nodes=range(-10, 11, 5), tilt_nodes=range(-10, 11, 5)))
    _, px = target_in_view(eyes["left"], 14, 0, 1.0, 0.0)
    plan = mapping.plan_eye("left", px, motors(14, 0))
    assert not plan.start_in_grid and "outside the calibrated grid" in plan.message


def test_skipped_views_at_the_edge_and_inside_are_tolerated():
    eyes = ideal_eyes(**DISTORTED)
    skip = {"left": [(20, t) for t in range(-20, 21, 5)] + [(0, 5)]}
    mapping = SaccadeMapping(synthetic_calibration(eyes, skip=skip))
    cam = mapping.cameras["left"]
    assert cam.usable.all() and not cam.valid[-1].any()  # the edge column is extrapolated
    eye = eyes["left"]
    for sp, st, amp, direction in [(16, 0, 4.0, 180.0), (3, 6, 3.0, 60.0), (18, 2, 2.0, 90.0)]:
        point, px = target_in_view(eye, sp, st, amp, direction)
        plan = mapping.plan_eye("left", px, motors(sp, st))
        assert landing_error(eye, plan.pan, plan.tilt, point) < 1.0


def test_too_few_views_is_a_clear_error():
    eyes = ideal_eyes()
    skip = {"left": [(p, t) for p in range(-20, 21, 5) for t in range(-20, 21, 5) if (p, t) != (0, 0)]}
    with pytest.raises(ValueError, match="only 1 calibration views are usable"):
        SaccadeMapping(synthetic_calibration(eyes, skip=skip))


def test_a_binocular_saccade_from_between_nodes_is_repeatable_and_in_range():
    # Its speed (paper: 12 ms; target 1 ms) is measured in benchmarks/bench_calibration.py.
    mapping = SaccadeMapping(synthetic_calibration(ideal_eyes()))
    targets = {"left": np.array([400.0, 190.0]), "right": np.array([250.0, 260.0])}
    start = motors(3, -2, 7, 1)  # between nodes: bilinear over four start views
    first, _ = mapping.command(targets, start)
    for _ in range(5):
        again, _ = mapping.command(targets, start)
        assert np.array_equal(again, first)
    assert np.all((MOTOR_LO <= first) & (first <= MOTOR_HI))
    moved = list(FIXATION_MOTORS)
    assert np.any(first[moved] != start[moved])  # off-centre targets: both eyes saccade
    untouched = [i for i in range(first.size) if i not in moved]
    assert np.array_equal(first[untouched], start[untouched])


# ---- the policy --------------------------------------------------------------------------------


def _obs(px_left, px_right, m, visible=(1.0, 1.0)):
    return {
        "target_px": np.array([px_left, px_right], dtype=np.float32),
        "target_visible": np.array(visible, dtype=np.float32),
        "motors": m.astype(np.float32),
        "imu": np.zeros((2, 3), np.float32),
    }


def test_predict_follows_sb3_conventions_and_the_corrective_rule():
    eyes = ideal_eyes(**DISTORTED)
    cal = synthetic_calibration(eyes)
    mapping = MotorActionMapping(FIXATION_MOTORS, "relative", 30.0)
    policy = HomographySaccadePolicy(cal, mapping)
    start = motors(2, -3, 2, -3)
    _, px_l = target_in_view(eyes["left"], 2, -3, 7.0, 20.0)
    _, px_r = target_in_view(eyes["right"], 2, -3, 7.0, 20.0)
    obs = _obs(px_l, px_r, start)
    action, state = policy.predict(obs)
    assert action.shape == (4,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
    assert state.tolist() == [1]
    command = mapping.to_motor_values(action, start)
    expected, _ = policy.mapping.command({"left": px_l, "right": px_r}, start)
    assert np.array_equal(command, expected)
    # Batched observations give the same actions per env.
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    actions, states = policy.predict(batch, episode_start=np.array([True, True]))
    assert actions.shape == (2, 4) and np.allclose(actions[0], action) and states.tolist() == [1, 1]
    # Corrective step: an eye within 1 deg holds; an eye further off saccades again.
    near = eyes["left"].intrinsics.center + [8.0, 0.0]  # about 0.55 deg
    far = eyes["left"].intrinsics.center + [40.0, 0.0]  # about 2.8 deg
    action2, _ = policy.predict(_obs(near, far, start), state=state, episode_start=np.array([False]))
    assert np.all(action2[:2] == 0) and np.any(action2[2:] != 0)
    # The same pixels as a primary saccade move both eyes; an unseen target holds its eye.
    action3, _ = policy.predict(_obs(near, far, start, visible=(0.0, 1.0)), episode_start=np.array([True]))
    assert np.all(action3[:2] == 0) and np.any(action3[2:] != 0)


def test_policy_out_of_range_modes():
    eyes = ideal_eyes()
    cal = synthetic_calibration(eyes, pan_nodes=range(-10, 11, 5), tilt_nodes=range(-10, 11, 5))
    mapping = MotorActionMapping(FIXATION_MOTORS, "relative", 30.0)
    _, px = target_in_view(eyes["left"], 8, 0, 12.0, 180.0)
    obs = _obs(px, eyes["right"].intrinsics.center, motors(8, 0, 8, 0))
    with pytest.raises(TargetOutOfRangeError):
        HomographySaccadePolicy(cal, mapping, out_of_range="raise").predict(obs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        action, _ = HomographySaccadePolicy(cal, mapping).predict(obs)
    assert any("outside the calibrated range" in str(w.message) for w in caught)
    assert mapping.to_motor_values(action, motors(8, 0, 8, 0))[PAN_TILT["left"][0]] == 10
