"""`dijit emulator`: a virtual Teensy on a pseudo-terminal, backed by a simulated head.

It prints the port to give the host: `DijitEnv(backend="hardware", port=...)` or the CLI's
`--backend hardware --port PATH` in another process, with `cameras="twin"` (the host renders its
own twin of the build the device reports, at the motor values the device reports) or real
cameras; `cameras="simulated"` needs the emulator in the same process.
It serves until interrupted or `--seconds` have passed. A port link left by an emulator that was
killed (SIGKILL) is replaced; a live one is not (exit code 2). Also runs alone:
`python -m hw_bridge.cli emulator`.
"""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser("emulator", help="serve a virtual DIJIT Teensy on a pty and print its port")
    p.add_argument("--build", default="0", help="'nominal' or a build seed (default: 0)")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the simulated head (default: 0)")
    p.add_argument(
        "--size",
        type=int,
        nargs=2,
        default=(640, 432),
        metavar=("W", "H"),
        help="image size of the simulated head (default: 640 432)",
    )
    p.add_argument("--link-dir", default=None, help="folder for the port link (default: new temp folder)")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long (default: until Ctrl-C)")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="run the device loop under SCHED_FIFO (needs CAP_SYS_NICE), as on a dedicated device",
    )
    p.add_argument("--stats-out", default=None, help="write the loop's tick times and counters here (JSON)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os
    import signal
    import time

    from dijit_gym.sim.build import parse_build
    from hw_bridge.emulator import VirtualTeensy

    if args.seconds is not None and not args.seconds > 0:
        raise ValueError(f"--seconds must be positive, got {args.seconds}")
    sys.setswitchinterval(0.0005)  # this process is the device: wake its loop promptly
    signal.signal(signal.SIGTERM, _interrupt)  # terminate like Ctrl-C: remove the port on the way out
    if args.link_dir is not None and not os.path.isdir(args.link_dir):
        raise ValueError(f"--link-dir {args.link_dir} is not a folder")
    try:
        teensy = VirtualTeensy.for_build(
            parse_build(args.build),
            tuple(args.size),
            args.seed,
            link_dir=args.link_dir,
            realtime=args.realtime,
            record=args.stats_out is not None,
        )
    except FileExistsError as exc:  # PortInUseError: a live emulator's port, or not a link
        raise ValueError(str(exc)) from exc
    try:
        print(teensy.port, flush=True)
        print(
            f"virtual Teensy for build {teensy.build_id} on {teensy.port} -> {teensy.pty_path}",
            file=sys.stderr,
            flush=True,
        )
        deadline = None if args.seconds is None else time.monotonic() + args.seconds
        try:
            while deadline is None or time.monotonic() < deadline:
                time.sleep(0.1 if deadline is None else max(0.0, min(0.1, deadline - time.monotonic())))
        except KeyboardInterrupt:
            pass
        stats = teensy.stats
        print(
            f"served {stats.ticks} ticks, {stats.frames_rx} frames in, {stats.frames_tx} out, "
            f"{stats.overruns} overruns",
            file=sys.stderr,
        )
        if args.stats_out:
            import dataclasses
            import json
            from pathlib import Path

            Path(args.stats_out).write_text(
                json.dumps({"stats": dataclasses.asdict(stats), "tick_times_s": list(teensy.tick_times)})
            )
    finally:
        teensy.stop()
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = argparse.ArgumentParser(prog="python -m hw_bridge.cli")
    register(parser.add_subparsers(dest="command", required=True, metavar="COMMAND"))
    args = parser.parse_args(argv)
    from dijit_gym.cli import run_command

    return run_command("emulator", args)


if __name__ == "__main__":
    sys.exit(main())
