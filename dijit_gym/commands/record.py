"""`dijit record`: a video of a policy on a task, both eye views side by side (`dijit_gym.recording`)."""

from __future__ import annotations

from dijit_gym import registry


def register(subparsers) -> None:
    from dijit_gym.evaluation.cli import add_build_arguments
    from dijit_gym.evaluation.policies import BASELINE, policy_names

    p = subparsers.add_parser(
        "record",
        help="record a policy on a task to a video: both eye views, the target and the gaze marked",
        description="Run seeded episodes of a task's newest env (the episodes `dijit evaluate` scores) and "
        "write both eye views side by side at 60 fps, a green ring on the target and a crosshair at each "
        "image centre (the gaze), with OpenCV's VideoWriter (.mp4: mp4v, .avi: MJPG).",
    )
    p.add_argument(
        "--task",
        default="fixation",
        metavar="|".join(registry.names(registry.TASKS)),
        help="the task (default fixation)",
    )
    p.add_argument(
        "--policy",
        default=BASELINE,
        metavar="|".join((BASELINE, *policy_names())),
        help="baseline (the task's own, default) or any registered policy, as for `dijit evaluate`",
    )
    p.add_argument("--out", default="run.mp4", metavar="FILE", help="video file, .mp4 or .avi (default run.mp4)")
    p.add_argument("--episodes", type=int, default=1, metavar="N", help="episodes to record (default 1)")
    p.add_argument("--seed", type=int, default=0, help="episode seed, as for `dijit evaluate` (default 0)")
    p.add_argument(
        "--hold-s",
        type=float,
        default=0.5,
        metavar="S",
        help="how long each episode's last frame stays on screen, seconds (default 0.5)",
    )
    add_build_arguments(p)
    p.add_argument("--calibration", default=None, metavar="PATH", help="calibration file for the homography baselines")
    p.add_argument(
        "--obs-mode", default="features", choices=("features", "pixels", "both"), help="what the policy sees"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import gymnasium as gym

    from dijit_gym.evaluation.cli import build_of
    from dijit_gym.evaluation.policies import make_policy, resolve_policy
    from dijit_gym.recording import VideoFile, check_video_path, frame_size, record_episodes
    from dijit_gym.tasks import get_task

    out = check_video_path(args.out)
    task = get_task(args.task)
    policy = resolve_policy(args.policy, task)
    registry.find(registry.POLICIES, policy, "policy")  # an unknown name fails before the env is built
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if not 0 <= args.hold_s <= 10:
        raise ValueError(f"--hold-s must be in [0, 10] seconds, got {args.hold_s}")
    if task.env_name == "Dijit/Head":
        raise ValueError("task 'none' has no target to record; choose a task with one")
    build = build_of(args)
    build_kw = {"build": build} if isinstance(build, str) else {"build_seed": build}
    video = VideoFile(out, frame_size(args.image_size))  # the codec is checked before the env is built
    try:
        env = gym.make(task.env_id, obs_mode=args.obs_mode, image_size=tuple(args.image_size), **build_kw)
    except BaseException:
        video.abandon()
        raise
    progress = not args.no_progress
    try:
        try:
            pol = make_policy(policy, env, calibration_path=args.calibration, seed=args.seed, progress=progress)
        except BaseException:
            video.abandon()
            raise
        result = record_episodes(
            env, pol, video, episodes=args.episodes, seed=args.seed, hold_s=args.hold_s, progress=progress
        )
    finally:
        env.close()
    w, h = result["size"]
    print(f"wrote {out} ({result['frames']} frames, {w}x{h}, 60 fps; {task.env_id}, {policy})")
    return 0
