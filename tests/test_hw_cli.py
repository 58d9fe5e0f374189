"""`dijit emulator`: a virtual Teensy in its own process, reached over its pty."""

import os
import subprocess
import sys
import time

from hw_bridge import protocol as p
from hw_bridge.cli import register
from hw_bridge.transport import SerialTransport, TransportConfig


def test_emulator_command_serves_a_port_another_process_can_talk_to(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hw_bridge.cli",
            "emulator",
            "--build",
            "nominal",
            "--seconds",
            "20",
            "--link-dir",
            str(tmp_path),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        port = proc.stdout.readline().strip()
        assert port == str(tmp_path / "ttyDIJIT0") and os.path.islink(port)
        link = SerialTransport(port, TransportConfig(heartbeat_s=0))
        states = []
        link.on_frame = lambda frame, t: states.append(frame) if isinstance(frame.message, p.State) else None
        link.open(timeout_s=5)
        try:
            info = link.request(p.GetInfo(), timeout_s=1.0).message
            assert info.build_id.startswith("nominal") and info.n_motors == 9
            time.sleep(0.3)
            assert 10 <= len(states) <= 25  # 60 Hz
        finally:
            link.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert not os.path.lexists(port)  # the port goes away with the emulator


def test_register_adds_the_subcommand():
    import argparse

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["emulator", "--build", "3", "--seconds", "1"])
    assert args.command == "emulator" and args.build == "3" and callable(args.func)


def start_emulator(link_dir, seconds: float = 20) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "hw_bridge.cli", "emulator", "--build", "nominal"]
        + ["--seconds", str(seconds), "--link-dir", str(link_dir)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, MUJOCO_GL="egl"),
    )


def test_an_emulator_killed_with_sigkill_leaves_a_stale_link_the_next_one_replaces(tmp_path):
    """Issue 9, defect 9: the next start replaces the dead emulator's link, and serves."""
    import signal

    first = start_emulator(tmp_path)
    port = first.stdout.readline().strip()
    assert os.path.islink(port)
    first.send_signal(signal.SIGKILL)
    first.wait(timeout=10)
    assert os.path.islink(port) and not os.path.exists(port)  # left behind, pointing at a dead pty
    second = start_emulator(tmp_path)
    try:
        assert second.stdout.readline().strip() == port and os.path.exists(port)
        link = SerialTransport(port, TransportConfig(heartbeat_s=0))
        link.open(timeout_s=5)
        try:
            assert link.request(p.GetInfo(), timeout_s=1.0).message.n_motors == 9
        finally:
            link.close()
        # and a third emulator on the same folder does not take the live port from the second
        third = start_emulator(tmp_path)
        out, err = third.communicate(timeout=60)
        assert third.returncode == 2 and out == "" and "Traceback" not in err
        assert "exists and is a link to the live" in err and os.path.exists(port)
    finally:
        second.terminate()
        second.wait(timeout=10)
