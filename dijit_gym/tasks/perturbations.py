"""How the stabilisation task drives the neck: sinusoids and band-limited random motion in yaw
(the neck pan servo) and pitch (both side servos together), in servo degrees.

- `sinusoid`: `amplitude * sin(2 pi f (t - ONSET_S))` on each axis, in phase (the head swings
  along one diagonal line).
- `random`: per axis, the sum of `COMPONENTS` sinusoids at frequencies drawn uniformly inside the
  band, random phases, amplitudes falling as 1/f (so no one component dominates the speed),
  scaled so its largest excursion over the episode is the drawn amplitude.

Both start at `ONSET_S` (the neck is still before it, so the eyes can fixate first) and fade in
over `FADE_S`. Whatever the draw, the commanded speed stays below `SPEED_SHARE` of each servo's
no-load speed: a draw that would be faster is scaled down (`speed_scale` records by how much).
Commands are whole servo degrees (the head's 1 deg resolution), the same on both side servos.
"""

from __future__ import annotations

import dataclasses

import numpy as np

KINDS = ("sinusoid", "random")
COMPONENTS = 5  # estimate: enough sinusoids for a motion that does not look periodic in 3 s
ONSET_S = 0.5  # estimate: half a second of still neck, for the first fixation
FADE_S = 0.25  # estimate: a raised-cosine fade-in, so the neck does not jerk into motion
# The neck servos' no-load speeds (dijit_gym.sim.servo.SERVOS, whose sources these are):
NECK_PAN_SPEED_DEG_S = 60 / 0.16  # "20kg" pan servo, DS3218-class figures: 0.16 s/60 deg (estimate)
NECK_SIDE_SPEED_DEG_S = 60 / 0.21  # Hitec HS-422 datasheet: 0.21 s/60 deg at 4.8 V
SPEED_SHARE = 0.5  # estimate: a loaded hobby servo is asked for at most half its no-load speed
MAX_SPEED_DEG_S = (SPEED_SHARE * NECK_PAN_SPEED_DEG_S, SPEED_SHARE * NECK_SIDE_SPEED_DEG_S)  # yaw, pitch


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """One episode's neck motion: `commands[k]` is (neck_pan, neck_left, neck_right) at tick k."""

    kind: str
    frequency_hz: float  # sinusoid: its frequency; random: the top of the band
    yaw_amplitude_deg: float
    pitch_amplitude_deg: float
    speed_scale: float  # 1, or less where the draw was slowed to the servos' speeds
    commands: np.ndarray = dataclasses.field(repr=False, compare=False)

    def command(self, tick: int) -> np.ndarray:
        """The neck command (3 servo degrees) at `tick` (held after the last)."""
        return self.commands[min(tick, len(self.commands) - 1)]

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "commands"}


@dataclasses.dataclass(frozen=True)
class PerturbationRanges:
    """What `draw` samples from."""

    kind: str = "mixed"  # "mixed": either kind, equally likely
    frequency_hz: tuple[float, float] = (0.2, 1.5)
    yaw_amplitude_deg: tuple[float, float] = (3.0, 10.0)
    pitch_amplitude_deg: tuple[float, float] = (1.0, 5.0)
    low_hz: float = 0.1  # the bottom of the random motion's band (estimate)

    def draw(self, rng: np.random.Generator, ticks: int, tick_hz: float, fixed: dict | None = None) -> Perturbation:
        """A perturbation of `ticks` + 1 commands; parameters not in `fixed` drawn uniformly.
        The draws are made in one order whatever `fixed` holds."""
        fixed = fixed or {}
        u = rng.random(4).tolist()
        components = rng.random((2, COMPONENTS, 2))  # per axis and component: frequency, phase
        kinds = KINDS if self.kind == "mixed" else (self.kind,)
        p = {
            "kind": kinds[min(int(u[0] * len(kinds)), len(kinds) - 1)],
            "frequency_hz": _between(self.frequency_hz, u[1]),
            "yaw_amplitude_deg": _between(self.yaw_amplitude_deg, u[2]),
            "pitch_amplitude_deg": _between(self.pitch_amplitude_deg, u[3]),
        }
        p.update({k: fixed[k] for k in p if k in fixed})
        t = np.arange(ticks + 1) / tick_hz
        s = np.clip((t - ONSET_S) / FADE_S, 0.0, 1.0)
        fade = 0.5 - 0.5 * np.cos(np.pi * s)
        if p["kind"] == "sinusoid":
            phase = 2 * np.pi * p["frequency_hz"] * np.maximum(t - ONSET_S, 0.0)
            shapes = np.stack([np.sin(phase), np.sin(phase)])
        else:
            shapes = np.stack([_band_limited(t, components[a], self.low_hz, p["frequency_hz"]) for a in range(2)])
        amplitudes = np.array([p["yaw_amplitude_deg"], p["pitch_amplitude_deg"]])
        angles = amplitudes[:, None] * shapes * fade
        speeds = np.max(np.abs(np.diff(angles, axis=1)), axis=1) * tick_hz if ticks else np.zeros(2)
        scale = float(min([1.0, *(cap / v for cap, v in zip(MAX_SPEED_DEG_S, speeds) if v > 0)]))
        yaw, pitch = np.rint(angles * scale)
        commands = np.stack([yaw, pitch, pitch], axis=1).astype(np.int64)
        return Perturbation(commands=commands, speed_scale=scale, **p)


def _band_limited(t: np.ndarray, components: np.ndarray, low_hz: float, high_hz: float) -> np.ndarray:
    """The sum of sinusoids with frequencies in [low_hz, high_hz], amplitudes 1/f, peak 1."""
    low = min(low_hz, high_hz)
    freqs = low + components[:, 0] * (high_hz - low)
    tau = np.maximum(t - ONSET_S, 0.0)
    x = np.sum(np.sin(2 * np.pi * freqs[:, None] * tau + 2 * np.pi * components[:, 1:2]) / freqs[:, None], axis=0)
    peak = float(np.max(np.abs(x)))
    return x / peak if peak > 0 else x


def _between(bounds: tuple[float, float], u: float) -> float:
    lo, hi = bounds
    return float(lo + u * (hi - lo))
