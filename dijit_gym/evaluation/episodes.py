"""Score any `predict()` policy on a task by whole episodes, with the task's own metrics.

For tasks not scored by the paper's protocol (`TaskSpec.paper_protocol` False): each episode is
reset with its own seed (drawn from the run's seed and its index, so every policy meets the same
episodes), run to its end, and scored by `task.episode_metrics` on its step infos. The policy is
driven only through `predict(obs, state, episode_start, deterministic)`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from dijit_gym.tasks.base import Metric


def episode_seed(seed: int, index: int) -> int:
    """The reset seed of episode `index` of a run seeded `seed`."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def run_episodes(env, policy, n: int, *, seed: int = 0, progress: bool = False) -> tuple[list[dict], list[float]]:
    """`n` episodes: one record each (index, seed, condition, steps, metrics), and every
    predict() call's time in ms."""
    from tqdm.auto import tqdm

    task = env.unwrapped.task_model
    records, predict_ms = [], []
    for index in tqdm(range(n), desc="episodes", unit="episode", disable=not progress):
        obs, reset_info = env.reset(seed=episode_seed(seed, index))
        state, start, infos = None, np.ones(1, dtype=bool), []
        while True:
            t0 = time.perf_counter()
            action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
            predict_ms.append((time.perf_counter() - t0) * 1e3)
            obs, _reward, terminated, truncated, info = env.step(action)
            infos.append(info)
            start = np.zeros(1, dtype=bool)
            if terminated or truncated:
                break
        records.append(
            {
                "index": index,
                "seed": episode_seed(seed, index),
                "condition": task.episode_condition(reset_info),
                "steps": len(infos),
                "setup": {k: v for k, v in reset_info.items() if k != "amplitude_deg"},
                "metrics": task.episode_metrics(infos),
            }
        )
    return records, predict_ms


def summarize(records: list[dict], metrics: tuple[Metric, ...]) -> dict:
    """Per metric key: mean, median, sd and n over the episodes whose value is a number;
    the same per condition under `by_condition` (mean only)."""

    def stats(values) -> dict:
        x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
        if not x.size:
            return {"mean": None, "median": None, "sd": None, "n": 0}
        return {"mean": float(x.mean()), "median": float(np.median(x)), "sd": float(x.std()), "n": int(x.size)}

    keys = [key for m in metrics for key in m.keys()]
    overall = {key: stats(r["metrics"].get(key) for r in records) for key in keys}
    conditions = sorted({r["condition"] for r in records if r["condition"] is not None})
    by_condition = {
        c: {key: stats(r["metrics"].get(key) for r in records if r["condition"] == c)["mean"] for key in keys}
        for c in conditions
    }
    return {"overall": overall, "by_condition": by_condition}
