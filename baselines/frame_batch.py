"""What a frame-level baseline's `predict()` reads of one observation or a batch of them, and the
tick counters SB3's recurrent `state` slot carries for it (pursuit, stabilize)."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class FrameBatch:
    n: int  # envs in the batch
    batched: bool  # whether the observation was a batch (answer with a batch)
    target_px: np.ndarray  # (n, 2, 2) the detections, per eye
    visible: np.ndarray  # (n, 2)
    motors: np.ndarray  # (n, 9)
    imu: np.ndarray | None  # (n, 2, 3), where the observation has it
    ticks: np.ndarray  # (n,) ticks since each env's episode started (0 at a start)
    starts: np.ndarray  # (n,) whether each env's episode starts with this observation


def frame_batch(observation, state=None, episode_start=None) -> FrameBatch:
    target_px = np.asarray(observation["target_px"], dtype=np.float64)
    batched = target_px.ndim == 3
    n = len(target_px) if batched else 1
    imu = observation.get("imu")
    ticks = np.zeros(n, np.int64) if state is None else np.asarray(state, np.int64).reshape(n).copy()
    starts = np.ones(n, bool) if state is None else np.zeros(n, bool)
    if episode_start is not None:
        starts |= np.asarray(episode_start, dtype=bool).reshape(n)
    ticks[starts] = 0
    return FrameBatch(
        n=n,
        batched=batched,
        target_px=target_px.reshape(n, 2, 2),
        visible=np.asarray(observation["target_visible"], dtype=np.float64).reshape(n, 2),
        motors=np.asarray(observation["motors"], dtype=np.float64).reshape(n, -1),
        imu=None if imu is None else np.asarray(imu, dtype=np.float64).reshape(n, 2, 3),
        ticks=ticks,
        starts=starts,
    )
