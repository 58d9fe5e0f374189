"""`dijit` command line. Each subcommand lives beside the code it drives and registers itself as a
`dijit_gym.commands` entry point (pyproject.toml): `NAME = "module:register"`.

`register(subparsers)` adds the parser NAME and sets `func` to a callable taking the parsed args
and returning an exit code. `run_command` is the one boundary
where expected errors (bad input, unwritable or unreadable paths, a failed calibration, a lost
link) become one line on stderr and exit code 2; `DIJIT_TRACEBACK=1` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import os
import sys

from dijit_gym import registry

# What a command may raise for bad input or a failed device/file: the project's errors derive from
# these (OutputPathError, CalibrationFileError, AgentFileError, ProtocolError: ValueError;
# CalibrationError, CameraError, HeadNotConnectedError, DeviceNackError: RuntimeError;
# LinkTimeoutError: OSError; CameraSdkMissingError: ImportError). JSON and Unicode decoding
# errors are ValueErrors too.
EXPECTED_ERRORS = (ValueError, OSError, RuntimeError, ImportError)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dijit", description="DIJIT robotic head: simulate, calibrate, evaluate, train."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    commands = registry.registered(registry.COMMANDS)
    if not commands:
        print(f"dijit: error: {registry.missing_error(registry.COMMANDS, 'command')}", file=sys.stderr)
        raise SystemExit(2)
    # Each command module imports its heavy dependencies inside its `func`, so `dijit --help` stays quick.
    for ep in commands.values():
        registry.load(ep, "command")(sub)
    return parser


def error_line(exc: BaseException) -> str:
    """One line for an expected error; an OSError names its path."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
        if exc.filename2 is not None:
            text = f"{exc.filename} -> {exc.filename2}: {exc.strerror}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def run_command(prog: str, args: argparse.Namespace) -> int:
    """Run a parsed subcommand; expected errors are one line and exit code 2, Ctrl-C is 130."""
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except EXPECTED_ERRORS as exc:
        if os.environ.get("DIJIT_TRACEBACK"):
            raise
        print(f"{prog}: error: {error_line(exc)}", file=sys.stderr)
        return 2


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = build_parser().parse_args(argv)
    return run_command(f"dijit {args.command}", args)


if __name__ == "__main__":
    sys.exit(main())
