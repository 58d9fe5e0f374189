"""`dijit evaluate`: score a policy on the paper's protocol (see `dijit_gym.evaluation.protocol`)."""

from __future__ import annotations

import argparse
import os

from dijit_gym import registry
from dijit_gym.evaluation.policies import BASELINE, policy_names

CLI_CAMERAS = ("twin", "opencv", "ids")
DEFAULT_EPISODES = 20


def image_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"image size must be WIDTHxHEIGHT, e.g. 640x432, got {text!r}") from None
    return w, h


def env_kwarg(text: str) -> tuple[str, object]:
    """--env-kwarg KEY=VALUE: VALUE as JSON where it parses (numbers, lists, true), else a string."""
    import json

    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"--env-kwarg takes KEY=VALUE (e.g. visual_latency_s=0.1), got {text!r}")
    try:
        return key.strip(), json.loads(value)
    except json.JSONDecodeError:
        return key.strip(), value


def add_build_arguments(parser: argparse.ArgumentParser) -> None:
    """--build-seed N | --build nominal|FILE, shared with `dijit calibrate`."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--build-seed",
        type=int,
        default=None,
        metavar="N",
        help="realistic simulated build to use (default 0)",
    )
    group.add_argument(
        "--build",
        type=build_name,
        default=None,
        metavar="nominal|FILE",
        help="'nominal' (the ideal simulated head) or a build file (.json, `dijit identify` writes one)",
    )
    parser.add_argument(
        "--image-size",
        type=image_size,
        default=(640, 432),
        metavar="WxH",
        help="camera resolution (default 640x432)",
    )


def build_name(text: str) -> str:
    """--build: 'nominal' or a build file."""
    if text == "nominal" or text.lower().endswith(".json"):
        return text
    raise argparse.ArgumentTypeError(f"must be 'nominal' or a build file (.json); got {text!r} (a seed: --build-seed)")


def build_of(args) -> int | str:
    return args.build if args.build is not None else (0 if args.build_seed is None else args.build_seed)


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """--backend mujoco|hardware, --port, --cameras and the camera choice, shared with `dijit calibrate`."""
    parser.add_argument("--backend", choices=("mujoco", "hardware"), default="mujoco", help="default: mujoco")
    parser.add_argument(
        "--port", default=None, help="serial port of the head (--backend hardware), or the one `dijit emulator` prints"
    )
    parser.add_argument(
        "--cameras",
        choices=CLI_CAMERAS,
        default=None,
        help="--backend hardware: twin (this host renders the simulated build the device reports, posed by "
        "the motor values it reports: for `dijit emulator`), opencv or ids (a real head's cameras)",
    )
    parser.add_argument(
        "--camera-left", default=None, metavar="SOURCE", help="opencv: device index, file or URL; ids: serial number"
    )
    parser.add_argument("--camera-right", default=None, metavar="SOURCE", help="the same for the right camera")


def hardware_env_kwargs(args) -> dict:
    """Env kwargs for the chosen backend (port, hardware_kwargs); ValueError for a bad combination."""
    camera_given = args.cameras is not None or args.camera_left is not None or args.camera_right is not None
    if args.backend != "hardware":
        if args.port is not None or camera_given:
            raise ValueError("--port, --cameras and --camera-left/--camera-right are for --backend hardware")
        return {}
    if args.build is not None or args.build_seed is not None:
        raise ValueError("--build and --build-seed choose a simulated head; a hardware head reports its build")
    if args.port is None:
        raise ValueError("--backend hardware needs --port (e.g. /dev/ttyACM0, or the path `dijit emulator` prints)")
    if not os.path.exists(args.port):
        raise ValueError(f"no serial port at {args.port} (is the head plugged in, or `dijit emulator` running?)")
    if args.cameras is None:
        raise ValueError(
            f"--backend hardware needs --cameras: one of {', '.join(CLI_CAMERAS)} (twin for `dijit emulator`)"
        )
    camera_kwargs = {}
    sources = {"left": args.camera_left, "right": args.camera_right}
    if args.cameras == "twin":
        if camera_given and (args.camera_left is not None or args.camera_right is not None):
            raise ValueError("--camera-left/--camera-right are for --cameras opencv or ids")
    elif args.cameras == "opencv":
        camera_kwargs = {k: int(v) if v.isdigit() else v for k, v in sources.items() if v is not None}
    else:
        camera_kwargs = {f"{k}_serial": v for k, v in sources.items() if v is not None}
    return {"port": args.port, "hardware_kwargs": {"cameras": args.cameras, "camera_kwargs": camera_kwargs}}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="score a policy on a task (fixation: the paper's protocol)",
        description="Fixation (the default task): run the paper's protocol (175 binocular trials: 91 from "
        "home, 84 from the previous fixation, amplitude bins 58/27/15 %%; 10 x 10 repeatability saccades) "
        "and write report.json, report.md (beside the paper's numbers) and amplitude_vs_error.png. Other "
        "tasks: run --episodes seeded episodes and write report.json, report.md and metrics.png with the "
        "task's own metrics.",
    )
    p.add_argument(
        "--task",
        default="fixation",
        metavar="|".join(registry.names(registry.TASKS)),
        help="the task to score on (default fixation)",
    )
    p.add_argument(
        "--policy",
        default=BASELINE,
        metavar="|".join((BASELINE, *policy_names())),
        help="baseline (the task's own: homography for fixation, homography-TASK for the others; the "
        "homography ones calibrate the build first if needed), naive, random, ppo:PATH or rllib:PATH (agents)",
    )
    add_build_arguments(p)
    add_backend_arguments(p)
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="output folder, new, empty or an earlier report (default out/eval/POLICY_BUILD)",
    )
    p.add_argument(
        "--calibration",
        default=None,
        metavar="PATH",
        help="calibration file (default: the user cache, ~/.cache/dijit-gym/calibrations)",
    )
    p.add_argument("--seed", type=int, default=0, help="protocol or episode seed: targets, starts (default 0)")
    p.add_argument(
        "--trials",
        type=int,
        nargs=2,
        default=None,
        metavar=("HOME", "PREVIOUS"),
        help="fixation: trials starting from home and from the previous fixation (default 91 84)",
    )
    p.add_argument(
        "--repeatability",
        type=int,
        nargs=2,
        default=None,
        metavar=("POSITIONS", "REPEATS"),
        help="fixation: repeatability test size, 0 0 to skip (default 10 10)",
    )
    p.add_argument(
        "--env-kwarg",
        type=env_kwarg,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="tasks other than fixation: a kwarg of the task's env, VALUE as JSON where it parses "
        "(e.g. visual_latency_s=0.1, the paper's human figure, trajectory=sinusoid, perturbation=random); repeatable",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=None,
        metavar="N",
        help=f"tasks other than fixation: seeded episodes to score (default {DEFAULT_EPISODES})",
    )
    p.add_argument(
        "--obs-mode",
        default="features",
        choices=("features", "pixels", "both"),
        help="observation mode the policy expects (default features)",
    )
    p.add_argument(
        "--detector",
        default=None,
        metavar="projection|aruco",
        help="how the simulated head finds the target: projection (its true image position plus "
        "0.1 px noise, never fails in view; the default) or aruco (OpenCV marker detection on the "
        "rendered frames, as on the real head; lost targets are counted and left out)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args) -> int:
    from dijit_gym.evaluation.evaluate import default_out_dir, evaluate
    from dijit_gym.evaluation.policies import resolve_policy
    from dijit_gym.evaluation.protocol import ProtocolConfig
    from dijit_gym.evaluation.report import markdown_table
    from dijit_gym.tasks import get_task

    task = get_task(args.task)
    policy = resolve_policy(args.policy, task)
    if not task.paper_protocol:
        return _run_episodes(args, task, policy)
    if args.episodes is not None or args.env_kwarg:
        raise ValueError(
            f"--episodes and --env-kwarg are for tasks scored by episodes; task {task.name!r} runs the paper's "
            "protocol (--trials, --repeatability)"
        )
    trials = args.trials if args.trials is not None else (91, 84)
    repeatability = args.repeatability if args.repeatability is not None else (10, 10)
    detector = {} if args.detector is None else {"detector": args.detector}
    config = ProtocolConfig(
        n_home=trials[0],
        n_previous=trials[1],
        repeat_positions=repeatability[0],
        repeats=repeatability[1],
        seed=args.seed,
        **detector,
    )
    env_kwargs = hardware_env_kwargs(args)
    if env_kwargs and args.detector is not None:
        raise ValueError("--detector chooses the simulated head's detector; a hardware head detects with its own")
    build = build_of(args)
    out = args.out if args.out is not None else default_out_dir(policy, "hardware" if env_kwargs else build)
    report, out_dir = evaluate(
        policy,
        build=build,
        out_dir=out,
        config=config,
        calibration_path=args.calibration,
        obs_mode=args.obs_mode,
        image_size=args.image_size,
        backend=args.backend,
        env_kwargs=env_kwargs,
        progress=not args.no_progress,
    )
    print(markdown_table(report))
    print(f"wrote {out_dir}/report.json, report.md, amplitude_vs_error.png")
    return 0


def _run_episodes(args, task, policy: str) -> int:
    """`dijit evaluate --task NAME` for a task scored by episodes (every input checked first)."""
    from dijit_gym.evaluation.evaluate import METRICS_PLOT_NAME, check_report_dir, default_out_dir, evaluate_task
    from dijit_gym.evaluation.protocol import DETECTORS
    from dijit_gym.evaluation.task_report import markdown_task_table

    if args.trials is not None or args.repeatability is not None:
        raise ValueError(
            f"--trials and --repeatability are the fixation protocol's; task {task.name!r} takes --episodes"
        )
    episodes = DEFAULT_EPISODES if args.episodes is None else args.episodes
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    if args.detector is not None and args.detector not in DETECTORS:
        raise ValueError(f"--detector must be one of {', '.join(DETECTORS)}, got {args.detector!r}")
    env_kwargs = hardware_env_kwargs(args)
    if env_kwargs and args.detector is not None:
        raise ValueError("--detector chooses the simulated head's detector; a hardware head detects with its own")
    reserved = {"obs_mode", "image_size", "backend", "build", "build_seed", "port", "hardware_kwargs", "task"}
    for key, value in args.env_kwarg:
        if key in reserved:
            raise ValueError(f"--env-kwarg {key}: set it with its own option (--obs-mode, --build-seed, ...)")
        env_kwargs[key] = value
    build = build_of(args)
    out = (
        args.out
        if args.out is not None
        else default_out_dir(f"{task.name}_{policy}", "hardware" if env_kwargs else build)
    )
    check_report_dir(out)
    report, out_dir = evaluate_task(
        task.name,
        policy,
        build=build,
        out_dir=out,
        episodes=episodes,
        seed=args.seed,
        calibration_path=args.calibration,
        obs_mode=args.obs_mode,
        image_size=args.image_size,
        backend=args.backend,
        env_kwargs=env_kwargs,
        detector=args.detector,
        progress=not args.no_progress,
    )
    print(markdown_task_table(report))
    print(f"wrote {out_dir}/report.json, report.md, {METRICS_PLOT_NAME}")
    return 0
