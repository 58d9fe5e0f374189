"""Motor-command safety: limits, step cap, NaN, logging, what is returned."""

import logging
import math

import numpy as np
import pytest

from dijit_gym.head import MOTOR_HI, MOTOR_INDEX, MOTOR_LO, N_MOTORS
from hw_bridge.errors import UnsafeCommandError
from hw_bridge.safety import MotorSafety, SafetyLimits, default_max_step

HOME = np.zeros(N_MOTORS, dtype=np.int64)


def test_default_step_cap_is_three_ticks_of_servo_speed():
    caps = dict(
        zip(
            ["left_pan", "neck_pan", "neck_left"],
            [default_max_step()[MOTOR_INDEX[n]] for n in ("left_pan", "neck_pan", "neck_left")],
            strict=True,
        )
    )
    assert caps == {"left_pan": 30, "neck_pan": 19, "neck_left": 15}  # MG90S 600, 20 kg 375, HS-422 286 deg/s


def test_the_step_cap_comes_from_the_simulators_servo_table(monkeypatch):
    """One servo table: a speed changed in dijit_gym/sim/servo.py changes the hardware's cap."""
    import dataclasses

    from dijit_gym.sim import servo

    mg90s = servo.SERVOS["MG90S"]
    monkeypatch.setitem(servo.SERVOS, "MG90S", dataclasses.replace(mg90s, no_load_speed_dps=1200.0))
    default_max_step.cache_clear()
    try:
        assert default_max_step()[MOTOR_INDEX["left_pan"]] == 60  # three ticks of 1200 deg/s at 60 Hz
        assert default_max_step()[MOTOR_INDEX["neck_pan"]] == 19  # the other servos keep theirs
    finally:
        default_max_step.cache_clear()


def test_values_inside_limits_and_cap_pass_unchanged():
    safety = MotorSafety()
    cmd = np.array([10, -5, 2, 10, -5, 2, 15, -10, 10])
    d = safety.check(cmd, HOME)
    assert np.array_equal(d.sent, cmd) and np.array_equal(d.target, cmd)
    assert not d.clamped and d.reached and safety.clamp_count == safety.step_count == 0


def test_out_of_range_is_clamped_and_logged(caplog):
    safety = MotorSafety(SafetyLimits(max_step=(255,) * N_MOTORS))
    cmd = HOME.copy()
    cmd[MOTOR_INDEX["left_pan"]] = 500
    cmd[MOTOR_INDEX["neck_right"]] = -500
    with caplog.at_level(logging.WARNING, logger="hw_bridge.safety"):
        d = safety.check(cmd, HOME)
    assert d.target[MOTOR_INDEX["left_pan"]] == MOTOR_HI[MOTOR_INDEX["left_pan"]]
    assert d.target[MOTOR_INDEX["neck_right"]] == MOTOR_LO[MOTOR_INDEX["neck_right"]]
    assert np.array_equal(d.sent, d.target)
    assert [(e.motor, e.reason) for e in d.events] == [("left_pan", "limit"), ("neck_right", "limit")]
    assert safety.clamp_count == 2
    assert f"clamped left_pan 500 -> {MOTOR_HI[MOTOR_INDEX['left_pan']]}" in caplog.text
    assert "clamped neck_right -500 -> -60" in caplog.text


def test_step_cap_limits_the_change_per_tick_and_reports_the_target():
    safety = MotorSafety()
    cmd = HOME.copy()
    cmd[MOTOR_INDEX["neck_pan"]] = 100
    d = safety.check(cmd, HOME)
    assert d.sent[MOTOR_INDEX["neck_pan"]] == 19 and d.target[MOTOR_INDEX["neck_pan"]] == 100
    assert not d.reached and d.events[0].reason == "step"
    prev, ticks = d.sent, 1
    while not np.array_equal(prev, d.target):  # slewing the rest, one capped step a tick
        prev = safety.check(d.target, prev).sent
        ticks += 1
    assert ticks == math.ceil(100 / 19)


def test_narrower_limits_are_enforced():
    lo = tuple(int(v) for v in MOTOR_LO)
    hi = list(int(v) for v in MOTOR_HI)
    hi[MOTOR_INDEX["neck_pan"]] = 30
    safety = MotorSafety(SafetyLimits(lo=lo, hi=tuple(hi)))
    d = safety.check(np.full(N_MOTORS, 0) + np.eye(N_MOTORS, dtype=np.int64)[MOTOR_INDEX["neck_pan"]] * 40, HOME)
    assert d.target[MOTOR_INDEX["neck_pan"]] == 30


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_refused_with_the_motor_named(bad):
    safety = MotorSafety()
    cmd = HOME.astype(float)
    cmd[MOTOR_INDEX["right_tilt"]] = bad
    with pytest.raises(UnsafeCommandError, match="right_tilt"):
        safety.check(cmd, HOME)
    assert safety.rejected_count == 1


@pytest.mark.parametrize("bad", [[1, 2, 3], [[0] * 9], "nine", [0.5] + [0] * 8, [None] * 9])
def test_malformed_commands_are_refused(bad):
    with pytest.raises(UnsafeCommandError):
        MotorSafety().check(bad, HOME)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"lo": (-100,) + (0,) * 8}, "within the model"),
        ({"max_step": (0,) * 9}, "1..255"),
        ({"hi": (1, 2)}, "needs 9 values"),
    ],
)
def test_limits_cannot_be_widened_or_malformed(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SafetyLimits(**kwargs)


# ---- huge values, wrong types (issue 9, defect 2) ---------------------------------------------
BEYOND_THE_WIRE = [1e300, -1e300, 2**63, -(2**63), 2**64 + 5, 10**400, 32768, -32768, 1e5]


@pytest.mark.parametrize("huge", BEYOND_THE_WIRE, ids=lambda v: repr(v)[:12])
def test_values_beyond_the_wire_are_refused_never_wrapped_or_clamped(huge):
    """1e300 once became -66 (float64 -> int64 wrapped before clipping): refused, nothing sent."""
    safety = MotorSafety()
    with pytest.raises(UnsafeCommandError, match="left_pan.*beyond the wire"):
        safety.clamp([huge] + [0] * 8)
    assert safety.rejected_count == 1


@pytest.mark.parametrize("dtype", [np.uint64, np.int64, np.float64])
def test_huge_numpy_values_are_refused(dtype):
    cmd = np.zeros(N_MOTORS, dtype=dtype)
    cmd[MOTOR_INDEX["neck_pan"]] = np.iinfo(np.int64).max if dtype is not np.uint64 else 2**63
    with pytest.raises(UnsafeCommandError, match="neck_pan.*beyond the wire"):
        MotorSafety().clamp(cmd)


@pytest.mark.parametrize("value, side", [(32767, 1), (300, 1), (-32767, -1), (-300, -1)])
def test_the_largest_values_the_wire_takes_clamp_to_the_limit_on_their_own_side(value, side):
    target, events = MotorSafety().clamp([value] + [0] * 8)
    assert target[0] == (MOTOR_HI[0] if side > 0 else MOTOR_LO[0]) and events[0].requested == value


@pytest.mark.parametrize(
    "bad, match",
    [
        (["5"] + [0] * 8, "got text"),
        ([b"5"] + [0] * 8, "got bytes"),
        ([5 + 0j] + [0] * 8, "got complex"),
        ([True] + [0] * 8, "left_pan is True"),
        ([0] * 8 + [np.bool_(False)], "neck_right is"),
        (np.ones(N_MOTORS, dtype=bool), "got bool"),
        ("555555555", "real numbers"),
        ([0] * 4 + [None] + [0] * 4, "right_tilt is None"),
    ],
    ids=repr,
)
def test_non_numeric_values_are_refused_naming_what_is_allowed(bad, match):
    with pytest.raises(UnsafeCommandError, match=match) as info:
        MotorSafety().check(bad, HOME)
    assert "real numbers (int or float" in str(info.value)


def test_numpy_and_python_real_numbers_are_accepted():
    for cmd in ([np.float32(3)] + [0] * 8, np.full(N_MOTORS, 3, dtype=np.int16), [3.0] + [0] * 8, [np.int8(3)] * 9):
        assert MotorSafety().clamp(cmd)[0][0] == 3


def test_the_device_clamps_the_wire_extremes_to_the_limit_on_their_own_side():
    """The device side has no float path: int16 from the wire, clamped in integers."""
    from hw_bridge import device
    from hw_bridge import protocol as p

    class Servos:
        def drive(self, output):
            pass

        relax = step = drive

        def applied(self):
            return (0,) * N_MOTORS

        def read_imu(self):
            return None

        def i2c_errors(self):
            return 0

    core = device.DeviceCore(Servos(), "t")
    core.receive_bytes(p.encode_frame(p.SetTargets((32767,) * 4 + (-32768,) * 5), 1), 0)
    assert core.target == list(device.HARD_HI[:4]) + list(device.HARD_LO[4:])


def test_a_huge_command_does_not_move_the_emulated_servo():
    """Over the pty to the virtual Teensy: the servo stays where the last good command put it."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from dijit_gym.sim import SimHead
    from hw_bridge.cameras import NoCameras
    from hw_bridge.emulator import VirtualTeensy
    from hw_bridge.head import HardwareHead

    sim = SimHead("nominal")
    try:
        with VirtualTeensy(sim) as teensy, HardwareHead(teensy.port, NoCameras(sim.image_size)) as head:
            head.send_motor_command([20] + [0] * 8)
            assert head.tick().motor_applied[0] == 20
            for huge in (1e300, 2**63, "5"):
                with pytest.raises(UnsafeCommandError):
                    head.send_motor_command([huge] + [0] * 8)
                for _ in range(3):
                    assert head.tick().motor_applied[0] == 20
            assert teensy.audit.unsafe == 0 and teensy.audit.last[0] == 20
    finally:
        sim.close()
