"""`dijit train`: train a PPO fixation agent (features or pixels) and, optionally, score it.

Registered as a `dijit_gym.commands` entry point (pyproject.toml). Trains in the simulator only (hardware backends are
refused by `AgentConfig`); the torch device and the run folder are checked before anything is made. `--engine rllib`
trains with Ray RLlib (agents/rllib_train.py) on this machine or, with --address, on a Ray cluster; its options are
checked before Ray starts.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from agents.config import RLLIB_CONNECTORS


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
    from dijit_gym.sim.build import parse_build

    try:
        return parse_build(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).replace("--build must be", "a build is")) from None


def _build_file(text: str) -> str:
    if not text.lower().endswith(".json"):
        raise argparse.ArgumentTypeError(
            f"--build takes a build file (.json, `dijit identify` writes one), got {text!r}"
        )
    return text


def _count(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}")
        return value

    return parse


def _amount(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return value


# --engine rllib options: AgentConfig.rllib fields (agents/config.py RLlibParams) and where Ray runs.
RLLIB_OPTIONS = (
    "num_env_runners",
    "envs_per_runner",
    "num_cpus_per_env_runner",
    "num_learners",
    "num_gpus_per_learner",
    "connectors",
)
RAY_OPTIONS = ("address", "ray_dashboard")


def _add_rllib_options(p) -> None:
    g = p.add_argument_group("--engine rllib (Ray RLlib; docs/scaling.md)")
    g.add_argument(
        "--num-env-runners", type=_count(0), default=None, help="Ray actors sampling (0: the driver; default 1)"
    )
    g.add_argument("--envs-per-runner", type=_count(1), default=None, help="envs per runner (default: n_envs split)")
    g.add_argument("--num-cpus-per-env-runner", type=_amount, default=None, metavar="X", help="default 1")
    g.add_argument("--num-learners", type=_count(0), default=None, help="learner actors (0: the driver; default 0)")
    g.add_argument("--num-gpus-per-learner", type=_amount, default=None, metavar="X", help="default 0 (CPU)")
    g.add_argument(
        "--connectors",
        choices=RLLIB_CONNECTORS,
        default=None,
        help="lean (default: agents/rllib_connectors.py) or RLlib's default pipelines",
    )
    g.add_argument("--address", default=None, help="join this Ray cluster (default: a Ray on 127.0.0.1 for the run)")
    g.add_argument("--ray-dashboard", action="store_true", help="start Ray's dashboard on 127.0.0.1 (default off)")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train",
        help="train a PPO agent (stable-baselines3, or Ray RLlib with --engine rllib) on a task",
        description="Train PPO on Dijit/Fixation-v3 (--task pursuit, stabilize or search: Dijit/Pursuit-v3, "
        "Dijit/Stabilize-v3, Dijit/Search-v3; --env: any Dijit/* id) and "
        "save model.zip, vecnormalize.pkl and config.json (--engine rllib: policy.pt and config.json) in --out. "
        "Defaults: the preset of --agent and --task (agents/presets.py, docs/agents.md).",
    )
    p.add_argument("--agent", choices=("features", "pixels"), default=None, help="default: features")
    p.add_argument(
        "--task",
        choices=("fixation", "pursuit", "stabilize", "search"),  # agents.presets.PRESET_TASKS (cheap --help)
        default=None,
        help="the task to train on (default fixation; pursuit: Dijit/Pursuit-v3, stabilize: Dijit/Stabilize-v3, "
        "search: Dijit/Search-v3; features agent)",
    )
    p.add_argument("--engine", choices=("sb3", "rllib"), default="sb3", help="stable-baselines3 (default) or Ray RLlib")
    p.add_argument("--env", default=None, metavar="ID", help="a registered Dijit/* env id (default: the task's env)")
    builds = p.add_mutually_exclusive_group()
    builds.add_argument(
        "--builds",
        choices=("single", "distribution"),
        default="single",
        help="one build (seed 0) or the distribution of builds 1-16, one per env (default: single)",
    )
    builds.add_argument(
        "--build-seeds",
        type=_build,
        nargs="+",
        metavar="N",
        help="explicit builds (seeds, nominal, build files), cycled over envs",
    )
    builds.add_argument(
        "--build",
        type=_build_file,
        default=None,
        metavar="FILE",
        help="the twin of one unit: a build file (`dijit identify` writes one; docs/your_head.md)",
    )
    p.add_argument(
        "--build-spread",
        type=_amount,
        default=None,
        metavar="X",
        help="with --build: each env trains on its own build, each observed parameter drawn about its identified "
        "value with X times its standard error as sigma, seeded (default 0: the identified build itself)",
    )
    p.add_argument(
        "--servo-spread",
        action="store_true",
        default=None,
        help="with --build-spread: each env's servos (deadband, play, load effects: what identify does not fit) "
        "drawn as a unit's instead of the design's",
    )
    p.add_argument(
        "--no-imu",
        action="store_true",
        default=None,
        help="features agent: without the IMUs' readings (for a twin of one unit: the twin's IMUs read the design "
        "neck's head pose, not the unit's; docs/your_head.md)",
    )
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
    _add_rllib_options(p)
    p.set_defaults(func=run)


def config_from_args(args):
    from agents.config import read_config_file, rllib_config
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
        "build_seeds": (args.build,) if args.build else tuple(args.build_seeds) if args.build_seeds else None,
        "build_spread": args.build_spread,
        "servo_spread": args.servo_spread,
        "observe": tuple(k for k in config.observe if k != "imu") if args.no_imu else None,
    }
    changes = {k: v for k, v in changes.items() if v is not None}
    for key, value in args.set:
        if key.count(".") > 1 or ("." in key and not key.startswith("ppo.")):
            raise ValueError(f"--set {key}: use a top-level field or ppo.FIELD")
        changes[key] = value
    if args.env is not None:
        changes["env_id"] = check_env_id(args.env)
    rllib = {name: getattr(args, name) for name in RLLIB_OPTIONS}
    if args.engine == "rllib":
        _check_rllib_changes(changes)
    else:
        given = [n for n in RLLIB_OPTIONS if getattr(args, n) is not None] + [
            n for n in RAY_OPTIONS if getattr(args, n)
        ]
        if given:
            raise ValueError(f"--{given[0].replace('_', '-')} is an --engine rllib option")
    try:
        config = config_with(config, **changes)
        return rllib_config(config, **rllib) if args.engine == "rllib" else config
    except TypeError as exc:
        raise ValueError(f"bad --set: {exc}") from None


def _check_rllib_changes(changes: dict) -> None:
    """The SB3-only settings have no meaning under --engine rllib: refused rather than dropped."""
    from agents.config import RLLIB_FIXED_FIELDS

    sb3_only = {"n_envs": "--envs-per-runner", "vec_env": "--num-env-runners", "device": "--num-gpus-per-learner"}
    for key, instead in sb3_only.items():
        if key in changes:
            raise ValueError(f"--engine rllib has no {key} (an SB3 setting): use {instead}")
    for key in RLLIB_FIXED_FIELDS:
        if key in changes:
            raise ValueError(f"--engine rllib has no {key} (an SB3 setting); drop it")


def check_env_id(env_id: str) -> str:
    """`env_id` if gymnasium has it registered under Dijit/; ValueError listing those that are."""
    import gymnasium as gym

    import dijit_gym  # noqa: F401  (registers the ids)

    known = sorted(name for name in gym.envs.registry if name.startswith("Dijit/"))
    if env_id not in known:
        raise ValueError(f"unknown env {env_id!r}; choose one of {', '.join(known)}")
    return env_id


def run(args) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from agents.train import check_build_files, check_run_folder, check_torch_device, train
    from dijit_gym.atomic import staging_folder

    config = config_from_args(args)
    label = "single" if len(config.build_seeds) == 1 else "distribution"
    if args.build:
        label = Path(args.build).stem + (f"_spread{config.build_spread:g}" if config.build_spread else "")
        label += ("_servos" if config.servo_spread else "") + ("_noimu" if "imu" not in config.observe else "")
    engine = "_rllib" if config.engine == "rllib" else ""
    name = f"{config.agent}_{label}" if config.task == "fixation" else f"{config.task}_{config.agent}_{label}"
    out = args.out or os.path.join("runs", name + engine)
    if args.compare_builds and config.task != "fixation":
        raise ValueError(
            f"--compare-builds runs the fixation protocol; score a {config.task} agent with "
            f"`dijit evaluate --task {config.task} --policy ppo:{out}`"
        )
    check_torch_device(config.device)
    check_build_files(config)
    check_run_folder(out, args.overwrite)
    if config.engine == "rllib":
        from agents.ray_session import check_local_resources

        if args.address is None:
            check_local_resources(config.rllib)
    partial = staging_folder(out)
    print(
        f"training a {config.agent} agent ({config.task}) for {config.total_timesteps} steps on builds "
        f"{list(config.build_seeds)} into {partial}, renamed to {out} when done "
        f"(tensorboard --logdir {partial}/tb)"
    )
    common = {"overwrite": args.overwrite, "progress_bar": not args.no_progress, "tensorboard": not args.no_tensorboard}
    if config.engine == "rllib":
        from agents.rllib_train import train_rllib

        summary = train_rllib(config, out, address=args.address, dashboard=args.ray_dashboard, **common)
    else:
        summary = train(config, out, **common)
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
