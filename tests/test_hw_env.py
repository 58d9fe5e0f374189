"""DijitEnv(backend="hardware") over the virtual Teensy: the same episode as backend="mujoco", and the
homography calibration and evaluation end to end through the serial stack."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import warnings  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from dijit_gym.envs.dijit_env import DijitEnv  # noqa: E402
from dijit_gym.sim import SimHead  # noqa: E402
from hw_bridge import HardwareHead, VirtualTeensy  # noqa: E402

SIZE = (320, 216)
QUIET = {"imu_noise": False, "sensor_noise": False, "detection_noise_px": 0.0}


def fixation_episodes(env, seed=5, episodes=5):
    """Seeded resets and a fixed, seeded action sequence (independent of the observations)."""
    rng = np.random.default_rng(1)
    steps = []
    env.reset(seed=seed)
    for _ in range(episodes):
        for _ in range(2):
            _, reward, terminated, _, info = env.step(rng.uniform(-0.4, 0.4, 4).astype(np.float32))
            steps.append(info)
            if terminated:
                break
        env.reset()
    return steps


def test_the_same_seeded_episode_through_hardware_and_mujoco():
    sim_env = DijitEnv(build="nominal", image_size=SIZE, head_kwargs=QUIET)
    expected = fixation_episodes(sim_env)
    sim_env.close()
    with VirtualTeensy(SimHead("nominal", image_size=SIZE, **QUIET)) as teensy:
        env = DijitEnv(backend="hardware", port=teensy.port, image_size=SIZE)
        assert isinstance(env.head, HardwareHead) and env.head.emulator_simulation() is not None
        got = fixation_episodes(env)
        env.close()
        assert teensy.audit.unsafe == 0 and teensy.audit.commands > 0
    assert len(got) == len(expected)
    for a, b in zip(expected, got, strict=True):
        assert np.array_equal(a["motor_values"], b["motor_values"])
        for cam in ("left", "right"):
            # The only difference: the real-time head settles by its IMUs, a tick or two apart from
            # the simulation's own settle, so the servos stop a few thousandths of a degree apart.
            assert abs(a[f"{cam}_error_deg"] - b[f"{cam}_error_deg"]) < 0.05
            assert abs(a[f"{cam}_amplitude_deg"] - b[f"{cam}_amplitude_deg"]) < 0.05


def test_calibration_and_evaluation_run_over_the_serial_stack():
    from baselines.homography.calibration import CalibrationConfig, calibrate
    from baselines.homography.policy import HomographySaccadePolicy
    from dijit_gym.evaluation.protocol import ProtocolConfig, run_trials

    with VirtualTeensy(SimHead(1, image_size=SIZE)) as teensy:  # a realistic build, noise on
        env = DijitEnv(backend="hardware", port=teensy.port, image_size=SIZE)
        head = env.unwrapped.head
        config = CalibrationConfig(step_deg=10, pan_range=(-20, 20), tilt_range=(-10, 10))
        calibration = calibrate(head, config, progress=False)
        calibration.check_matches(head.build_id, SIZE)  # the emulated unit is the simulated build
        policy = HomographySaccadePolicy(calibration, env.action_mapping)
        protocol = ProtocolConfig(
            n_home=3,
            n_previous=2,
            repeat_positions=0,
            repeats=0,
            bins_deg=((0.0, 6.0), (6.0, 12.0)),
            bin_shares=(0.5, 0.5),
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # coarse grid: a target may fall outside
            records = run_trials(env, policy, protocol)
        link = head.transport.stats
        env.close()
        assert teensy.audit.unsafe == 0
    assert len(records) == 5
    errors = [r[cam]["corrective_deg"] for r in records for cam in ("left", "right")]
    assert np.all(np.isfinite(errors)) and np.median(errors) < 2.5  # the paper: about 1 deg
    assert link.rx_faults == 0 and link.frames_tx > 50


@pytest.mark.parametrize("cameras", ["opencv", "ids"])
def test_hardware_backend_with_real_cameras_fails_cleanly_without_them(cameras, tmp_path):
    with pytest.raises((ValueError, ImportError, RuntimeError)):
        DijitEnv(
            backend="hardware",
            port=str(tmp_path / "ttyACM0"),
            hardware_kwargs={
                "cameras": cameras,
                "camera_kwargs": {"left": str(tmp_path / "none.avi")} if cameras == "opencv" else {},
            },
        )


def _target_in_both(head, teensy, offset):
    """The target placed at `offset` from the eyes in the host's twin and in the device's own head,
    then located in each: (twin view, device view)."""
    scene = head.emulator_simulation()
    scene.place_target(scene.eye_midpoint + offset)
    with teensy.lock:
        teensy.head.scene.place_target(teensy.head.scene.eye_midpoint + offset)
        device_view = teensy.head.locate_target()
    return head.locate_target(), device_view


def test_twin_cameras_follow_the_motors_the_device_reports():
    """Twin cameras (the host's own copy of the build the device reports) see the target where the
    emulated head's own cameras see it, after a move made over the link."""
    from hw_bridge import open_hardware_head

    target = np.array([0.9, 0.06, 0.04])
    with (
        VirtualTeensy(SimHead(3, image_size=SIZE, **QUIET)) as teensy,
        open_hardware_head(teensy.port, cameras="twin", image_size=SIZE, camera_kwargs=QUIET) as head,
    ):
        assert head.simulation() is None and head.emulator_simulation().head is not teensy.head  # the host's twin
        for values in ([8, -4, 0, 8, -4, 0, 0, 0, 0], [-6, 5, 0, -6, 5, 0, 0, 0, 0]):
            head.move(values)
            twin_view, device_view = _target_in_both(head, teensy, target)
            assert np.array_equal(head.emulator_simulation().head.state.motor_command, values)
            for cam in ("left", "right"):
                # a 14 deg move shifts the target by about 50 px; the twin differs by its own servo scatter only
                assert np.linalg.norm(twin_view[cam] - device_view[cam]) < 2.0, cam


def test_twin_cameras_refuse_a_device_that_is_no_simulated_build():
    from hw_bridge import CameraError, open_hardware_head

    with VirtualTeensy(SimHead(3, image_size=SIZE), build_id="dijit-01") as teensy:
        with pytest.raises(CameraError, match="no simulated build"):
            open_hardware_head(teensy.port, cameras="twin", image_size=SIZE)
        assert not teensy.core.enabled  # refused after the handshake: the servos are relaxed again


def test_twin_cameras_replay_the_moves_made_between_captures():
    """The host's twin replays every device tick's applied values, not only the latest: a move the
    cameras never saw still leaves its mark (the servos' overshoot and play depend on where they came
    from), as it does on the emulated head."""
    from hw_bridge import open_hardware_head

    target = np.array([0.9, 0.03, 0.02])
    with (
        VirtualTeensy(SimHead(3, image_size=SIZE, **QUIET)) as teensy,
        open_hardware_head(teensy.port, cameras="twin", image_size=SIZE, camera_kwargs=QUIET) as head,
    ):
        head.locate_target()  # the twin is posed once here: what follows is replayed
        for values in ([24, -10, 0, 24, -10, 0, 0, 0, 0], [2, -2, 0, 2, -2, 0, 0, 0, 0]):
            head.move(values)  # no capture in between: only the device's states tell the twin
        twin_view, device_view = _target_in_both(head, teensy, target)
        for cam in ("left", "right"):
            assert np.linalg.norm(twin_view[cam] - device_view[cam]) < 0.5, cam


def test_twin_cameras_resync_when_the_head_kept_too_few_ticks(monkeypatch):
    """Past what the head keeps (here 5 samples), the twin settles at the latest values instead."""
    import time

    import hw_bridge.head
    from hw_bridge import open_hardware_head

    monkeypatch.setattr(hw_bridge.head, "SAMPLE_HISTORY", 5)
    with (
        VirtualTeensy(SimHead(3, image_size=SIZE, **QUIET)) as teensy,
        open_hardware_head(teensy.port, cameras="twin", image_size=SIZE, camera_kwargs=QUIET) as head,
    ):
        head.locate_target()
        assert head.cameras.resyncs == 1  # the first look
        head.send_motor_command([6, 0, 0, 6, 0, 0, 0, 0, 0])
        time.sleep(0.5)  # 30 device ticks
        head.locate_target()
        assert head.cameras.resyncs == 2
        assert np.array_equal(head.emulator_simulation().head.state.motor_command, [6, 0, 0, 6, 0, 0, 0, 0, 0])


def test_twin_cameras_take_no_right_eye_delay_of_their_own():
    from hw_bridge.cameras import TwinCameras

    with pytest.raises(ValueError, match="already carry the right eye's delay"):
        TwinCameras(SIZE, right_eye_delay_s=0.05)
