"""Charts for comparing policies scored by the harness: error per amplitude bin, learning curves.

Input is what the harness and training already write: `report.json` documents (one per policy)
and `learning_curve.json` lists ({"timesteps", "<eye>_primary_deg", "<eye>_final_deg"}).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dijit_gym.envs.targets import BIN_LABELS
from dijit_gym.head import CAMERAS


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_bin_chart(reports: dict[str, dict], path: str | os.PathLike, stage: str = "primary") -> Path:
    """Grouped bars: mean error per amplitude bin for each policy, one panel per camera."""
    plt = pyplot()
    names = list(reports)
    fig, axes = plt.subplots(1, len(CAMERAS), figsize=(11, 3.8), sharey=True, constrained_layout=True)
    width = 0.8 / max(1, len(names))
    x = np.arange(len(BIN_LABELS))
    for ax, cam in zip(axes, CAMERAS):
        for i, name in enumerate(names):
            bins = reports[name]["eyes"][cam][stage]["bins"]
            means = [bins.get(label, {}).get("mean_deg", np.nan) or np.nan for label in BIN_LABELS]
            ax.bar(x + (i - (len(names) - 1) / 2) * width, means, width, label=name)
        ax.set_xticks(x, [f"{b} deg" for b in BIN_LABELS])
        ax.set_title(f"{cam} camera, {stage} saccade")
        ax.set_xlabel("saccade amplitude")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("mean error (deg)")
    axes[0].set_yscale("log")
    axes[-1].legend(fontsize=8)
    return save_figure(fig, path)


def save_learning_curves(
    curves: dict[str, list[dict]], path: str | os.PathLike, baselines: dict[str, float] | None = None
) -> Path:
    """Primary-saccade error (mean of both eyes) against training steps, with baseline levels."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.8), constrained_layout=True)
    for name, curve in curves.items():
        steps = [p["timesteps"] for p in curve]
        err = [np.mean([p[f"{cam}_primary_deg"] for cam in CAMERAS]) for p in curve]
        ax.plot(steps, err, marker="o", label=name)
    for i, (name, level) in enumerate((baselines or {}).items()):
        ax.axhline(level, ls="--", lw=1, color=f"C{i + len(curves)}", label=name)
    ax.set_xlabel("training steps (saccades)")
    ax.set_ylabel("mean primary error (deg)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def save_figure(fig, path) -> Path:
    """Write `fig` to `path` whole (a temporary file renamed over it) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    pyplot().close(fig)
    os.replace(tmp, path)
    return path
