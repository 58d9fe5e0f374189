"""`dijit train`: train a PPO fixation agent (features or pixels) and, optionally, score it.

Registered as a `dijit_gym.commands` entry point (pyproject.toml). Trains in the simulator only (hardware backends are
refused by `AgentConfig`); the torch device and the run folder are checked before anything is made.
"""

from __future__ import annotations

import argparse
import json
import os


def _value(text: str):
    """A --set value: JSON when it parses (numbers, lists, true/false, null), else the string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _assignment(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--set takes KEY=VALUE (e.g. ppo.learning_rate=3e-4), got {text!r}")
    return key.strip(), _value(value)


def _build(text: str):
    if text == "nominal":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a build is an integer seed or 'nominal', got {text!r}") from None


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train",
        help="train a PPO agent (stable-baselines3) on fixation or pursuit",
        description="Train PPO on Dijit/Fixation-v1 (--task pursuit: Dijit/Pursuit-v1) and save model.zip, "
        "vecnormalize.pkl and config.json in --out. Defaults: the preset of --agent and --task "
        "(agents/presets.py, docs/agents.md).",
    )
    p.add_argument("--agent", choices=("features", "pixels"), default=None, help="default: features")
    p.add_argument(
        "--task",
        choices=("fixation", "pursuit"),
        default=None,
        help="the task to train on (default fixation; pursuit: Dijit/Pursuit-v1, features agent)",
    )
    builds = p.add_mutually_exclusive_group()
    builds.add_argument(
        "--builds",
        choices=("single", "distribution"),
        default="single",
        help="one build (seed 0) or the distribution of builds 1-16, one per env (default: single)",
    )
    builds.add_argument("--build-seeds", type=_build, nargs="+", metavar="N", help="explicit builds, cycled over envs")
    p.add_argument("--config", default=None, metavar="JSON", help="start from this config.json instead of the preset")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the preset's)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the preset's)")
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default=None, help="in-process (default) or subprocesses")
    p.add_argument("--seed", type=int, default=None, help="training seed (default 0)")
    p.add_argument("--torch-threads", type=int, default=None, help="torch CPU threads (default 1)")
    p.add_argument("--device", default=None, help="torch device: cpu, cuda, auto (default: the preset's)")
    p.add_argument(
        "--set",
        type=_assignment,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field, e.g. ppo.learning_rate=3e-4 or env_kwargs={...}",
    )
    p.add_argument("--out", default=None, metavar="DIR", help="run folder (default runs/AGENT_BUILDS)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an earlier run in --out (it stays intact until the new run is complete)",
    )
    p.add_argument(
        "--compare-builds",
        type=_build,
        nargs="*",
        default=None,
        metavar="N",
        help="after training, score the agent, homography and naive on these builds "
        "(the paper's 175 trials) into DIR/compare",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    p.set_defaults(func=run)


def config_from_args(args):
    from agents.config import read_config_file
    from agents.presets import preset
    from agents.train import config_with

    task = args.task or "fixation"
    if args.config:
        config = read_config_file(args.config)[0]
    else:
        config = preset(args.agent or "features", builds=args.builds, task=task)
    if args.config and args.agent is not None and config.agent != args.agent:
        raise ValueError(f"--config is a {config.agent} agent's, --agent says {args.agent}")
    if args.config and args.task is not None and config.task != args.task:
        raise ValueError(f"--config is a {config.task} agent's, --task says {args.task}")
    changes = {
        "total_timesteps": args.timesteps,
        "n_envs": args.n_envs,
        "vec_env": args.vec_env,
        "seed": args.seed,
        "torch_threads": args.torch_threads,
        "device": args.device,
        "build_seeds": tuple(args.build_seeds) if args.build_seeds else None,
    }
    changes = {k: v for k, v in changes.items() if v is not None}
    for key, value in args.set:
        if key.count(".") > 1 or ("." in key and not key.startswith("ppo.")):
            raise ValueError(f"--set {key}: use a top-level field or ppo.FIELD")
        changes[key] = value
    try:
        return config_with(config, **changes)
    except TypeError as exc:
        raise ValueError(f"bad --set: {exc}") from None


def run(args) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from agents.train import check_run_folder, check_torch_device, train
    from dijit_gym.atomic import staging_folder

    config = config_from_args(args)
    label = "single" if len(config.build_seeds) == 1 else "distribution"
    name = f"{config.agent}_{label}" if config.task == "fixation" else f"{config.task}_{config.agent}_{label}"
    out = args.out or os.path.join("runs", name)
    if args.compare_builds and config.task != "fixation":
        raise ValueError(
            f"--compare-builds runs the fixation protocol; score a {config.task} agent with "
            f"`dijit evaluate --task {config.task} --policy ppo:{out}`"
        )
    check_torch_device(config.device)
    check_run_folder(out, args.overwrite)
    partial = staging_folder(out)
    print(
        f"training a {config.agent} agent ({config.task}) for {config.total_timesteps} steps on builds "
        f"{list(config.build_seeds)} into {partial}, renamed to {out} when done "
        f"(tensorboard --logdir {partial}/tb)"
    )
    summary = train(
        config,
        out,
        overwrite=args.overwrite,
        progress_bar=not args.no_progress,
        tensorboard=not args.no_tensorboard,
    )
    print(json.dumps({k: v for k, v in summary.items() if k != "builds"}, indent=2))
    if args.compare_builds:
        from agents.compare import compare, markdown

        rows = compare([out], args.compare_builds, os.path.join(out, "compare"), progress=not args.no_progress)
        print(markdown(rows))
    return 0


def main(argv=None) -> int:
    """`python -m agents.cli train ...`: the same command without the `dijit` entry point."""
    from dijit_gym.cli import run_command

    parser = argparse.ArgumentParser(prog="python -m agents.cli")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return run_command("train", args)


if __name__ == "__main__":
    raise SystemExit(main())
