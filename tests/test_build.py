"""Build seeds: each is one reproducible physical unit; the nominal build is the ideal head."""

import numpy as np
import pytest

from conftest import motor_vector
from dijit_gym.sim import BuildParams, SimHead, make_build
from dijit_gym.sim.linkage import FourBar, HeadLinkage


def test_build_seeds_are_reproducible_and_differ():
    assert BuildParams.from_seed(5) == BuildParams.from_seed(5)
    assert BuildParams.from_seed(5).build_id == BuildParams.from_seed(5).build_id
    ids = {BuildParams.from_seed(s).build_id for s in range(20)}
    assert len(ids) == 20
    a, b = BuildParams.from_seed(5), BuildParams.from_seed(6)
    assert a.eyes["left"].principal_offset_sensor_px != b.eyes["left"].principal_offset_sensor_px
    assert a.backlash_deg != b.backlash_deg


@pytest.mark.parametrize("bad", [-1, 1.5, "seven", True])
def test_bad_builds_are_rejected_with_what_is_allowed(bad):
    with pytest.raises(ValueError, match="nominal|non-negative integer"):
        make_build(bad)


def test_nominal_linkages_are_exact_and_realistic_ones_are_not():
    grid = np.linspace(-40, 40, 81)
    assert np.allclose(FourBar.parallelogram().output_deg(grid), grid, atol=1e-9)
    real = BuildParams.from_seed(0).eyes["left"].linkage.pan.output_deg(grid)
    gain = np.diff(real) / np.diff(grid)
    assert gain.max() - gain.min() > 0.02  # nonlinear
    assert np.all(np.abs(real - grid)[np.abs(grid) >= 20] > 1.0)  # far from motor = camera angle


def test_tabulated_linkage_matches_the_exact_four_bars():
    build = BuildParams.from_seed(3)
    eyes = [build.eyes[c].linkage for c in ("left", "right")]
    table = HeadLinkage(eyes, build.neck)
    rng = np.random.default_rng(0)
    for _ in range(50):
        servo = rng.uniform(-45, 45, 9)
        exact = np.concatenate(
            [
                eyes[0].joints_deg(*servo[0:3]),
                eyes[1].joints_deg(*servo[3:6]),
                build.neck.joints_deg(*servo[6:9]),
            ]
        )
        assert np.allclose(table.joints_deg(servo), exact, atol=1e-6)


def test_nominal_head_rotates_each_camera_about_its_optical_centre(nominal_head):
    nominal_head.reset(seed=0)
    centres0 = [nominal_head.camera_pose(c)[1] for c in ("left", "right")]
    nominal_head.move(motor_vector(left_pan=25, left_tilt=-15, right_pan=-10, right_tilt=20))
    for cam, c0 in zip(("left", "right"), centres0):
        rot, centre = nominal_head.camera_pose(cam)
        assert np.allclose(centre, c0, atol=1e-9)  # pure rotation
        k = nominal_head.true_intrinsics(cam)
        assert np.allclose((k.cx, k.cy), k.center)  # principal point at the image centre
    truth = nominal_head.ground_truth()["joint_deg"]
    assert truth[[0, 1, 3, 4]] == pytest.approx([25, -15, -10, 20], abs=0.2)  # motor = camera angle


def test_a_realistic_build_breaks_every_ideal_assumption():
    head = SimHead(2, imu_noise=False, sensor_noise=False)
    c0 = head.camera_pose("left")[1]
    home = head.ground_truth()["joint_deg"]
    head.move(motor_vector(left_pan=25))
    assert np.linalg.norm(head.camera_pose("left")[1] - c0) > 0.002  # optical centre moves (~3 mm)
    moved = head.ground_truth()["joint_deg"] - home
    assert abs(moved[0] - 25) > 1.0  # camera angle != motor angle
    assert abs(moved[1]) > 0.3  # panning drags tilt (cross-coupling)
    k = head.true_intrinsics("left")
    assert np.linalg.norm(np.array([k.cx, k.cy]) - k.center) > 0.5
    head.close()
