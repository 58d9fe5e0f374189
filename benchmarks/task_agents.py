"""Each task's PPO agent beside its baseline: train the task's preset (`dijit train --task T`), score
the final agent, its checkpoints and the task's baseline on the same seeded episodes, and draw the
learning curves (docs/task_learning_curves.png).

figures.py's `tasks_ppo` section runs it; alone:
`MUJOCO_GL=egl python benchmarks/task_agents.py --work DIR [--tasks pursuit,stabilize] [--out FILE]`.
A finished run folder in DIR whose config is the one asked for is scored again, not retrained.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the other benchmark scripts, importable by name

from agent_runs import checkpoint_runs, monitor_curve, trained_run, write_json  # noqa: E402  (benchmarks/agent_runs.py)

ROOT = Path(__file__).resolve().parent.parent
TASKS = ("pursuit", "stabilize", "search")
SEED = 0  # the training seed
EPISODES = 20  # scored episodes per policy
EPISODE_SEED = 1  # the scored episodes' seed: not the training env's
CHECKPOINT_FREQ = 100_000
CURVE_PNG = ROOT / "docs" / "task_learning_curves.png"


def task_config(task: str):
    """The task's preset as `dijit train --task T --set seed=0 --set checkpoint_freq=100000` makes it."""
    import agents

    return dataclasses.replace(agents.preset("features", task=task), seed=SEED, checkpoint_freq=CHECKPOINT_FREQ)


def score(task: str, policy: str, out_dir: Path) -> dict:
    """The task's metrics (mean over the episodes) for `policy` on build 0: {metric key: mean}."""
    from dijit_gym.evaluation.evaluate import evaluate_task

    if out_dir.exists():
        shutil.rmtree(out_dir)
    report, _ = evaluate_task(
        task, policy, build=0, out_dir=out_dir, episodes=EPISODES, seed=EPISODE_SEED, progress=False
    )
    return {key: round(s["mean"], 6) for key, s in report["summary"].items() if s["mean"] is not None}


def main_keys(task: str) -> list[str]:
    """The report keys of the task's main metric: one per eye, or the whole head's."""
    from dijit_gym.head import CAMERAS
    from dijit_gym.tasks import get_task

    spec = get_task(task).task
    metric = next(m for m in spec.metrics if m.name == spec.main_metric)
    return [f"{cam}_{metric.name}" for cam in CAMERAS] if metric.per_eye else [metric.name]


def task_result(task: str, work: Path) -> dict:
    """Train (or reuse) the task's agent, score it, its checkpoints and the baseline."""
    from dijit_gym.tasks import get_task

    spec = get_task(task)
    config = task_config(task)
    run_dir = work / "run"
    summary = trained_run(config, run_dir)
    keys = main_keys(task)
    curve = []
    for steps, folder in checkpoint_runs(config, run_dir, work / "checkpoints"):
        scores = score(task, f"ppo:{folder}", work / f"eval_{steps}")
        curve.append({"timesteps": steps, **{k: scores[k] for k in keys}})
    return {
        "env_id": spec.env_id,
        "main_metric": spec.task.main_metric,
        "better": next(m.better for m in spec.task.metrics if m.name == spec.task.main_metric),
        "timesteps": summary["timesteps"],
        "train_wall_s": summary["train_wall_s"],
        "steps_per_s": summary["steps_per_s"],
        "ppo": score(task, f"ppo:{run_dir}", work / "eval_ppo"),
        "baseline": score(task, "baseline", work / "eval_baseline"),
        "baseline_policy": spec.task.baseline_policy,
        "checkpoint_curve": curve,
        "training_curve": monitor_curve(run_dir),
        "command": f"dijit train --task {task} --set seed={SEED} --set checkpoint_freq={CHECKPOINT_FREQ}, then "
        f"dijit evaluate --task {task} --policy ppo:RUN (and --policy baseline) --episodes {EPISODES} "
        f"--seed {EPISODE_SEED}",
    }


def draw_curves(results: dict, path: Path | None = None) -> Path:
    """One column per task: the main metric of each checkpoint and of the final agent beside the
    baseline's (top), and the training episodes' reward per step (bottom)."""
    from dijit_gym.evaluation.comparison_plots import pyplot, save_figure

    plt = pyplot()
    tasks = [t for t in TASKS if t in results]
    fig, axes = plt.subplots(2, len(tasks), figsize=(4.2 * len(tasks), 6.4), squeeze=False, constrained_layout=True)
    for col, task in enumerate(tasks):
        r = results[task]
        top, bottom = axes[0][col], axes[1][col]
        keys = main_keys(task)
        for key, color in zip(keys, ("tab:blue", "tab:red"), strict=False):
            points = [(p["timesteps"], p[key]) for p in r["checkpoint_curve"]] + [(r["timesteps"], r["ppo"][key])]
            xs, ys = zip(*sorted(set(points)), strict=True)
            eye = f" {key.split('_')[0]}" if len(keys) > 1 else ""
            top.plot(xs, ys, "o-", color=color, label=f"PPO{eye}")
            top.axhline(r["baseline"][key], color=color, ls="--", lw=1, label=f"baseline{eye}")
        top.set_title(f"{r['env_id']}")
        top.set_ylabel(r["main_metric"].replace("_", " ") + (" (higher is better)" if r["better"] == "higher" else ""))
        top.legend(fontsize=7)
        curve = r["training_curve"]
        bottom.plot(curve["timesteps"], curve["reward_per_step"], color="0.3")
        bottom.set_xlabel("training steps")
        bottom.set_ylabel("training reward per step")
    fig.suptitle(f"PPO per task, build 0: {EPISODES} scored episodes (seed {EPISODE_SEED}); dashed: the baseline")
    return save_figure(fig, path or CURVE_PNG)


def tasks_ppo(work: Path, tasks=TASKS) -> dict:
    """figures.py's section: every task's result, and the learning curves drawn."""
    out = {task: task_result(task, work / task) for task in tasks}
    draw_curves(out)
    return out


def refresh_baselines(section: dict, work: Path) -> dict:
    """`section` (a recorded tasks_ppo section) with each task's baseline scored again on the same
    episodes; the agents' recorded scores are kept."""
    result = {
        task: {**r, "baseline": score(task, "baseline", work / task / "eval_baseline")} if task in TASKS else r
        for task, r in section.items()
    }
    draw_curves(result)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True, help="run folders and reports go here")
    parser.add_argument("--tasks", default=",".join(TASKS), help=f"comma-separated, among {', '.join(TASKS)}")
    parser.add_argument("--out", type=Path, default=None, help="write the JSON here (default: print it)")
    args = parser.parse_args(argv)
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    if not tasks or any(t not in TASKS for t in tasks):
        print(f"task_agents.py: --tasks takes names among {', '.join(TASKS)}, got {args.tasks!r}", file=sys.stderr)
        return 2
    write_json(tasks_ppo(args.work, tasks), args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
