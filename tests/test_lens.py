"""Lens distortion: OpenCV's model in the intrinsics, in the rendered images and in the ground truth;
today's builds (no distortion) unchanged bit for bit."""

import dataclasses
import hashlib

import cv2
import gymnasium as gym
import numpy as np
import pytest

from conftest import numpy_cpu_features
from dijit_gym.camera_model import NO_DISTORTION, CameraIntrinsics, angle_from_center
from dijit_gym.head import CAMERAS
from dijit_gym.markers import BOARD, board_corners_local, charuco_board, detect_target
from dijit_gym.sim import SimHead
from dijit_gym.sim.build import DISTORTION_RANGE, STRONGEST_DISTORTIONS, BuildParams, EyeBuild
from dijit_gym.sim.lens import LensMaps
from dijit_gym.sim.render import BinocularRenderer

LENS = (-0.08, 0.01, 0.001, -0.001, 0.0)  # k1, k2, p1, p2, k3: barrel, within the documented range


def with_lens(build: BuildParams, distortion=LENS) -> BuildParams:
    eyes = {cam: dataclasses.replace(eye, distortion=distortion) for cam, eye in build.eyes.items()}
    return dataclasses.replace(build, name=f"{build.name}-lens", eyes=eyes)


def without_lens(build: BuildParams) -> BuildParams:
    """`build` with pinhole lenses, under its own name (a drawn build's other parameters kept)."""
    return dataclasses.replace(with_lens(build, NO_DISTORTION), name=build.name)


def quiet_head(build, **kwargs) -> SimHead:
    return SimHead(build, sensor_noise=False, imu_noise=False, detection_noise_px=0.0, **kwargs)


@pytest.fixture(scope="module")
def lens_intrinsics() -> CameraIntrinsics:
    head = quiet_head(with_lens(BuildParams.from_seed(3)))
    try:
        k = head.ground_truth()["left"]["intrinsics"]  # what the head reports as its truth
    finally:
        head.close()
    assert k.distortion == LENS and k.cx != (k.width - 1) / 2
    return k


def test_project_is_opencvs_and_ray_undoes_it(lens_intrinsics):
    k = lens_intrinsics
    rng = np.random.default_rng(0)
    points = np.c_[rng.uniform(-0.45, 0.45, (500, 2)) * 1.5, np.full(500, 1.5)] * rng.uniform(0.5, 2.0, (500, 1))
    reference = cv2.projectPoints(points, np.zeros(3), np.zeros(3), k.matrix, k.dist_coeffs)[0].reshape(-1, 2)
    pixels = k.project(points)
    np.testing.assert_allclose(pixels, reference, rtol=0, atol=1e-9)
    assert np.abs(pixels - CameraIntrinsics(*dataclasses.astuple(k)[:6]).project(points)).max() > 5  # it distorts
    rays = k.ray(pixels)
    np.testing.assert_allclose(rays, points / np.linalg.norm(points, axis=1, keepdims=True), rtol=0, atol=1e-9)
    np.testing.assert_allclose(k.project(rays), pixels, rtol=0, atol=1e-9)
    undistorted = cv2.undistortPoints(
        pixels.reshape(-1, 1, 2), k.matrix, k.dist_coeffs, criteria=(cv2.TERM_CRITERIA_COUNT, 50, 0)
    ).reshape(-1, 2)
    np.testing.assert_allclose(k.normalized(pixels), undistorted, rtol=0, atol=1e-9)
    # Another resolution: same coefficients (normalised coordinates), pixels scaled with the image.
    small = k.scaled(84, 84)
    assert small.distortion == LENS
    sx, sy = 84 / k.width, 84 / k.height
    np.testing.assert_allclose(small.project(points), (pixels + 0.5) * [sx, sy] - 0.5, atol=1e-9)


def test_angle_from_center_undoes_the_lens(lens_intrinsics):
    k = lens_intrinsics.centred()  # the paper's assumption: principal point at the image centre
    for direction in ((0.2, -0.1, 1.0), (-0.3, 0.25, 1.0), (0.0, 0.3, 1.0)):
        d = np.array(direction)
        error = angle_from_center(k, k.project(d))
        assert error.total_deg == pytest.approx(np.degrees(np.arccos(d[2] / np.linalg.norm(d))), abs=1e-9)
        # the pixel moved onto the horizontal axis: its ray's angle to the centre's
        u, v = k.project(d)
        on_axis = k.ray(np.array([u, k.center[1]]))
        assert error.horizontal_deg == pytest.approx(np.degrees(np.arccos(on_axis[2])), abs=1e-9)
    pinhole = dataclasses.replace(k, distortion=NO_DISTORTION)
    assert angle_from_center(pinhole, (600.0, 50.0)).total_deg != pytest.approx(
        angle_from_center(k, (600.0, 50.0)).total_deg, abs=0.1
    )


def test_builds_draw_their_lens_within_the_ranges_and_nominal_has_none():
    assert BuildParams.nominal().build_id == "nominal-416cbb4d22"  # as before lenses could distort
    assert all(eye.distortion == NO_DISTORTION for eye in BuildParams.nominal().eyes.values())
    drawn = np.array([eye.distortion for s in range(12) for eye in BuildParams.from_seed(s).eyes.values()])
    for column, key in enumerate(("k1", "k2", "p1", "p2")):
        lo, hi = DISTORTION_RANGE[key]
        assert lo <= drawn[:, column].min() < drawn[:, column].max() <= hi, key
    assert not drawn[:, 4].any()  # k3 stays 0
    seed0 = without_lens(BuildParams.from_seed(0))
    lens = with_lens(seed0)
    renamed = dataclasses.replace(lens, name="seed0")
    assert renamed.build_id != seed0.build_id  # a distorting lens is part of the unit's identity
    assert with_lens(seed0, (-0.08, 0, 0, 0, 0)).build_id != lens.build_id


@pytest.mark.parametrize("bad", [(0.1, 0.0), (0.1, 0.0, 0.0, 0.0, float("nan")), "abcde", None, (1e400,) * 5])
def test_bad_distortion_is_one_clear_error(bad):
    with pytest.raises(ValueError, match="5 finite numbers"):
        EyeBuild(BuildParams.nominal().eyes["left"].linkage, distortion=bad)
    with pytest.raises(ValueError, match="5 finite numbers"):
        CameraIntrinsics.from_sensor(64, 48, distortion=bad)


def test_a_lens_that_folds_the_image_is_refused():
    with pytest.raises(ValueError, match="folds the image"):
        quiet_head(with_lens(BuildParams.nominal(), (-1.5, 0.0, 0.0, 0.0, 0.0)), image_size=(64, 48)).capture()


def _board_errors(images: dict, head: SimHead) -> dict[str, np.ndarray]:
    """Per camera: detected ChArUco corners minus `project` of their true 3D positions (MuJoCo's
    board and camera poses), in pixels."""
    board = head.model.body("board").id
    rot, centre = head.data.xmat[board].reshape(3, 3), head.data.xpos[board]
    obj = board_corners_local()  # OpenCV: x right, y down from the top-left; the plane: centred, +y up
    width, height = BOARD.size_m
    world = centre + np.c_[obj[:, 0] - width / 2, height / 2 - obj[:, 1], np.zeros(len(obj))] @ rot.T
    detector = cv2.aruco.CharucoDetector(charuco_board())
    out = {}
    for cam in CAMERAS:
        corners, ids, _, _ = detector.detectBoard(cv2.cvtColor(images[cam], cv2.COLOR_RGB2GRAY))
        assert ids is not None and len(ids) >= 30, cam
        cam_rot, cam_centre = head.camera_pose(cam)
        expected = head.true_intrinsics(cam).project((world[ids.ravel()] - cam_centre) @ cam_rot)
        out[cam] = corners.reshape(-1, 2) - expected
    return out


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def test_rendered_board_corners_land_where_project_says():
    """The board, rendered through the lens, is detected where `project` puts its corners; the same
    build rendered as a pinhole (the remap skipped) is not."""
    build = BuildParams.from_seed(3)
    lens_head, pinhole_head = quiet_head(with_lens(build)), quiet_head(without_lens(build))
    try:
        for head in (lens_head, pinhole_head):
            head.scene.show_board(True, distance_m=0.9)
        assert lens_head._renderer(lens_head.image_size).margin != (0, 0)
        assert pinhole_head._renderer(pinhole_head.image_size).margin == (0, 0)
        distorted = _board_errors(lens_head.capture(), lens_head)
        skipped = _board_errors(pinhole_head.capture(), lens_head)  # pinhole pixels, lens projection
    finally:
        lens_head.close()
        pinhole_head.close()
    for cam in CAMERAS:
        assert _rms(distorted[cam]) < 0.3 and np.abs(distorted[cam]).max() < 0.6, cam
        assert _rms(skipped[cam]) > 0.6, cam  # without the remap the same assertion fails


def test_target_detection_and_ground_truth_see_the_lens():
    """The target, placed on the ray of a pixel near each image corner, is detected by OpenCV at
    that pixel, and the ideal detector reports it there too."""
    head = quiet_head(with_lens(BuildParams.from_seed(3)))  # target_detector="projection"
    try:
        for cam in CAMERAS:
            k = head.true_intrinsics(cam)
            rot, centre = head.camera_pose(cam)
            for pixel in ((70.0, 60.0), (570.0, 65.0), (75.0, 370.0), (565.0, 365.0)):
                head.scene.place_target(centre + rot @ (0.7 * k.ray(pixel)))
                np.testing.assert_allclose(head.project(cam, head.scene.target_position), pixel, atol=1e-9)
                pinhole = dataclasses.replace(k, distortion=NO_DISTORTION).project(k.ray(pixel))
                assert np.linalg.norm(pinhole - pixel) > 2, (cam, pixel)  # far enough out to tell
                detected = detect_target(head.capture()[cam])
                assert detected is not None and np.linalg.norm(detected - pixel) < 0.3, (cam, pixel, detected)
                np.testing.assert_allclose(head.locate_target()[cam], pixel, atol=1e-9)
    finally:
        head.close()


def test_margin_holds_the_strongest_documented_lens():
    """Under every corner of the documented range (principal point 3 sigma off), each output
    pixel, corners included, samples inside the pinhole render, bilinear neighbours and all."""
    assert len(STRONGEST_DISTORTIONS) == 16
    offsets = ((75.0, 75.0), (-75.0, -75.0))
    for width, height in ((320, 216), (84, 84)):  # the margin scales with the image (tested at 640 x 432 above)
        for distortion in STRONGEST_DISTORTIONS:
            pair = {
                cam: CameraIntrinsics.from_sensor(
                    width, height, principal_offset_px=(dx * width / 3088, dy * height / 2076), distortion=distortion
                )
                for cam, (dx, dy) in zip(CAMERAS, offsets)
            }
            lens = LensMaps(pair)
            mx, my = lens.margin
            assert 0 < mx <= 0.05 * width + 3 and 0 <= my <= 0.05 * height + 3, (distortion, lens.margin)
            for cam in CAMERAS:
                p = lens.sample_positions(cam)
                assert p[..., 0].min() >= 0 and p[..., 0].max() <= width + 2 * mx - 2, (distortion, cam)
                assert p[..., 1].min() >= 0 and p[..., 1].max() <= height + 2 * my - 2, (distortion, cam)
                corners = p[[0, 0, -1, -1], [0, -1, 0, -1]]
                assert np.all(corners >= 1) and np.all(corners <= [width + 2 * mx - 2, height + 2 * my - 2])


def test_the_margin_render_is_the_same_camera_over_a_wider_field():
    head = quiet_head(1, image_size=(96, 64))
    try:
        head.scene.show_board(True, distance_m=0.9)
        plain = BinocularRenderer(head.model, 96, 64, CAMERAS).render(head.data, depth=True)
        wide = BinocularRenderer(head.model, 96, 64, CAMERAS, margin=(6, 4)).render(head.data, depth=True)
    finally:
        head.close()
    for cam in CAMERAS:
        rgb, depth = wide[cam]
        assert rgb.shape == (72, 108, 3)
        diff = np.abs(rgb[4:68, 6:102].astype(int) - plain[cam][0].astype(int))
        assert diff.mean() < 0.5, cam
        np.testing.assert_allclose(depth[4:68, 6:102], plain[cam][1], rtol=2e-3)


def test_zero_distortion_renders_as_before():
    head = quiet_head(without_lens(BuildParams.from_seed(1)), image_size=(96, 64))
    try:
        assert head._lens((96, 64)).identity and head._renderer((96, 64)).margin == (0, 0)
        head.scene.show_board(True, distance_m=0.9)
        raw = head._renderer((96, 64)).render(head.data)
        assert all(np.array_equal(head.capture()[cam], raw[cam][0]) for cam in CAMERAS)
    finally:
        head.close()


def _rollout_digest(obs_mode: str, build, steps: int = 4) -> str:
    """sha256 (16 hex) of a seeded Dijit/Fixation-v3 rollout's observations and rewards."""
    env = gym.make("Dijit/Fixation-v3", obs_mode=obs_mode, build=build)
    digest = hashlib.sha256()
    try:
        obs, _ = env.reset(seed=11)
        env.action_space.seed(5)
        for _ in range(steps):
            for key in sorted(obs):
                digest.update(key.encode())
                digest.update(np.ascontiguousarray(obs[key]).tobytes())
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            digest.update(np.float64(reward).tobytes())
            if terminated or truncated:
                obs, _ = env.reset()
    finally:
        env.close()
    return digest.hexdigest()[:16]


# Made by running this same rollout (copied into a script) on a checkout of d17bf1c, the commit
# before lens distortion existed, with that checkout first on PYTHONPATH (same venv). The nominal
# build is the same unit in every twin version; seeded builds draw their lenses since version 1
# (their episodes are held by tests/test_env_digests.py).
# The second: the same code on a CPU without AVX-512 (X86_V3: tests/test_env_digests.py, RECORDED).
PRISTINE_NOMINAL_FEATURES = ("ed1dcc547feb0a9d", "06eb857bbe3de0c0")


def test_the_nominal_build_without_distortion_rolls_out_as_before_lenses_existed():
    got = _rollout_digest("features", "nominal")
    assert got in PRISTINE_NOMINAL_FEATURES, f"{got}: numpy's CPU features here: {numpy_cpu_features()}"


def test_the_naive_controller_undoes_the_lens(lens_intrinsics):
    from baselines.naive import naive_angles

    k = lens_intrinsics.centred()
    pinhole = dataclasses.replace(k, distortion=NO_DISTORTION)
    direction = np.array([0.25, -0.15, 1.0])
    assert naive_angles(k, k.project(direction), 3.0, -2.0) == pytest.approx(
        naive_angles(pinhole, pinhole.project(direction), 3.0, -2.0), abs=1e-9
    )
