"""One call from a policy name to report.json, the Markdown table and a plot: `evaluate` for
fixation (the paper's protocol, the amplitude/error plot), `evaluate_task` for the tasks scored by
episodes (their own metrics, `metrics.png`).

The output folder is checked before the protocol runs and written whole: the three files are
built in a sibling folder and renamed into place together, so a folder never holds the report of
one run beside the plot of another. An existing folder is replaced only when it holds nothing but
an earlier report.
"""

from __future__ import annotations

import dataclasses
import re
import time
from pathlib import Path

import numpy as np

from dijit_gym import FIXATION_ID
from dijit_gym.atomic import atomic_write_text, check_output_dir, folder_written_whole
from dijit_gym.evaluation.plots import save_amplitude_error_plot
from dijit_gym.evaluation.policies import make_policy
from dijit_gym.evaluation.protocol import ProtocolConfig, run_protocol
from dijit_gym.evaluation.report import build_report, markdown_table, write_json, write_markdown

ENV_ID = FIXATION_ID
REPORT_NAME, TABLE_NAME, PLOT_NAME = "report.json", "report.md", "amplitude_vs_error.png"
REPORT_FILES = (REPORT_NAME, TABLE_NAME, PLOT_NAME)
METRICS_PLOT_NAME = "metrics.png"
TASK_REPORT_FILES = (REPORT_NAME, TABLE_NAME, METRICS_PLOT_NAME)


def is_report_folder(path: Path) -> bool:
    """A folder holding an earlier report (of either kind) and nothing else: safe to replace whole."""
    names = {p.name for p in Path(path).iterdir()}
    return REPORT_NAME in names and (names <= set(REPORT_FILES) or names <= set(TASK_REPORT_FILES))


def check_report_dir(out_dir) -> Path:
    """OutputPathError unless `out_dir` can take a report (new, empty, or an earlier report)."""
    return check_output_dir(out_dir, "report folder", replaceable=is_report_folder)


def make_env(build, *, obs_mode: str = "features", image_size=(640, 432), backend: str = "mujoco", **kwargs):
    """The paper's setting: corrective saccade only where the primary error exceeds 1 deg."""
    import gymnasium as gym

    import dijit_gym  # noqa: F401  (registers the ids)

    build_kw = {"build": build} if isinstance(build, str) else {"build_seed": build}
    return gym.make(
        ENV_ID,
        obs_mode=obs_mode,
        image_size=tuple(image_size),
        corrective="if_needed",
        backend=backend,
        **build_kw,
        **kwargs,
    )


def with_detector(head_kwargs: dict | None, detector: str) -> dict:
    """SimHead kwargs with the protocol's target detector; ValueError if they name another."""
    head_kwargs = dict(head_kwargs or {})
    if head_kwargs.setdefault("target_detector", detector) != detector:
        raise ValueError(
            f"head_kwargs ask for the {head_kwargs['target_detector']!r} detector, the protocol for {detector!r}; "
            "choose it with the protocol's detector"
        )
    return head_kwargs


def default_out_dir(policy: str, build) -> Path:
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", f"{policy}_{build}").strip("_")
    return Path("out") / "eval" / name


def evaluate(
    policy: str,
    *,
    build=0,
    out_dir=None,
    config: ProtocolConfig | None = None,
    calibration_path=None,
    obs_mode: str = "features",
    image_size=(640, 432),
    backend: str = "mujoco",
    env_kwargs: dict | None = None,
    progress: bool = True,
) -> tuple[dict, Path]:
    """Run the protocol for `policy` on one build; write the three files; return (report, out_dir).

    `config.detector` chooses the simulated head's target detector; a hardware head detects with
    its own camera source (ArUco in a real camera's images), and report.json's `detector` says so.
    """
    from dijit_gym.sim import twin_version_of

    config = config or ProtocolConfig()
    out_dir = check_report_dir(out_dir if out_dir is not None else default_out_dir(policy, build))
    env_kwargs = dict(env_kwargs or {})
    if backend == "mujoco":
        env_kwargs["head_kwargs"] = with_detector(env_kwargs.get("head_kwargs"), config.detector)
    env = make_env(build, obs_mode=obs_mode, image_size=image_size, backend=backend, **env_kwargs)
    try:
        pol = make_policy(policy, env, calibration_path=calibration_path, seed=config.seed, progress=progress)
        result = run_protocol(env, pol, config, progress=progress)
        head = env.unwrapped.head
        extra = {
            "wall_s": result.wall_s,
            "obs_mode": obs_mode,
            "image_size": list(head.image_size),
            "backend": backend,
            "detector": config.detector if backend == "mujoco" else "the hardware head's own",
        }
        if callable(getattr(pol, "report_extras", None)):  # e.g. the homography policy's coverage
            extra.update(pol.report_extras())
        calibration = getattr(pol, "calibration", None)
        if calibration is not None:
            extra["calibration"] = {
                "build_id": calibration.build_id,
                "step_deg": calibration.step_deg,
                "skipped_views": len(calibration.skipped),
                "created_utc": calibration.created_utc,
                "twin_version": calibration.twin_version,
            }
        report = build_report(
            policy=policy,
            build_seed=build if isinstance(build, int) and backend == "mujoco" else None,
            build_id=head.build_id,
            trials=result.trials,
            repeatability=result.repeatability,
            protocol=dataclasses.asdict(config),
            predict_ms=result.predict_ms,
            extra=extra,
            twin_version=twin_version_of(head),
        )
    finally:
        env.close()
    check_report_dir(out_dir)  # again: the protocol took a while
    with folder_written_whole(out_dir) as work:
        write_json(report, work / REPORT_NAME)
        write_markdown(report, work / TABLE_NAME)
        save_amplitude_error_plot(result.trials, work / PLOT_NAME, title=f"{policy}, build {report['build_id']}")
    return report, out_dir


def evaluate_task(
    task: str,
    policy: str,
    *,
    build=0,
    out_dir=None,
    episodes: int = 20,
    seed: int = 0,
    calibration_path=None,
    obs_mode: str = "features",
    image_size=(640, 432),
    backend: str = "mujoco",
    env_kwargs: dict | None = None,
    detector: str | None = None,
    progress: bool = True,
) -> tuple[dict, Path]:
    """Score `policy` ("baseline": the task's own) on `episodes` seeded episodes of `task`'s
    newest env; write report.json, report.md and metrics.png; return (report, out_dir)."""
    import gymnasium as gym

    from dijit_gym.evaluation.episodes import run_episodes, summarize
    from dijit_gym.evaluation.policies import resolve_policy
    from dijit_gym.evaluation.task_report import build_task_report, markdown_task_table, save_metrics_plot
    from dijit_gym.sim import twin_version_of
    from dijit_gym.tasks import get_task

    spec = get_task(task)
    if spec.paper_protocol:
        raise ValueError(f"task {task!r} is scored by the paper's protocol: use evaluate()")
    if not spec.task.metrics:
        raise ValueError(f"task {task!r} declares no metrics: there is nothing to evaluate")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    policy = resolve_policy(policy, spec)
    out_dir = check_report_dir(out_dir if out_dir is not None else default_out_dir(f"{task}_{policy}", build))
    env_kwargs = dict(env_kwargs or {})
    if backend == "mujoco" and detector is not None:
        env_kwargs["head_kwargs"] = with_detector(env_kwargs.get("head_kwargs"), detector)
    build_kw = {"build": build} if isinstance(build, str) else {"build_seed": build}
    env_id = spec.env_id
    try:  # a kwarg of the wrong kind is bad input too
        env = gym.make(
            env_id, obs_mode=obs_mode, image_size=tuple(image_size), backend=backend, **build_kw, **env_kwargs
        )
    except TypeError as exc:
        raise ValueError(str(exc)) from None
    try:
        pol = make_policy(policy, env, calibration_path=calibration_path, seed=seed, progress=progress)
        t0 = time.perf_counter()
        records, predict_ms = run_episodes(env, pol, episodes, seed=seed, progress=progress)
        head = env.unwrapped.head
        report = build_task_report(
            task=task,
            env_id=env_id,
            policy=policy,
            metrics=spec.task.metrics,
            main_metric=spec.task.main_metric,
            summary=summarize(records, spec.task.metrics),
            build_seed=build if isinstance(build, int) and backend == "mujoco" else None,
            build_id=head.build_id,
            twin_version=twin_version_of(head),
            episodes=episodes,
            seed=seed,
            obs_mode=obs_mode,
            image_size=list(head.image_size),
            backend=backend,
            env_kwargs={k: v for k, v in env_kwargs.items() if k not in ("port", "hardware_kwargs", "head_kwargs")},
            detector=(detector or "projection") if backend == "mujoco" else "the hardware head's own",
            wall_s=time.perf_counter() - t0,
            predict_median_ms=float(np.median(predict_ms)) if predict_ms else None,
            records=records,
        )
    finally:
        env.close()
    check_report_dir(out_dir)  # again: the episodes took a while
    with folder_written_whole(out_dir) as work:
        write_json(report, work / REPORT_NAME)
        atomic_write_text(work / TABLE_NAME, markdown_task_table(report))
        save_metrics_plot(report, work / METRICS_PLOT_NAME)
    return report, out_dir


__all__ = [
    "check_report_dir",
    "default_out_dir",
    "evaluate",
    "evaluate_task",
    "is_report_folder",
    "make_env",
    "markdown_table",
]
