"""The paper's Fig. 5: saccade amplitude versus error, one panel per camera."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dijit_gym.head import CAMERAS


def amplitude_error_figure(records: list[dict], title: str = ""):
    """A matplotlib Figure: each trial's primary error (filled) and error after correction (ring).
    Trials whose target the eye's detector lost are left out, as from the report's statistics."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), sharey=True, constrained_layout=True)
    for ax, cam in zip(axes, CAMERAS, strict=True):
        lost = sum(bool(r[cam].get("lost")) for r in records)
        records_kept = [r for r in records if not r[cam].get("lost")]
        amp = np.array([r[cam]["amplitude_deg"] for r in records_kept], dtype=float)
        primary = np.array([r[cam]["primary_deg"] for r in records_kept], dtype=float)
        final = np.array([r[cam]["corrective_deg"] for r in records_kept], dtype=float)
        corrected = np.array([r[cam]["corrected"] for r in records_kept], dtype=bool)
        ax.scatter(amp, primary, s=14, color="tab:blue", label="primary saccade")
        ax.scatter(
            amp[corrected],
            final[corrected],
            s=22,
            facecolors="none",
            edgecolors="tab:red",
            label="after corrective saccade",
        )
        _bin_means(ax, cam, amp, primary)
        for edge in (6, 12):
            ax.axvline(edge, color="0.8", lw=0.8, zorder=0)
        ax.axhline(1.0, color="0.6", lw=0.8, ls="--", zorder=0)
        left_out = f", {lost} lost left out" if lost else ""
        ax.set_title(f"{cam} camera: mean {np.mean(primary):.2f} deg (primary{left_out})", fontsize=10)
        ax.set_xlabel("saccade amplitude (deg)")
        ax.grid(alpha=0.25)
    axes[0].set_ylabel("error (deg)")
    axes[0].legend(loc="upper left", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


# Where each of the paper's amplitude bins is drawn: its middle (the top bin's largest saccade 19.08 deg).
BIN_MIDDLES_DEG = {"0-6": 3.0, "6-12": 9.0, "12+": 15.5}


def _bin_means(ax, cam: str, amp: np.ndarray, primary: np.ndarray) -> None:
    """The mean primary error per amplitude bin, this run's beside the paper's (its Fig. 5 trend)."""
    from dijit_gym.envs.targets import amplitude_bin
    from dijit_gym.evaluation.report import PAPER

    labels = np.array([amplitude_bin(a) for a in amp])
    xs, ours = [], []
    for label, x in BIN_MIDDLES_DEG.items():
        in_bin = labels == label
        if in_bin.any():
            xs.append(x)
            ours.append(float(np.mean(primary[in_bin])))
    ax.plot(xs, ours, "s-", color="k", ms=5, lw=1.2, label="mean per bin")
    paper = PAPER["eyes"][cam]["primary"]["bins"]
    ax.plot(
        list(BIN_MIDDLES_DEG.values()),
        [paper[b] for b in BIN_MIDDLES_DEG],
        "D--",
        color="tab:green",
        ms=5,
        lw=1.2,
        label="paper, real head",
    )


def save_amplitude_error_plot(records: list[dict], path: str | os.PathLike, title: str = "") -> Path:
    """Write the figure as PNG (written beside, then renamed into place)."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = amplitude_error_figure(records, title)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return path
