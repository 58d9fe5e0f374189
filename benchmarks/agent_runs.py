"""A benchmark's PPO runs: train a config or reuse a finished run of it, its checkpoints as run
folders the harness loads, the training curve from Monitor's files, and an agent's score on the
paper's protocol. Used by figures.py, task_agents.py and pixels_agents.py."""

from __future__ import annotations

import csv
import json
import shutil
import sys
from pathlib import Path

import numpy as np

HELD_OUT_BUILDS = (100, 101, 102)  # builds no benchmark trains on: outside the distribution's 1-16


def finished_run(run_dir: Path, config=None) -> dict | None:
    """The summary of the run in `run_dir` if its training ended on this twin version (and, where
    `config` is given, was of that config); None for none, an unfinished, unreadable or other one."""
    from agents.config import read_config_file
    from dijit_gym import TWIN_VERSION

    if not (run_dir / "config.json").is_file():
        return None
    try:
        saved, summary = read_config_file(run_dir / "config.json")
    except ValueError:
        return None
    if summary.get("status") != "done" or summary.get("twin_version") != TWIN_VERSION:
        return None
    return summary if config is None or saved == config else None


def trained_run(config, run_dir: Path) -> dict:
    """Train `config` into `run_dir`, or reuse a finished run there of the same config on this twin
    version; its summary."""
    import agents

    summary = finished_run(run_dir, config)
    if summary is not None:
        print(f"{run_dir}: a finished run of this config, scored again", file=sys.stderr)
        return summary
    return agents.train(config, run_dir, overwrite=True, progress_bar=False, tensorboard=False)


def checkpoint_runs(config, run_dir: Path, dest: Path) -> list[tuple[int, Path]]:
    """Each of the run's checkpoints as a run folder `dijit evaluate` loads: (timesteps, folder)."""
    from agents.config import save_config

    out = []
    for model in (run_dir / "checkpoints").glob("ppo_*_steps.zip"):
        steps = int(model.stem.split("_")[1])
        folder = dest / f"ppo_{steps}"
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(model, folder / "model.zip")
        shutil.copyfile(run_dir / "checkpoints" / f"ppo_vecnormalize_{steps}_steps.pkl", folder / "vecnormalize.pkl")
        save_config(config, folder / "config.json", summary={"status": "done", "timesteps": steps})
        out.append((steps, folder))
    return sorted(out)


def monitor_curve(run_dir: Path, bins: int = 20) -> dict:
    """The training episodes' mean reward per step (minus the two eyes' mean error, deg), in `bins`
    equal spans of training steps: {"timesteps": [...], "reward_per_step": [...]}, from Monitor's CSVs."""
    episodes = []
    for path in (run_dir / "monitor").glob("*.monitor.csv"):
        with path.open() as f:
            next(f)  # Monitor's JSON header line
            episodes += [(float(row["t"]), float(row["r"]), int(row["l"])) for row in csv.DictReader(f)]
    episodes.sort()
    out = {"timesteps": [], "reward_per_step": []}
    if not episodes:
        return out
    steps = np.cumsum([length for _, _, length in episodes])
    reward = np.array([r for _, r, _ in episodes])
    length = np.array([length for _, _, length in episodes])
    edges = np.linspace(0, steps[-1], bins + 1)
    which = np.clip(np.searchsorted(edges, steps, side="left") - 1, 0, bins - 1)
    for b in range(bins):
        m = which == b
        if m.any():
            out["timesteps"].append(int(round((edges[b] + edges[b + 1]) / 2)))
            out["reward_per_step"].append(round(float(reward[m].sum() / length[m].sum()), 4))
    return out


def protocol_score(
    policy: str, out_dir: Path, *, build=0, obs_mode: str = "features", env_kwargs=None, trials=(91, 84)
) -> dict:
    """Mean primary and corrective error per eye on `build`, over `trials` (from home, from the
    previous fixation; default the paper's 175), as `dijit evaluate --policy P --repeatability 0 0`."""
    from dijit_gym.evaluation.evaluate import evaluate
    from dijit_gym.evaluation.protocol import ProtocolConfig
    from dijit_gym.head import CAMERAS

    if out_dir.exists():
        shutil.rmtree(out_dir)
    report, _ = evaluate(
        policy,
        build=build,
        out_dir=out_dir,
        config=ProtocolConfig(n_home=trials[0], n_previous=trials[1], repeat_positions=0, repeats=0, seed=0),
        obs_mode=obs_mode,
        env_kwargs=env_kwargs,
        progress=False,
    )
    return {
        cam: {f"{s}_mean_deg": round(float(report["eyes"][cam][s]["mean_deg"]), 6) for s in ("primary", "corrective")}
        for cam in CAMERAS
    }


def write_json(result: dict, out: Path | None) -> None:
    """A script's result as indented JSON into `out`, or on stdout without one."""
    text = json.dumps(result, indent=1) + "\n"
    if out is None:
        print(text)
    else:
        out.write_text(text)
