"""The MJCF: loads cleanly, has the paper's geometry, and its cameras obey their intrinsics."""

import mujoco
import numpy as np
import pytest

from dijit_gym.camera_model import CameraIntrinsics
from dijit_gym.head import CAMERAS
from dijit_gym.markers import detect_target
from dijit_gym.sim.build import make_build
from dijit_gym.sim.model import ASSET_DIR, HEAD_JOINTS, SCENE_XML, load_model
from dijit_gym.sim.servo import SERVOS


def test_scene_loads_and_steps_without_warnings():
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.keyframe("home").id)
    data.ctrl[:] = np.radians(20)
    mujoco.mj_step(model, data, nstep=600)
    assert all(w.number == 0 for w in data.warning), [w.number for w in data.warning]
    assert np.all(np.isfinite(data.qpos))


@pytest.mark.parametrize("build", ["nominal", 0, 7])
def test_every_build_compiles_and_steps_without_warnings(build):
    model = load_model(make_build(build), (320, 216))
    data = mujoco.MjData(model)
    data.ctrl[:] = np.radians(-30)
    mujoco.mj_step(model, data, nstep=300)
    assert all(w.number == 0 for w in data.warning)


def test_joint_ranges_are_the_papers():
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    ranges = {name: tuple(np.degrees(model.joint(name).range).round(6)) for name in HEAD_JOINTS}
    for cam in CAMERAS:
        assert ranges[f"{cam}_eye_pan"] == (-40, 40)
        assert ranges[f"{cam}_eye_tilt"] == (-46, 46)
    assert ranges["neck_pan"] == (-135, 135)
    assert ranges["neck_pitch"] == (-40, 38)


def test_baseline_is_115_mm(nominal_head):
    _, left = nominal_head.camera_pose("left")
    _, right = nominal_head.camera_pose("right")
    assert np.linalg.norm(left - right) == pytest.approx(0.115, abs=1e-9)


def test_servo_classes_match_their_datasheets():
    """The numbers written in dijit.xml are the ones servo.py derives from the datasheets."""
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    for actuator, servo in (("left_pan", "MG90S"), ("neck_pan", "20kg"), ("neck_left", "HS-422")):
        gains = SERVOS[servo].actuator_gains()
        act = model.actuator(actuator)
        joint = model.joint(f"{actuator}_servo")
        assert act.gainprm[0] == pytest.approx(gains["kp"], rel=1e-3)
        assert -act.biasprm[2] == pytest.approx(gains["kv"], rel=1e-3)
        assert act.forcerange[1] == pytest.approx(gains["force"], rel=1e-3)
        assert model.dof_damping[joint.dofadr[0]] == pytest.approx(gains["damping"], rel=1e-3)
        assert model.dof_armature[joint.dofadr[0]] == pytest.approx(gains["armature"], rel=1e-3)


def test_field_of_view_is_about_40_by_30_degrees():
    fov = CameraIntrinsics.from_sensor(640, 432).fov_deg
    assert 40 <= fov[0] <= 44 and 28 <= fov[1] <= 31


@pytest.mark.parametrize("build", ["nominal", 3])
def test_a_known_point_renders_where_the_intrinsics_project_it(build):
    """Detect the rendered ArUco marker and compare with the pinhole projection (principal
    point offsets included for the realistic build)."""
    from dijit_gym.sim import SimHead

    head = SimHead(build, sensor_noise=False, imu_noise=False, detection_noise_px=0.0)
    try:
        for offset in ((0.8, 0.0, 0.0), (0.7, 0.12, 0.06), (1.2, -0.2, -0.1)):
            head.scene.place_target(head.scene.eye_midpoint + np.array(offset))
            images = head.capture()
            for cam in CAMERAS:
                detected = detect_target(images[cam])
                projected = head.project(cam, head.scene.target_position)
                assert detected is not None
                assert np.linalg.norm(detected - projected) < 0.3, (cam, offset, detected, projected)
    finally:
        head.close()


def test_marker_assets_are_what_the_generator_makes():
    import cv2

    from dijit_gym import markers

    board = cv2.imread(str(ASSET_DIR / "charuco_board.png"), cv2.IMREAD_GRAYSCALE)
    target = cv2.imread(str(ASSET_DIR / "aruco_target.png"), cv2.IMREAD_GRAYSCALE)
    assert np.array_equal(board, markers.board_image())
    assert np.array_equal(target, markers.target_image())


def test_the_rendered_board_has_the_board_specs_size():
    """The plane the texture is drawn on is the printed board's size (the scene's ground-truth
    board pose and the calibration's corner positions assume it)."""
    from dijit_gym import markers

    model = mujoco.MjModel.from_xml_path(str(ASSET_DIR / "scene.xml"))
    half = model.geom("board").size[:2]
    assert np.allclose(2 * half, markers.BOARD.size_m)
