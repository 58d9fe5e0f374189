"""Fault tests over the pseudo-terminal: every injected fault is detected, no unsafe value reaches
the simulated servos, and the head recovers (how fast: benchmarks/bench_hw_bridge.py --faults)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from dijit_gym.sim import SimHead  # noqa: E402
from hw_bridge.fault_campaign import SCENARIOS, run_fault_campaign  # noqa: E402


@pytest.fixture(scope="module")
def campaign():
    return run_fault_campaign(lambda: SimHead(1), count=3)  # a realistic build, every noise on


def test_every_scenario_ran(campaign):
    """And so the head recovered from each: the campaign raises when a scenario does not end
    with a tick that reflects the latest command. How fast: bench_hw_bridge.py --faults."""
    assert [s["name"] for s in campaign["scenarios"]] == list(SCENARIOS)
    assert campaign["faults_injected"] == 3 * len(SCENARIOS)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_each_fault_is_detected(campaign, name):
    (s,) = [s for s in campaign["scenarios"] if s["name"] == name]
    assert s["detected"] >= s["injected"] > 0, s


def test_no_unsafe_command_reached_the_servo_model(campaign):
    assert campaign["unsafe_commands_reaching_servo_model"] == 0
    assert campaign["servo_commands_audited"] > 50


# ---- the port link of the virtual Teensy --------------------------------------------------------
@pytest.fixture(scope="module")
def sim():
    head = SimHead("nominal")
    yield head
    head.close()


def test_a_stale_port_link_is_replaced(sim, tmp_path):
    from hw_bridge.emulator import VirtualTeensy

    (tmp_path / "ttyDIJIT0").symlink_to("/dev/pts/999999")  # a pty that is gone
    with VirtualTeensy(sim, link_dir=str(tmp_path)) as teensy:
        assert os.path.realpath(teensy.port) == teensy.pty_path and os.path.exists(teensy.port)


def test_a_live_port_or_a_file_is_never_replaced(sim, tmp_path):
    from hw_bridge.emulator import PortInUseError, VirtualTeensy

    with VirtualTeensy(sim, link_dir=str(tmp_path)) as live:
        second = VirtualTeensy(sim, link_dir=str(tmp_path))
        with pytest.raises(PortInUseError, match="link to the live"):
            second.start()
        second.stop()  # cleaning up after the refusal leaves the live link alone
        assert os.path.realpath(live.port) == live.pty_path  # still the first one's
    other = tmp_path / "other"
    other.mkdir()
    (other / "ttyDIJIT0").write_text("keep me")
    with pytest.raises(PortInUseError, match="not a link"):
        VirtualTeensy(sim, link_dir=str(other)).start()
    assert (other / "ttyDIJIT0").read_text() == "keep me"
