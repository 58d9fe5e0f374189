"""SimHead's cached camera poses follow every move and reset (they are computed once per joint update)."""

import mujoco
import numpy as np

from dijit_gym.head import MOTOR_HOME, MOTOR_INDEX
from dijit_gym.sim import SimHead
from dijit_gym.sim.eye_geometry import OPENCV_FROM_MUJOCO_CAM


def _fresh_pose(head: SimHead, camera: str) -> tuple[np.ndarray, np.ndarray]:
    """The pose straight from MjData, with no cache."""
    mujoco.mj_camlight(head.model, head.data)
    i = head.index.cameras[camera]
    return head.data.cam_xmat[i].reshape(3, 3) * OPENCV_FROM_MUJOCO_CAM, head.data.cam_xpos[i].copy()


def _assert_fresh(head: SimHead, point) -> None:
    for cam in ("left", "right"):
        rot, centre = head.camera_pose(cam)
        fresh_rot, fresh_centre = _fresh_pose(head, cam)
        assert np.array_equal(rot, fresh_rot) and np.array_equal(centre, fresh_centre)
        rot_c = fresh_rot.T @ (np.asarray(point) - fresh_centre)
        k = head.true_intrinsics(cam)
        expected = k.project(rot_c)
        assert np.allclose(head.project(cam, point), expected, atol=1e-9)
        assert head.project_floats(cam, list(point)) == tuple(head.project(cam, point).tolist())


def test_camera_poses_follow_moves_and_resets():
    head = SimHead(1, image_size=(64, 48))
    start = head.camera_pose("left")
    point = tuple((start[1] + 1.0 * start[0][:, 2] + 0.05 * start[0][:, 0]).tolist())  # 1 m ahead, a bit right
    _assert_fresh(head, point)
    turned = MOTOR_HOME.copy()
    turned[MOTOR_INDEX["left_pan"]] += 12
    turned[MOTOR_INDEX["right_tilt"]] -= 8
    head.move(turned)
    assert not np.array_equal(head.camera_pose("left")[0], start[0])  # the cache did not stay
    _assert_fresh(head, point)
    head.tick()
    _assert_fresh(head, point)
    head.reset(motor_values=MOTOR_HOME)
    assert np.array_equal(head.camera_pose("left")[0], start[0])
    _assert_fresh(head, point)
    head.close()
