"""A task's report.json, its Markdown table and the plot of its metrics (episode-scored tasks).

report.json carries a format version, the task, env id, policy, build and twin version, the
summary per metric and every episode's record (so the figures can be recomputed).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dijit_gym.head import CAMERAS
from dijit_gym.tasks.base import Metric

TASK_REPORT_FORMAT = "dijit-gym/task-report"
TASK_REPORT_VERSION = 1


def build_task_report(
    *, task: str, env_id: str, policy: str, metrics: tuple[Metric, ...], main_metric: str, summary: dict, **fields
) -> dict:
    """The report dict; `fields` add the run's facts (build, seed, records, timing ...)."""
    return {
        "format": TASK_REPORT_FORMAT,
        "format_version": TASK_REPORT_VERSION,
        "task": task,
        "env_id": env_id,
        "policy": policy,
        "main_metric": main_metric,
        "metrics": [
            {"name": m.name, "unit": m.unit, "description": m.description, "per_eye": m.per_eye, "better": m.better}
            for m in metrics
        ],
        "summary": summary["overall"],
        "by_condition": summary["by_condition"],
        **fields,
    }


def _fmt(value, unit: str) -> str:
    if value is None:
        return "n/a"
    return f"{value:.0%}" if unit == "share" else f"{value:.2f}"


def markdown_task_table(report: dict) -> str:
    """Each metric's mean (median, sd) per eye, and the main metric's mean per condition."""
    lines = [
        f"# {report['task']}: {report['policy']} on {report['env_id']}, build {report.get('build_id')}",
        "",
        f"{report.get('episodes')} episodes, seed {report.get('seed')}; mean (median, sd) per episode.",
        "",
    ]
    eyed = [m for m in report["metrics"] if m["per_eye"]]
    whole = [m for m in report["metrics"] if not m["per_eye"]]

    def cell(key: str, unit: str) -> str:
        s = report["summary"][key]
        if not s["n"]:
            return "n/a"
        return f"{_fmt(s['mean'], unit)} ({_fmt(s['median'], unit)}, {_fmt(s['sd'], unit)})"

    if eyed:
        lines += ["| metric | unit | " + " | ".join(CAMERAS) + " |", "|---|---|" + "---|" * len(CAMERAS)]
        for m in eyed:
            cells = [cell(f"{cam}_{m['name']}", m["unit"]) for cam in CAMERAS]
            lines.append(f"| {m['name']} | {m['unit']} | " + " | ".join(cells) + " |")
    if whole:  # one value per episode, both eyes together
        lines += [""] * bool(eyed) + ["| metric | unit | both eyes |", "|---|---|---|"]
        for m in whole:
            lines.append(f"| {m['name']} | {m['unit']} | {cell(m['name'], m['unit'])} |")
    main = next((m for m in report["metrics"] if m["name"] == report["main_metric"]), None)
    if report["by_condition"] and main is not None:
        columns = CAMERAS if main["per_eye"] else ("both eyes",)
        keys = [f"{cam}_{main['name']}" for cam in CAMERAS] if main["per_eye"] else [main["name"]]
        lines += ["", f"{main['name']} by condition:", "", "| condition | " + " | ".join(columns) + " |"]
        lines.append("|---|" + "---|" * len(columns))
        for condition, values in report["by_condition"].items():
            lines.append(f"| {condition} | " + " | ".join(_fmt(values[k], main["unit"]) for k in keys) + " |")
    return "\n".join(lines) + "\n"


def save_metrics_plot(report: dict, path: str | os.PathLike) -> Path:
    """One panel per metric: every episode's value per eye, grouped by condition (PNG, written
    beside and renamed into place)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    records = report["records"]
    metrics = report["metrics"]
    conditions = sorted({str(r["condition"]) for r in records}) or ["all"]
    fig, axes = plt.subplots(1, len(metrics), figsize=(2.6 * len(metrics) + 1, 3.4), constrained_layout=True)
    axes = np.atleast_1d(axes)
    colours = {"left": "tab:blue", "right": "tab:red"}
    for ax, m in zip(axes, metrics):
        for ci, condition in enumerate(conditions):
            for ei, cam in enumerate(CAMERAS if m["per_eye"] else (None,)):
                key = f"{cam}_{m['name']}" if cam else m["name"]
                ys = [r["metrics"].get(key) for r in records if str(r["condition"]) == condition]
                ys = np.array([y for y in ys if y is not None and np.isfinite(y)], dtype=float)
                x = ci + (ei - 0.5) * 0.3 + np.linspace(-0.08, 0.08, len(ys)) if len(ys) else []
                label = (cam or "both eyes") if ci == 0 else None
                ax.scatter(x, ys, s=12, color=colours.get(cam, "0.3"), alpha=0.7, label=label)
                if len(ys):
                    ax.hlines(ys.mean(), ci + (ei - 0.5) * 0.3 - 0.12, ci + (ei - 0.5) * 0.3 + 0.12, color="k", lw=1.5)
        ax.set_xticks(range(len(conditions)), [c if c != "None" else "all" for c in conditions], fontsize=8)
        ax.set_title(f"{m['name']} ({m['unit']})", fontsize=9)
        ax.grid(alpha=0.25)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{report['task']}: {report['policy']}, build {report.get('build_id')} (bar: mean)", fontsize=10)
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return path
