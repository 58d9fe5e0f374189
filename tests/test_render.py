"""The one-pass stereo renderer draws what MuJoCo's own Renderer draws, camera by camera."""

import mujoco
import numpy as np
import pytest

from dijit_gym.head import CAMERAS
from dijit_gym.sim import SimHead
from dijit_gym.sim.render import HEAD_BODY_GROUP, BinocularRenderer


@pytest.fixture(scope="module")
def head():
    head = SimHead(1, image_size=(96, 64), sensor_noise=False)
    head.move(head.state.motor_command + np.array([6, -4, 0, -3, 5, 0, 0, 0, 0]))
    head.scene.place_target(head.scene.eye_midpoint + np.array([0.8, 0.03, 0.02]))
    mujoco.mj_forward(head.model, head.data)
    yield head
    head.close()


def _reference(head, camera: str, depth: bool) -> np.ndarray:
    model = head.model
    saved = model.vis.quality.offsamples
    model.vis.quality.offsamples = 0  # as the stereo renderer
    try:
        with mujoco.Renderer(model, height=64, width=96) as renderer:
            option = mujoco.MjvOption()
            option.geomgroup[HEAD_BODY_GROUP] = 0
            if depth:
                renderer.enable_depth_rendering()
            renderer.update_scene(head.data, camera=camera, scene_option=option)
            return renderer.render().copy()
    finally:
        model.vis.quality.offsamples = saved


def test_stereo_pass_matches_per_camera_renders(head):
    frames = BinocularRenderer(head.model, 96, 64, CAMERAS).render(head.data, depth=True)
    for cam in CAMERAS:
        rgb, depth = frames[cam]
        ref_rgb, ref_depth = _reference(head, cam, False), _reference(head, cam, True)
        diff = np.abs(rgb.astype(int) - ref_rgb.astype(int))
        assert diff.mean() < 0.05 and diff.max() <= 2, cam
        np.testing.assert_allclose(depth, ref_depth, rtol=2e-3)
    # the two halves really are two cameras: the eyes look at the target from 115 mm apart
    assert np.abs(frames["left"][0].astype(int) - frames["right"][0].astype(int)).mean() > 2


def test_renderer_refuses_other_than_two_cameras(head):
    with pytest.raises(ValueError, match="exactly two"):
        BinocularRenderer(head.model, 32, 32, ("left",))
