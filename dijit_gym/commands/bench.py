"""`dijit bench`: environment throughput beside its floors, as JSON; exit 1 when a target is missed."""

from __future__ import annotations

import argparse
import sys


def _seconds(text) -> float:
    """--seconds as a float in the benchmark's range; ValueError (one line, exit 2) otherwise."""
    from dijit_gym.benchmark import check_seconds

    try:
        value = float(text)
    except ValueError:
        value = text
    try:
        return check_seconds(value)
    except ValueError as exc:
        raise ValueError(f"--seconds: {exc}") from None


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="environment throughput beside its floors (JSON)")
    p.add_argument("--seconds", default="3", help="time per measurement (default: 3)")
    p.add_argument("--out", default=None, help="also write the JSON here")
    p.add_argument("--no-fail", action="store_true", help="exit 0 even when a target is missed (default: exit 1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json

    from dijit_gym.atomic import atomic_write_text, check_output_file
    from dijit_gym.benchmark import missed_targets, run_env_benchmark

    seconds = _seconds(args.seconds)
    if args.out:
        check_output_file(args.out, "--out")
    result = run_env_benchmark(seconds=seconds)
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        atomic_write_text(args.out, text + "\n")
    missed = missed_targets(result)
    if missed:
        print(f'dijit bench: target missed: {", ".join(missed)} (see "pass" and "targets")', file=sys.stderr)
        return 0 if args.no_fail else 1
    return 0
