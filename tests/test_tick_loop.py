"""The compiled tick loop and its numpy reference give the same simulation, bit for bit; where the
kernel cannot run, heads fall back to the reference with one warning."""

import dataclasses
import re
import shutil
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

import dijit_gym
from dijit_gym.head import MOTOR_HI, MOTOR_HOME, MOTOR_LO
from dijit_gym.sim import BuildParams, SimHead, tick_loop
from dijit_gym.sim.build import per_motor
from dijit_gym.sim.sim_head import RIGHT_EYE_MOTORS
from dijit_gym.sim.tick_loop import CTickLoop, PythonTickLoop, ServoBank, c_kernel_available

needs_kernel = pytest.mark.skipif(not c_kernel_available(), reason="the C tick loop was not built")


def _trajectory(implementation: str, build=2) -> np.ndarray:
    """Saccades, single frames and settles on a realistic build; every state it passes through:
    commands still on their way while ticking frame by frame, several in flight at once, and
    tick budgets that end before the right eye's command arrives or before the servos stop."""
    head = SimHead(build, seed=5, tick_loop=implementation)
    rng = np.random.default_rng(1)
    rows = []
    for i in range(48):
        if i % 4 == 3:  # only the right eye moves: nothing but its late command stirs the servos
            values = head.state.motor_command.copy()
            values[RIGHT_EYE_MOTORS[:2]] += rng.integers(-3, 4, 2)
            head.send_motor_command(np.clip(values, MOTOR_LO, MOTOR_HI))
        else:
            for _ in range(1 + i % 3 // 2):
                head.send_motor_command(np.clip(MOTOR_HOME + rng.integers(-15, 16, 9), MOTOR_LO, MOTOR_HI))
            for _ in range(i % 4):
                head.tick()
        budget = (1, 2, 4)[i % 3] if i % 5 == 0 else 30 + i
        state = head.settle(max_ticks=budget, still_ticks=1 + (i // 4) % 2)
        truth = head.ground_truth()
        rows.append(
            np.concatenate(
                [head.data.qpos, head.data.qvel, head.data.ctrl, [state.tick], state.imu_euler_deg.ravel()]
                + [truth["servo_output_deg"]]
            )
        )
    head.close()
    return np.array(rows)


@needs_kernel
def test_c_and_python_tick_loops_give_identical_trajectories():
    c, python = _trajectory("c"), _trajectory("python")
    assert c.shape == python.shape
    np.testing.assert_array_equal(c, python)
    assert np.ptp(c[:, -9:], axis=0).max() > 10  # the servos really moved


@needs_kernel
def test_c_and_python_tick_loops_agree_with_every_load_effect_on():
    """Preload and overtravel move the play's edges the loop clips into (also for the right eye's
    command on its way); overshoot, track error and breakaway act on the pulse's potentiometer error."""
    effects = {
        "preload": per_motor(tilt=0.7),
        "overtravel": per_motor(pan=0.05, tilt=0.05),
        "overshoot": per_motor(pan=-0.03, tilt=-0.03),
        "track_sd_deg": per_motor(pan=0.5, tilt=0.25),
        "breakaway_deg": per_motor(pan=1.2, tilt=1.2),
    }
    build = dataclasses.replace(BuildParams.from_seed(2), name="effects", **effects)
    c, python = _trajectory("c", build), _trajectory("python", build)
    np.testing.assert_array_equal(c, python)
    assert not np.array_equal(c, _trajectory("python"))  # the effects changed the trajectory


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler: the numpy loop is the fallback")
def test_the_install_built_the_kernel_and_heads_use_it_by_default():
    assert c_kernel_available(), "pip install -e . should have compiled dijit_gym/sim/_tick_loop.c"
    head = SimHead("nominal", tick_loop="auto")
    assert isinstance(head._loop, CTickLoop)
    head.close()


def test_unknown_tick_loop_is_rejected_naming_the_choices():
    with pytest.raises(ValueError, match="'auto', 'c', 'python'"):
        SimHead("nominal", tick_loop="fortran")


def test_settle_rejects_a_zero_tick_budget(nominal_head):
    with pytest.raises(ValueError, match=">= 1"):
        nominal_head.settle(max_ticks=0)


def test_servo_bank_needs_contiguous_float64_arrays(nominal_head):
    bank = nominal_head._bank
    with pytest.raises(ValueError, match="half_band"):
        ServoBank(**{**bank.__dict__, "half_band": bank.half_band.astype(np.float32)})


@needs_kernel
def test_settle_stops_early_once_still_and_runs_to_the_budget_otherwise():
    head = SimHead("nominal", imu_noise=False, tick_loop="c")
    assert isinstance(head._loop, CTickLoop)
    loop = head._loop
    assert loop.run(50, True, 2, np.radians(6.0)) == 2  # at rest: still at once
    head._bank.next_pulse[:], head._bank.next_pot_error[:] = head._bank.pulse, head._bank.pot_error
    assert loop.run(50, True, 2, np.radians(6.0), switch_at=5) == 7  # a command on its way: not before
    head.send_motor_command(MOTOR_HOME + np.array([20, 0, 0, 20, 0, 0, 0, 0, 0]))
    head._apply_due_commands()
    assert loop.run(3, True, 2, np.radians(6.0)) == 3  # moving fast: runs its whole budget
    head.close()


def _short_run(head) -> np.ndarray:
    """A few saccades and frames; every joint, rotor and IMU value they pass through."""
    rng = np.random.default_rng(3)
    rows = []
    for i in range(6):
        head.send_motor_command(np.clip(MOTOR_HOME + rng.integers(-15, 16, 9), MOTOR_LO, MOTOR_HI))
        state = head.tick() if i % 2 else head.settle(max_ticks=40)
        rows.append(np.concatenate([head.data.qpos, head.data.qvel, state.imu_euler_deg.ravel()]))
    return np.array(rows)


@pytest.fixture
def fallback_warning_unsent(monkeypatch):
    """The fallback warns once per process: let this test see its warning."""
    monkeypatch.setattr(tick_loop, "_FALLBACK_WARNED", False, raising=False)
    monkeypatch.delenv("DIJIT_TICK_LOOP", raising=False)


def _expect_one_fallback_warning(match: str):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        head = SimHead(2, seed=5)  # tick_loop="auto"
        second = SimHead("nominal")
    second.close()
    fallbacks = [w for w in caught if "numpy reference tick loop" in str(w.message)]
    assert len(fallbacks) == 1, [str(w.message) for w in caught]
    message = str(fallbacks[0].message)
    assert "DIJIT_TICK_LOOP=python" in message and re.search(match, message), message
    assert isinstance(head._loop, PythonTickLoop)
    return head


def test_without_mjmodel_address_auto_falls_back_to_the_reference_with_one_warning(
    monkeypatch, fallback_warning_unsent
):
    reference = SimHead(2, seed=5, tick_loop="python")
    expected = _short_run(reference)
    reference.close()
    monkeypatch.delattr(mujoco.MjModel, "_address")
    head = _expect_one_fallback_warning("MjModel lack the private `_address`")
    np.testing.assert_array_equal(_short_run(head), expected)  # the head runs, with the reference's result
    head.close()
    assert not c_kernel_available()
    with pytest.raises(RuntimeError, match="tick_loop='c' cannot run: .*_address"):
        SimHead("nominal", tick_loop="c")


def test_an_untested_mujoco_version_falls_back_naming_the_tested_range(monkeypatch, fallback_warning_unsent):
    monkeypatch.setattr(mujoco, "__version__", "5.0.0")
    tested = re.escape(tick_loop.TESTED_MUJOCO_SPEC)
    head = _expect_one_fallback_warning(r"MuJoCo 5\.0\.0 is outside the range .*" + tested)
    head.close()


def test_a_kernel_that_cannot_be_loaded_falls_back(monkeypatch, fallback_warning_unsent):
    monkeypatch.setattr(tick_loop, "_KERNEL", None)
    monkeypatch.setattr(tick_loop, "_KERNEL_MODULE", "dijit_gym.sim._no_such_kernel")
    head = _expect_one_fallback_warning("was not built")
    head.close()


def test_python_on_request_gives_no_warning(monkeypatch, fallback_warning_unsent):
    monkeypatch.delattr(mujoco.MjModel, "_address")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        SimHead("nominal", tick_loop="python").close()


def test_pyproject_pins_the_mujoco_range_the_kernel_is_tested_with():
    tomllib = pytest.importorskip("tomllib")
    with open(Path(dijit_gym.__file__).parents[1] / "pyproject.toml", "rb") as f:
        dependencies = tomllib.load(f)["project"]["dependencies"]
    assert f"mujoco{tick_loop.TESTED_MUJOCO_SPEC}" in dependencies
    lo, hi = tick_loop.TESTED_MUJOCO
    assert lo <= tick_loop._version_tuple(mujoco.__version__) < hi  # the range holds the installed MuJoCo
