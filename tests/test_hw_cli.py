"""`dijit emulator`: a virtual Teensy in its own process, reached over its pty; `dijit calibrate`
and `dijit evaluate --backend hardware --cameras twin` against it, as the README shows."""

import json
import os
import time

import pytest

from conftest import run_dijit as _dijit
from conftest import start_emulator
from hw_bridge import protocol as p
from hw_bridge.cli import register
from hw_bridge.transport import SerialTransport, TransportConfig


def test_emulator_command_serves_a_port_another_process_can_talk_to(tmp_path):
    proc = start_emulator(tmp_path)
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
            deadline = time.monotonic() + 5.0
            while len(states) < 3 and time.monotonic() < deadline:  # it streams states unasked
                time.sleep(0.02)
            assert len(states) >= 3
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


@pytest.fixture
def emulator(tmp_path):
    """`dijit emulator --build 3` in its own process, on a real pty; yields its port."""
    proc = start_emulator(tmp_path, seconds=240, build="3", size=(320, 216))
    try:
        port = proc.stdout.readline().strip()
        assert port == str(tmp_path / "ttyDIJIT0"), proc.stderr.read()
        yield port
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_calibrate_over_the_link_of_a_separate_emulator_process(emulator, tmp_path):
    """The README's hardware example, with a small sweep: the calibration file belongs to the
    build the device reports, and each view's homography was fitted from the twin's images."""
    from baselines.homography.calibration_file import load_calibration

    out = tmp_path / "cal.json"
    args = ["calibrate", "--backend", "hardware", "--port", emulator, "--cameras", "twin"]
    args += ["--image-size", "320x216", "--pan-range", "0", "5", "--tilt-range", "0", "5", "--out", str(out)]
    result = _dijit(*args, "--no-progress")
    assert result.returncode == 0, result.stderr
    cal = load_calibration(out, image_size=(320, 216))
    assert cal.build_id.startswith("seed3-") and not cal.skipped
    for camera in cal.cameras.values():
        assert camera.valid.all() and camera.n_corners.min() >= 6


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--backend", "hardware", "--port", "{tmp}/none"], "no serial port"),
        (["--backend", "hardware", "--port", "{tmp}"], "needs --cameras"),
        (["--backend", "hardware", "--port", "{tmp}", "--cameras", "twin", "--build-seed", "2"], "reports its build"),
        (["--cameras", "twin"], "are for --backend hardware"),
    ],
)
def test_hardware_options_are_checked_before_connecting(tmp_path, capsys, args, needle):
    from dijit_gym.cli import main

    args = [a.format(tmp=tmp_path) for a in args]
    assert main(["calibrate", *args, "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.slow
def test_calibrate_then_evaluate_over_a_separate_emulator(emulator, tmp_path):
    """A wider sweep, then the homography controller scored over the same link (about 30 s)."""
    cal = tmp_path / "cal.json"
    common = ["--backend", "hardware", "--port", emulator, "--cameras", "twin", "--image-size", "320x216"]
    result = _dijit("calibrate", *common, "--step-deg", "10", "--out", str(cal), "--no-progress")
    assert result.returncode == 0, result.stderr
    out = tmp_path / "eval"
    args = ["evaluate", *common, "--calibration", str(cal), "--trials", "6", "4", "--repeatability", "0", "0"]
    result = _dijit(*args, "--out", str(out), "--no-progress")
    assert result.returncode == 0, result.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["backend"] == "hardware" and report["build_id"].startswith("seed3-")
    assert report["build_seed"] is None and report["trials"] == 10
    assert report["eyes"]["left"]["corrective"]["mean_deg"] < 3.0
