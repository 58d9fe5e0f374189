"""Line-noise campaign (JSON): stray bytes between frames, 50 bursts a second, each direction.

    python benchmarks/bench_line_noise.py [--seconds 4] [--rate 50] [--code PATH] [--out FILE]

A `HardwareHead` drives a virtual Teensy (SimHead, build "nominal") over a real pty with a new
command every tick, while a thread injects bursts of 3-40 random non-zero bytes (no delimiter:
noise on the line, not a frame) into one direction of the link:
- host -> device: written into the host's serial port between its frames; the figure is the
  number of `tick()` calls that ended in LinkTimeoutError (no state reflecting the command
  within the head's 0.5 s state timeout), and the commands resent;
- device -> host: written into the device's side of the pty between its frames; the figure is
  the time `tick()` takes (a state reflecting the command), median and 90th percentile.
A run without noise, in the same process, gives the floor. `--code PATH` imports hw_bridge and
dijit_gym from another checkout (e.g. the code before a change) to compare like with like.
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from machine_info import emit, machine_info  # noqa: E402  (benchmarks/machine_info.py)

ROOT = Path(__file__).resolve().parents[1]


def noise_bursts(rng: random.Random):
    while True:
        yield bytes(rng.randint(1, 255) for _ in range(rng.randint(3, 40)))


def run_direction(direction: str | None, seconds: float, rate_hz: float, seed: int = 0) -> dict:
    """Drive the head for `seconds` with noise into `direction` ("rx": host -> device, "tx":
    device -> host, None: no noise)."""
    import numpy as np

    from dijit_gym.head import MOTOR_INDEX, N_MOTORS
    from dijit_gym.sim import SimHead
    from hw_bridge.cameras import NoCameras
    from hw_bridge.emulator import VirtualTeensy
    from hw_bridge.errors import LinkTimeoutError
    from hw_bridge.head import HardwareHead

    sim = SimHead("nominal")
    stop = threading.Event()
    injected = [0]

    def inject(head, teensy):
        bursts = noise_bursts(random.Random(seed))
        period = 1.0 / rate_hz
        next_t = time.perf_counter()
        while not stop.is_set():
            next_t += period
            stop.wait(max(0.0, next_t - time.perf_counter()))
            burst = next(bursts)
            if direction == "rx":
                head.transport.write_raw(burst)
            else:
                with teensy._fd_lock:  # between the device's writes, as noise on its line would be
                    if teensy._master is not None:
                        os.write(teensy._master, burst)
            injected[0] += 1

    ticks, timeouts, latencies = 0, 0, []
    with VirtualTeensy(sim) as teensy, HardwareHead(teensy.port, NoCameras(sim.image_size)) as head:
        for _ in range(10):
            head.tick()
        resends0 = head.resends
        thread = None
        if direction is not None:
            thread = threading.Thread(target=inject, args=(head, teensy), daemon=True)
            thread.start()
        k = 0
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            k += 1
            v = np.zeros(N_MOTORS, dtype=np.int64)
            v[MOTOR_INDEX["left_pan"]] = v[MOTOR_INDEX["right_pan"]] = round(10 * np.sin(k / 10))
            t0 = time.perf_counter()
            try:
                head.send_motor_command(v)
                head.tick()
                latencies.append((time.perf_counter() - t0) * 1e3)
                ticks += 1
            except LinkTimeoutError:
                timeouts += 1
        stop.set()
        if thread is not None:
            thread.join()
        s = head.transport.stats
        sample = head.latest_sample
        result = {
            "noise_bursts_injected": injected[0],
            "ticks_completed": ticks,
            "link_timeouts": timeouts,
            "commands_resent": head.resends - resends0,
            "tick_latency_ms": {
                "p50": round(float(np.percentile(latencies, 50)), 2) if latencies else None,
                "p90": round(float(np.percentile(latencies, 90)), 2) if latencies else None,
            },
            "host_rx_bad_frames": s.crc_errors + s.framing_errors + s.protocol_errors,
            "device_rx_errors": sample.state.rx_errors if sample else None,
            "unsafe_commands_reaching_servo_model": teensy.audit.unsafe,
        }
    sim.close()
    return result


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="time per direction (default 4)")
    parser.add_argument("--rate", type=float, default=50.0, help="noise bursts per second (default 50)")
    parser.add_argument("--code", default=str(ROOT), help="checkout to import the bridge from (default: this one)")
    parser.add_argument("--out", default=None, help="also write the JSON here")
    args = parser.parse_args(argv)
    if not (args.seconds > 0 and args.rate > 0):
        parser.error("--seconds and --rate must be positive")
    code = Path(args.code).resolve()
    if not (code / "hw_bridge" / "__init__.py").is_file():
        parser.error(f"--code {args.code}: no hw_bridge package there")
    sys.path.insert(0, str(code))
    result = {
        "code": str(code),
        "machine": machine_info(),
        "seconds_per_direction": args.seconds,
        "bursts_per_second": args.rate,
        "no_noise": run_direction(None, args.seconds, args.rate),
        "host_to_device": run_direction("rx", args.seconds, args.rate),
        "device_to_host": run_direction("tx", args.seconds, args.rate),
    }
    emit(result, args.out)
    return result


if __name__ == "__main__":
    main()
