"""The compiled tick loop and its numpy reference give the same simulation, bit for bit."""

import shutil

import numpy as np
import pytest

from dijit_gym.head import MOTOR_HI, MOTOR_HOME, MOTOR_LO
from dijit_gym.sim import SimHead
from dijit_gym.sim.sim_head import RIGHT_EYE_MOTORS
from dijit_gym.sim.tick_loop import CTickLoop, ServoBank, c_kernel_available

needs_kernel = pytest.mark.skipif(not c_kernel_available(), reason="the C tick loop was not built")


def _trajectory(implementation: str) -> np.ndarray:
    """Saccades, single frames and settles on a realistic build; every state it passes through:
    commands still on their way while ticking frame by frame, several in flight at once, and
    tick budgets that end before the right eye's command arrives or before the servos stop."""
    head = SimHead(2, seed=5, tick_loop=implementation)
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
