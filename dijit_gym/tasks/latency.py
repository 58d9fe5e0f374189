"""Visual latency shared by the 60 Hz tasks: the policy sees detections (and, in pixel modes,
images) `ticks` ticks late, while `motors` and `imu` stay current.

The default, `DEFAULT_LATENCY_S`, is an estimate of what capture and detection take on the real
head (the pursuit task's docstring gives its parts); `HUMAN_LATENCY_S` is the paper's human
figure ("about 100 ms or so in humans").
"""

from __future__ import annotations

from collections import deque

from dijit_gym.envs.validation import check_real
from dijit_gym.head import CAMERAS, TICK_HZ

DEFAULT_LATENCY_S = 0.05  # estimate: one 59 fps frame (paper) plus about two ticks of detection
HUMAN_LATENCY_S = 0.1  # paper, "Discussion": about 100 ms in humans
MAX_LATENCY_S = 0.5
VISUAL_KEYS = ("target_px", "target_visible", *CAMERAS)


def check_latency(value) -> float:
    """`visual_latency_s` checked: a number in [0, MAX_LATENCY_S]."""
    return check_real("visual_latency_s", value, 0.0, MAX_LATENCY_S)


class DelayedVision:
    """A queue of the visual observation keys, handing back those of `ticks` ticks ago."""

    def __init__(self, latency_s: float):
        self.latency_s = latency_s
        self.ticks = round(latency_s * TICK_HZ)
        self._queue: deque = deque(maxlen=self.ticks + 1)

    def observe(self, obs: dict, reset: bool) -> dict:
        """`obs` with its visual keys replaced by the delayed ones (`reset`: the episode's first
        observation, which fills the queue: before it nothing older was seen)."""
        visual = {k: obs[k] for k in VISUAL_KEYS if k in obs}
        if reset:
            self._queue.clear()
            self._queue.extend([visual] * self._queue.maxlen)
        else:
            self._queue.append(visual)
        delayed = self._queue[0]
        return {**obs, **{k: v.copy() for k, v in delayed.items()}}
