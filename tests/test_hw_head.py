"""HardwareHead over the virtual Teensy (SimHead servos and IMUs, a real pty): the Head contract."""

import os
import time

import numpy as np
import pytest

from dijit_gym.head import MOTOR_HI, MOTOR_INDEX, N_MOTORS, HeadNotConnectedError, HeadState, OpticalSettings
from hw_bridge import open_cameras, open_hardware_head
from hw_bridge import protocol as p
from hw_bridge.cameras import OpenCVCameras
from hw_bridge.errors import CameraSdkMissingError, DeviceNackError, UnsafeCommandError
from hw_bridge.head import HardwareConfig
from hw_bridge.testing import emulated_hardware_head

SIZE = (320, 216)


def motors(**values) -> np.ndarray:
    v = np.zeros(N_MOTORS, dtype=np.int64)
    for name, x in values.items():
        v[MOTOR_INDEX[name]] = x
    return v


@pytest.fixture(scope="module")
def rig():
    with emulated_hardware_head("nominal", image_size=SIZE) as (head, teensy):
        yield head, teensy


def test_identity_and_state_types(rig):
    head, teensy = rig
    assert head.image_size == SIZE
    assert head.build_id == teensy.head.build_id  # the unit a calibration belongs to
    a, b = head.tick(), head.tick()
    assert isinstance(b, HeadState) and b.tick > a.tick
    assert b.motor_command.shape == b.motor_applied.shape == (N_MOTORS,)
    assert b.motor_command.dtype == np.int64 and b.imu_euler_deg.shape == (2, 3)
    assert 0.5 / 60 < b.time_s - a.time_s < 3 / 60
    assert head.state is b


def test_command_is_returned_as_sent_and_the_right_eye_lags_in_the_servos(rig):
    head, teensy = rig
    head.home()
    cmd = motors(left_pan=8, left_tilt=-4, right_pan=8, right_tilt=-4)
    assert np.array_equal(head.send_motor_command(cmd), cmd)
    first = head.tick()
    assert np.array_equal(first.motor_command, cmd)
    assert first.motor_applied[MOTOR_INDEX["left_pan"]] == 8
    assert first.motor_applied[MOTOR_INDEX["right_pan"]] == 0  # the sim's 33 ms, not the host's
    later = [head.tick() for _ in range(3)][-1]
    assert np.array_equal(later.motor_applied, cmd)


def test_move_settles_on_the_target(rig):
    head, teensy = rig
    cmd = motors(left_pan=-12, right_pan=-10, neck_pan=10)
    state = head.move(cmd)
    assert np.array_equal(state.motor_command, cmd) and np.array_equal(state.motor_applied, cmd)
    assert np.array_equal(teensy.head.state.motor_command, cmd)  # what the servo model holds
    head.home()


def test_a_large_step_is_slewed_at_the_cap_on_host_and_device(rig):
    head, teensy = rig
    head.home()
    sent = head.send_motor_command(motors(neck_pan=100))
    assert sent[MOTOR_INDEX["neck_pan"]] == 19
    seen = [int(head.tick().motor_command[MOTOR_INDEX["neck_pan"]]) for _ in range(7)]
    assert seen == [19, 38, 57, 76, 95, 100, 100]
    head.home()


def test_nan_is_refused_and_nothing_is_sent(rig):
    head, teensy = rig
    before, state = head.transport.stats.frames_tx, head.tick()
    bad = motors(left_pan=5).astype(float)
    bad[3] = np.nan
    with pytest.raises(UnsafeCommandError, match="right_pan"):
        head.send_motor_command(bad)
    assert head.transport.stats.frames_tx == before
    assert np.array_equal(head.tick().motor_command, state.motor_command)


def test_out_of_range_is_clamped_and_the_clamp_returned(rig):
    head, teensy = rig
    head.home()
    sent = head.send_motor_command(motors(left_tilt=30, right_roll=99))
    assert sent[MOTOR_INDEX["right_roll"]] == MOTOR_HI[MOTOR_INDEX["right_roll"]]
    assert not head.tick().motor_command[MOTOR_INDEX["right_roll"]] > MOTOR_HI[MOTOR_INDEX["right_roll"]]
    head.home()
    assert teensy.audit.unsafe == 0


def test_images_optics_scene_and_target_come_from_the_emulated_head(rig):
    head, teensy = rig
    images = head.capture()
    assert set(images) == {"left", "right"}
    assert all(img.shape == (SIZE[1], SIZE[0], 3) and img.dtype == np.uint8 for img in images.values())
    optics = OpticalSettings(focus_m=1.2, exposure_ms=4.0, gain_db=3.0, white_balance=(1.1, 1.0, 0.9))
    head.set_optics("left", optics)
    assert head.optics("left") == optics == teensy.head.optics("left")
    assert head.simulation() is None  # a hardware head is no simulation; its emulator offers one
    scene = head.emulator_simulation()
    scene.place_target(scene.eye_midpoint + np.array([0.9, 0.0, 0.0]))
    found = head.locate_target()
    assert all(found[cam] is not None for cam in ("left", "right"))
    assert scene.head.build_id == head.build_id


def test_estop_refuses_targets_until_enable(rig):
    head, teensy = rig
    head.emergency_stop()
    head.send_motor_command(motors(left_pan=3))
    with pytest.raises(DeviceNackError, match="ESTOPPED"):
        head.tick()
    deadline = time.monotonic() + 0.5  # the NACK can overtake the next STATE
    while p.StateFlag.ESTOP not in head.flags and time.monotonic() < deadline:
        time.sleep(0.005)
    assert p.StateFlag.ESTOP in head.flags and p.StateFlag.ENABLED not in head.flags
    head.enable()
    head.send_motor_command(motors(left_pan=3))
    state = head.tick()
    assert state.motor_command[MOTOR_INDEX["left_pan"]] == 3 and p.StateFlag.ESTOP not in head.flags
    head.home()


def test_watchdog_holds_then_relaxes_when_the_host_goes_silent():
    config = HardwareConfig(watchdog_hold_ms=250, watchdog_relax_ms=600, keepalive=False)
    with emulated_hardware_head("nominal", image_size=SIZE, config=config) as (head, teensy):
        head.move(motors(left_pan=6))  # every tick feeds the watchdog
        commands = teensy.audit.commands
        time.sleep(0.4)  # the control loop stops ticking
        assert p.StateFlag.WATCHDOG_HOLD in head.flags and p.StateFlag.ENABLED in head.flags
        time.sleep(0.4)
        flags = head.flags
        assert p.StateFlag.WATCHDOG_RELAXED in flags and p.StateFlag.ENABLED not in flags
        assert teensy.backend.relaxed and teensy.audit.commands == commands  # held, then let go
        logs = [m.message for m in head.transport.device_log]
        assert any("holding position" in m for m in logs) and any("servos relaxed" in m for m in logs)
        head.enable()  # the host is back: drive again
        state = head.move(motors(left_pan=-6))
        assert state.motor_applied[MOTOR_INDEX["left_pan"]] == -6 and p.StateFlag.ENABLED in head.flags


def test_close_relaxes_the_servos_and_the_head_refuses_further_use():
    with emulated_hardware_head("nominal", image_size=SIZE) as (head, teensy):
        head.move(motors(left_pan=4))
        head.close()
        time.sleep(0.05)
        assert not teensy.core.enabled and teensy.backend.relaxed
        head.close()  # twice is fine
        with pytest.raises(HeadNotConnectedError):
            head.tick()
        with pytest.raises(HeadNotConnectedError):
            head.send_motor_command(motors())


def test_simulated_cameras_need_an_emulator_in_this_process(tmp_path):
    with pytest.raises(ValueError, match="virtual Teensy"):
        open_hardware_head(str(tmp_path / "ttyACM9"), cameras="simulated")
    with pytest.raises(ValueError, match="cameras must be one of"):
        open_hardware_head(str(tmp_path / "ttyACM9"), cameras="webcam")


def test_image_size_must_match_the_emulated_head():
    with emulated_hardware_head("nominal", image_size=SIZE) as (head, teensy):
        with pytest.raises(ValueError, match="same image_size"):
            open_cameras("simulated", teensy.port, (640, 432))


def test_missing_ids_sdk_names_the_extra():
    try:
        import ids_peak  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("ids_peak is installed here")
    with pytest.raises(CameraSdkMissingError, match=r"dijit-gym\[ids\]"):
        open_cameras("ids", "/dev/null")


def test_opencv_cameras_read_real_captures(tmp_path):
    import cv2

    paths = []
    for name, colour in (("left", (0, 0, 200)), ("right", (200, 0, 0))):
        path = str(tmp_path / f"{name}.avi")
        writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
        for _ in range(5):
            writer.write(np.full((120, 160, 3), colour, np.uint8))
        writer.release()
        paths.append(path)
    cams = OpenCVCameras(paths[0], paths[1], image_size=(80, 60))
    try:
        images = cams.capture()
        assert images["left"].shape == (60, 80, 3)
        assert images["left"][..., 0].mean() > 150 and images["right"][..., 2].mean() > 150  # BGR -> RGB
        cams.set_optics("left", OpticalSettings(white_balance=(0.5, 1.0, 1.0)))
        assert cams.capture()["left"][..., 0].mean() < 120  # white balance applied to the pixels
    finally:
        cams.close()


@pytest.mark.hardware
def test_real_head_answers_and_relaxes_on_close():
    """On the real DIJIT: DIJIT_PORT=/dev/ttyACM0 pytest -m hardware (servos move 3 deg)."""
    port = os.environ.get("DIJIT_PORT", "/dev/ttyACM0")
    with open_hardware_head(port, cameras=os.environ.get("DIJIT_CAMERAS", "opencv")) as head:
        assert head.build_id
        state = head.move(motors(left_pan=3, right_pan=3))
        assert state.motor_applied[MOTOR_INDEX["left_pan"]] == 3
        head.home()
