"""Hardware bridge benchmark (JSON): the 60 Hz loop over the pseudo-terminal, beside a bare pty echo.

    python benchmarks/bench_hw_bridge.py [--seconds 10] [--faults] [--out bench_hw.json]

- loop jitter: |period - 1/60 s| of the virtual Teensy's ticks (device side) and of the STATE
  frames as the host receives them, p50 / p99 / max in ms (target: p99 <= 2 ms);
- command -> state round trip: SET_TARGETS written -> first STATE that reflects it arrives.
  The host commands right after a state arrives, so most of it is the wait for the device's
  next tick (a period, as on the real Teensy); the one-way transport times (host -> device,
  device -> host) are given apart;
- a bare pty echo round trip of a frame-sized write, measured in the same run;
- encode / decode cost per frame, Python codec and the firmware's C++ core (g++ -O2 on this host);
- with the emulator in this process at normal priority (as in the tests), in this process with
  its loop under SCHED_FIFO, and in its own process (`python -m hw_bridge.cli emulator
  --realtime`), closest to the real device, which is apart from the host and has its own clock.
  On a loaded machine the normal-priority loop's p99 is the OS scheduler's, not the code's;
  the bare pty echo, measured in the same run, shows that floor;
- --faults adds the fault campaign's figures (hw_bridge/fault_campaign.py) and checks each
  scenario's recovery time against RECOVER_TARGET_S (0.5 s);
- line noise between frames has its own script: benchmarks/bench_line_noise.py.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import tty
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from machine_info import emit, machine_info  # noqa: E402  (benchmarks/machine_info.py)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dijit_gym.head import MOTOR_INDEX, N_MOTORS, TICK_HZ  # noqa: E402
from hw_bridge import protocol as p  # noqa: E402
from hw_bridge.cameras import NoCameras  # noqa: E402
from hw_bridge.head import HardwareHead  # noqa: E402

PERIOD_MS = 1e3 / TICK_HZ
RECOVER_TARGET_S = 0.5  # every fault scenario: a state reflecting the latest command again within this


def stats_ms(values_ms) -> dict:
    a = np.asarray(values_ms, dtype=np.float64)
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "p50": round(float(np.percentile(a, 50)), 4),
        "p99": round(float(np.percentile(a, 99)), 4),
        "max": round(float(a.max()), 4),
        "mean": round(float(a.mean()), 4),
    }


def jitter_ms(times_s) -> dict:
    periods = np.diff(np.asarray(times_s, dtype=np.float64)) * 1e3
    return stats_ms(np.abs(periods - PERIOD_MS))


def drive(head: HardwareHead, seconds: float) -> dict:
    """A command every tick for `seconds`; host-side timings."""
    arrivals, rtts, seqs, ticks = [], [], [], []
    k = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        k += 1
        v = np.zeros(N_MOTORS, dtype=np.int64)
        v[MOTOR_INDEX["left_pan"]] = v[MOTOR_INDEX["right_pan"]] = round(10 * np.sin(k / 10))
        t_send = time.perf_counter()
        head.send_motor_command(v)
        seqs.append((head._cmd_seq, t_send))
        head.tick()
        rtts.append((head.sample.t_rx - t_send) * 1e3)
        arrivals.append(head.sample.t_rx)
        ticks.append((head.sample.state.tick, head.sample.t_rx))
    return {"arrivals": arrivals, "rtts": rtts, "seqs": seqs, "ticks": ticks}


def in_process(seconds: float, realtime: bool = False) -> dict:
    from dijit_gym.sim import SimHead
    from hw_bridge.emulator import VirtualTeensy

    sim = SimHead("nominal")
    with VirtualTeensy(sim, record=True, realtime=realtime) as teensy:
        with HardwareHead(teensy.port, NoCameras((640, 432))) as head:
            run = drive(head, seconds)
            # every STATE the host got (not only the ones tick() returned)
            states = head.transport.stats.frames_rx
        up = [(teensy.cmd_rx_times[s] - t) * 1e3 for s, t in run["seqs"] if s in teensy.cmd_rx_times]
        down = [
            (t_rx - teensy.state_tx_times[tick]) * 1e3 for tick, t_rx in run["ticks"] if tick in teensy.state_tx_times
        ]
        device_ticks = list(teensy.tick_times)[-int(seconds * TICK_HZ) :]
        overruns = teensy.stats.overruns
    sim.close()
    return {
        "device_loop_jitter_ms": jitter_ms(device_ticks),
        "host_state_period_jitter_ms": jitter_ms(run["arrivals"]),
        "command_to_state_rtt_ms": stats_ms(run["rtts"]),
        "host_to_device_one_way_ms": stats_ms(up),
        "device_to_host_one_way_ms": stats_ms(down),
        "device_overruns": overruns,
        "frames_received": states,
    }


def separate_process(seconds: float) -> dict:
    """The emulator in its own process with a SCHED_FIFO device loop: a dedicated device."""
    link_dir = tempfile.mkdtemp(prefix="dijit-bench-")
    stats_path = Path(link_dir) / "stats.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hw_bridge.cli",
            "emulator",
            "--build",
            "nominal",
            "--link-dir",
            link_dir,
            "--seconds",
            str(seconds + 2),
            "--realtime",
            "--stats-out",
            str(stats_path),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        port = proc.stdout.readline().strip()
        with HardwareHead(port, NoCameras((640, 432))) as head:
            run = drive(head, seconds)
        proc.wait(timeout=seconds + 20)
        device = json.loads(stats_path.read_text())
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10)
        shutil.rmtree(link_dir, ignore_errors=True)
    return {
        "device_loop_jitter_ms": jitter_ms(device["tick_times_s"][-int(seconds * TICK_HZ) :]),
        "host_state_period_jitter_ms": jitter_ms(run["arrivals"]),
        "command_to_state_rtt_ms": stats_ms(run["rtts"]),
        "device_overruns": device["stats"]["overruns"],
    }


def pty_echo(n: int = 600, size: int = 30) -> dict:
    """Round trip of a frame-sized write through a bare pty and pyserial, echoed by a thread."""
    import serial

    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def echo():
        while not stop.is_set():
            ready, _, _ = select.select([master], [], [], 0.05)
            if ready:
                os.write(master, os.read(master, 4096))

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    ser = serial.Serial(os.ttyname(slave), timeout=1.0)
    payload = bytes(range(1, size)) + b"\x00"
    rtts = []
    for _ in range(n):
        t0 = time.perf_counter()
        ser.write(payload)
        got = b""
        while len(got) < size:
            got += ser.read(size - len(got))
        rtts.append((time.perf_counter() - t0) * 1e3)
        time.sleep(0.001)
    stop.set()
    th.join()
    ser.close()
    os.close(master)
    os.close(slave)
    return {"round_trip_ms": stats_ms(rtts), "bytes": size}


def codec_costs(n: int = 20000) -> dict:
    import timeit

    state = p.State(1, 2, (3,) * 9, (4,) * 9, 1, 5, 6, 7, 8)
    imu = p.Imu(1, (0.5,) * 6, (3, 3), 9)
    targets = p.SetTargets((1, 2, 3, 4, 5, 6, 7, 8, 9))
    out = {}
    for name, msg in (("state", state), ("imu", imu), ("set_targets", targets)):
        frame = p.encode_frame(msg, 1)
        enc = timeit.timeit(lambda msg=msg: p.encode_frame(msg, 1), number=n) / n * 1e6
        dec = timeit.timeit(lambda frame=frame: p.decode_frame(frame), number=n) / n * 1e6
        out[name] = {"frame_bytes": len(frame), "encode_us": round(enc, 2), "decode_us": round(dec, 2)}
    out["cpp_core_state"] = cpp_codec_cost()
    return out


def cpp_codec_cost() -> dict:
    if shutil.which("g++") is None:
        return {"skipped": "no g++"}
    fw = ROOT / "hw_bridge" / "firmware"
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "harness"
        subprocess.run(
            [
                "g++",
                "-std=c++11",
                "-O2",
                "-o",
                str(exe),
                str(fw / "test" / "harness.cpp"),
                str(fw / "dijit_teensy" / "dijit_protocol.cpp"),
                str(fw / "dijit_teensy" / "dijit_device.cpp"),
            ],
            check=True,
        )
        out = json.loads(
            subprocess.run([str(exe), "bench", "200000"], capture_output=True, text=True, check=True).stdout
        )
    out.pop("check", None)
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="time per loop measurement (default 10)")
    parser.add_argument("--faults", action="store_true", help="also run the fault campaign")
    parser.add_argument("--out", default=None, help="also write the JSON here")
    args = parser.parse_args(argv)
    result = {
        "machine": machine_info(),
        "target_p99_jitter_ms": 2.0,
        "bare_pty_echo": pty_echo(),
        "emulator_in_process": in_process(args.seconds),
        "emulator_in_process_realtime": in_process(args.seconds, realtime=True),
        "emulator_separate_process_realtime": separate_process(args.seconds),
        "codec": codec_costs(),
    }
    for mode in ("emulator_in_process", "emulator_in_process_realtime", "emulator_separate_process_realtime"):
        m = result[mode]
        m["device_loop_meets_target"] = m["device_loop_jitter_ms"]["p99"] <= 2.0
    if args.faults:
        from dijit_gym.sim import SimHead
        from hw_bridge.fault_campaign import run_fault_campaign

        campaign = run_fault_campaign(lambda: SimHead(1), count=10)
        # link faults: the next good frame (2-4 ticks); a stall: from its end; unplug: from the replug
        campaign["recover_target_s"] = RECOVER_TARGET_S
        campaign["scenarios_slower_than_target"] = [
            s["name"] for s in campaign["scenarios"] if s["recover_s"] >= RECOVER_TARGET_S
        ]
        campaign["recovery_meets_target"] = not campaign["scenarios_slower_than_target"]
        result["fault_campaign"] = campaign
    emit(result, args.out)
    return result


if __name__ == "__main__":
    main()
