"""What the camera sensor delivers: a rendered frame under one camera's optical settings.

MuJoCo renders every frame under one fixed lighting; this module turns such a frame into what the
iDS U3-3881LE behind the Varioptic liquid lens would deliver for given `OpticalSettings`, so that
the four optical DOF of the paper ("Mechanical Design") change the image as they do on the head:

- exposure time and gain scale the light linearly, relative to the reference (8 ms, 0 dB = the
  rendered frame as it is), in linear light; the pixels clip at full scale (8 bit, 255);
- white balance: per-channel digital gains after the ADC;
- sensor noise: shot noise (Gaussian approximation of Poisson, variance = signal in electrons)
  plus read noise, both amplified by the gain;
- defocus: the thin-lens blur circle for each pixel's depth, applied by blurring a few depth
  layers with Gaussians and blending them per pixel.

Modelling choices (all documented where made):

- Gamma: the frame is taken as display-encoded with a pure power law (`GAMMA` = 2.0, close to
  sRGB's effective 2.2); 2.0 because `cv2.sqrt` is about 8x cheaper than `cv2.pow` here. Pass
  `gamma=2.2` for the closer curve at that cost.
- Noise is per rendered pixel, as if each one were a native sensor pixel. A frame made by
  averaging k x k sensor pixels has k^2 less shot and read variance: model it with
  `full_well_e * k**2` and `read_noise_e * k`.
- Noise draws raw 64-bit words from the generator's bit generator and maps each byte through a
  256-entry table of normal quantiles (unit variance, tails cut at 2.9 sigma): about 6x cheaper
  than `Generator.standard_normal`, and as reproducible.
- Defocus: the disc of diameter c is replaced by a Gaussian of the same per-axis spread
  (sigma = c/4), convolved with the pixel footprint so that sub-pixel blurs still spread light
  across pixel edges. The depth range of the frame is cut into up to `max_layers` blur levels
  `blur_step_px` apart; each level blurs the whole frame once and every pixel blends the two
  levels that bracket its own blur; levels no pixel needs (a depth edge jumps over them) are
  skipped. It gathers, it does not scatter: a blurred background bleeds over a sharp foreground
  edge, a blurred foreground does not spread over the background.

Sources: sensor and lens geometry from `dijit_gym.camera_model` (iDS U3-3881LE datasheet:
3088 x 2076 pixels of 2.4 um; Varioptic C-S-25H0-096 datasheet: 9.6 mm). The f-number, full-well
capacity and read noise below are estimates, marked so; replace them when measured.
"""

from __future__ import annotations

import dataclasses
import math
import statistics

import cv2
import numpy as np

from dijit_gym.camera_model import FOCAL_LENGTH_MM, SENSOR_SIZE_MM
from dijit_gym.head import OpticalSettings

# The rendered frame is, by definition, what the sensor gives at this exposure and gain.
REFERENCE_EXPOSURE_MS = 8.0  # head.OpticalSettings default
REFERENCE_GAIN_DB = 0.0
# Estimate: the Varioptic C-S-25H0-096's f-number was not at hand; F/2.8 gives a 3.4 mm aperture.
F_NUMBER = 2.8
# Estimates for a 2.4 um Sony IMX178-class pixel (the U3-3881LE's sensor): about 15 ke- full well,
# a few electrons of read noise at 0 dB. 0 dB gain is taken to map full well to full scale.
FULL_WELL_E = 15000.0
READ_NOISE_E = 2.5
GAMMA = 2.0  # modelling choice, see the module docstring
MIN_BLUR_PX = 0.3  # blur circles below this (rendered pixels) are left sharp: <3 % at an edge
BLUR_STEP_PX = 2.0  # spacing of the depth layers, in blur-circle diameter (rendered pixels)
MAX_LAYERS = 6
MIN_DEPTH_M = 0.01  # depths are clipped up to this before the lens formula


def exposure_scale(settings: OpticalSettings) -> float:
    """Linear brightness factor of exposure and gain relative to the reference (8 ms, 0 dB)."""
    return settings.exposure_ms / REFERENCE_EXPOSURE_MS * 10.0 ** ((settings.gain_db - REFERENCE_GAIN_DB) / 20.0)


def blur_circle_px(depth_m, focus_m: float, width_px: int, f_number: float = F_NUMBER):
    """Thin-lens blur circle diameter, in pixels of an image `width_px` wide.

    c = A * f / (S - f) * |d - S| / d on the sensor, with A = f / N; the image spans the full
    sensor width (7.41 mm). Accepts a scalar or an array of depths (metres along the optical axis).
    """
    f = FOCAL_LENGTH_MM
    s = float(focus_m) * 1000.0
    d = np.maximum(np.asarray(depth_m, dtype=np.float64), MIN_DEPTH_M) * 1000.0
    c_mm = (f / f_number) * f / (s - f) * np.abs(d - s) / d
    c_px = c_mm / SENSOR_SIZE_MM[0] * width_px
    return float(c_px) if c_px.ndim == 0 else c_px


@dataclasses.dataclass(frozen=True)
class _Plan:
    """Everything about one OpticalSettings that does not depend on the frame."""

    identity: bool  # exposure, gain and white balance are the reference
    decode: np.ndarray  # (256,) float32: code -> linear light, times exposure_scale
    gains: tuple  # per-channel gain * white balance, as a cv2 scalar
    unit_gains: bool  # every gain is exactly 1: multiplying by them changes no bit, so it is skipped
    ceiling: tuple  # per-channel clip after gains: the ADC clips before white balance
    clip_below_one: bool  # some channel's ceiling is under full scale (white balance < 1)
    lut8: np.ndarray  # (1, 256, 3) uint8: the whole noise-free, blur-free mapping


class SensorModel:
    """Turns rendered RGB frames of one size into sensor images. Reuses scratch buffers, so one
    instance is not for concurrent use; every returned image is a fresh array (or, on the
    reference fast path, the input itself)."""

    def __init__(
        self,
        width: int,
        height: int,
        noise: bool = True,
        *,
        f_number: float = F_NUMBER,
        full_well_e: float = FULL_WELL_E,
        read_noise_e: float = READ_NOISE_E,
        gamma: float = GAMMA,
        min_blur_px: float = MIN_BLUR_PX,
        blur_step_px: float = BLUR_STEP_PX,
        max_layers: int = MAX_LAYERS,
    ):
        if width < 1 or height < 1:
            raise ValueError(f"image size must be positive, got {width}x{height}")
        if not (f_number > 0 and full_well_e > 0 and read_noise_e >= 0 and gamma > 0):
            raise ValueError("f_number, full_well_e and gamma must be positive, read_noise_e >= 0")
        if not (min_blur_px > 0 and blur_step_px > 0 and max_layers >= 2):
            raise ValueError("min_blur_px and blur_step_px must be positive, max_layers >= 2")
        self.width, self.height, self.noise = int(width), int(height), bool(noise)
        self.f_number, self.gamma = float(f_number), float(gamma)
        self.full_well_e, self.read_noise_e = float(full_well_e), float(read_noise_e)
        self.min_blur_px, self.blur_step_px = float(min_blur_px), float(blur_step_px)
        self.max_layers = int(max_layers)
        shape3, shape1 = (self.height, self.width, 3), (self.height, self.width)
        self._lin = np.empty(shape3, np.float32)
        self._acc = np.empty(shape3, np.float32)
        self._layer = np.empty(shape3, np.float32)
        self._layer2 = np.empty(shape3, np.float32)
        self._noise = np.empty(shape3, np.float32)
        self._pos = np.empty(shape1, np.float32)
        self._w_new = np.empty(shape1, np.float32)
        self._w_old = np.empty(shape1, np.float32)
        self._n_words = (self.height * self.width * 3 + 7) // 8
        self._plans: dict[tuple, _Plan] = {}

    # ---- public -----------------------------------------------------------------------------
    def apply(
        self,
        rgb: np.ndarray,
        depth: np.ndarray | None,
        settings: OpticalSettings,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """The sensor image (HxWx3 uint8) for a rendered frame and its depth (HxW metres, or None
        for no defocus). `rng` is needed when noise is on. With noise off, the reference exposure,
        gain and white balance and no visible defocus, returns `rgb` itself (no copy)."""
        rgb, depth = self._check(rgb, depth)
        plan = self._plan(settings)
        levels = None if depth is None else self._blur_levels(depth, settings.focus_m)
        if not self.noise and levels is None:
            return rgb if plan.identity else cv2.LUT(rgb, plan.lut8)
        if self.noise and rng is None:
            raise ValueError("noise is on: pass a numpy Generator as rng")
        lin = cv2.LUT(rgb, plan.decode, dst=self._lin)
        if levels is not None:
            lin = self._defocus(lin, depth, settings.focus_m, levels)
        if self.noise:
            self._add_noise(lin, rng)
        if not plan.unit_gains:
            cv2.multiply(lin, plan.gains, dst=lin)
        if self.noise:  # only noise goes below zero
            cv2.max(lin, 0.0, dst=lin)
        if plan.clip_below_one:  # otherwise the 8-bit conversion saturates at 1 by itself
            cv2.min(lin, plan.ceiling, dst=lin)
        if self.gamma == 2.0:
            cv2.sqrt(lin, dst=lin)
        else:
            cv2.pow(lin, 1.0 / self.gamma, dst=lin)
        return cv2.convertScaleAbs(lin, alpha=255.0)

    def max_blur_px(self, depth: np.ndarray, focus_m: float) -> float:
        """The largest blur circle (rendered pixels) over a depth map."""
        lo, hi = self._depth_range(np.ascontiguousarray(depth, dtype=np.float32))
        return max(self._blur(lo, focus_m), self._blur(hi, focus_m))

    # ---- settings -> lookup tables ----------------------------------------------------------
    def _plan(self, settings: OpticalSettings) -> _Plan:
        key = (settings.exposure_ms, settings.gain_db, settings.white_balance)  # focus: not here
        plan = self._plans.get(key)
        if plan is None:
            if len(self._plans) >= 16:
                self._plans.clear()
            plan = self._plans[key] = self._make_plan(settings)
        return plan

    def _make_plan(self, settings: OpticalSettings) -> _Plan:
        t = settings.exposure_ms / REFERENCE_EXPOSURE_MS
        g = 10.0 ** ((settings.gain_db - REFERENCE_GAIN_DB) / 20.0)
        wb = np.array(settings.white_balance, dtype=np.float64)
        decode = (np.arange(256) / 255.0) ** self.gamma * t
        ceiling = np.minimum(wb, 1.0)
        lin = np.clip(decode[:, None] * (g * wb)[None, :], 0.0, ceiling[None, :])
        lut8 = np.rint(255.0 * lin ** (1.0 / self.gamma)).astype(np.uint8)[None]
        return _Plan(
            identity=bool(t * g == 1.0 and np.all(wb == 1.0)),
            decode=decode.astype(np.float32),
            gains=(*(g * wb), 0.0),
            unit_gains=bool(np.all(g * wb == 1.0)),
            ceiling=(*ceiling, 0.0),
            clip_below_one=bool(np.any(ceiling < 1.0)),
            lut8=np.ascontiguousarray(lut8),
        )

    # ---- noise ------------------------------------------------------------------------------
    def _add_noise(self, lin: np.ndarray, rng: np.random.Generator) -> None:
        """Shot + read noise in place; `lin` is signal as a fraction of full well."""
        words = rng.bit_generator.random_raw(self._n_words)
        codes = words.view(np.uint8)[: lin.size].reshape(lin.shape)
        noise = cv2.LUT(codes, _NORMAL_CODES, dst=self._noise)
        # variance (in full wells^2) = signal / full_well + (read / full_well)^2
        sigma = cv2.addWeighted(
            lin,
            1.0 / self.full_well_e,
            lin,
            0.0,
            (self.read_noise_e / self.full_well_e) ** 2,
            dst=self._acc if lin is not self._acc else self._layer,
        )
        cv2.sqrt(sigma, dst=sigma)
        cv2.multiply(sigma, noise, dst=sigma)
        cv2.add(lin, sigma, dst=lin)

    # ---- defocus ----------------------------------------------------------------------------
    def _blur(self, depth_m: float, focus_m: float) -> float:
        """`blur_circle_px` for one depth, without numpy's per-call overhead."""
        f, s, d = FOCAL_LENGTH_MM, focus_m * 1000.0, max(depth_m, MIN_DEPTH_M) * 1000.0
        return (f / self.f_number) * f / (s - f) * abs(d - s) / d / SENSOR_SIZE_MM[0] * self.width

    @staticmethod
    def _depth_range(depth: np.ndarray) -> tuple[float, float]:
        lo, hi, _, _ = cv2.minMaxLoc(depth)
        return max(lo, MIN_DEPTH_M), max(hi, MIN_DEPTH_M)

    def _blur_levels(self, depth: np.ndarray, focus_m: float) -> np.ndarray | None:
        """Blur-circle diameters of the layers, or None when nothing would visibly blur."""
        lo, hi = self._depth_range(depth)
        c_lo, c_hi = sorted((self._blur(lo, focus_m), self._blur(hi, focus_m)))
        if lo <= focus_m <= hi:
            c_lo = 0.0
        if c_hi < self.min_blur_px:
            return None
        n = min(self.max_layers, 1 + math.ceil((c_hi - c_lo) / self.blur_step_px))
        return np.linspace(c_lo, c_hi, n)

    def _defocus(self, lin, depth, focus_m, levels) -> np.ndarray:
        """Per-pixel blur: each pixel blends the two layers whose blur brackets its own."""
        if len(levels) == 1:  # one depth everywhere: one blur
            return _blur_image(lin, levels[0] / 4.0, self._acc)
        f, s = FOCAL_LENGTH_MM, focus_m * 1000.0
        k = (f / self.f_number) * f / (s - f) / SENSOR_SIZE_MM[0] * self.width  # c = k |1 - S/d|
        step = levels[1] - levels[0]
        pos = self._pos  # the pixel's blur as a fractional layer index
        cv2.max(depth, MIN_DEPTH_M, dst=pos)
        cv2.divide(focus_m, pos, dst=pos)
        cv2.absdiff(pos, 1.0, dst=pos)
        cv2.addWeighted(pos, k / step, pos, 0.0, -levels[0] / step, dst=pos)

        # Each layer is blurred from the sharp frame, into one of two buffers in turn, so that
        # the previous layer survives until it has been blended. Layers that no pixel needs
        # (depth edges jump over them) are skipped: the blend then spans the gap, exactly where
        # no pixel lies in it and as a linear interpolation where the sampling missed one.
        acc, spare, previous, prev_i = self._acc, (self._layer, self._layer2), lin, 0
        for n, i in enumerate(self._needed_levels(pos, len(levels))):
            c = levels[i]
            current = lin if c < self.min_blur_px else _blur_image(lin, c / 4.0, spare[n % 2])
            if n > 0:
                # weights of the layers so far and of this one: they add up to 1 everywhere
                w_new, w_old = self._w_new, self._w_old
                cv2.addWeighted(pos, 1.0 / (i - prev_i), pos, 0.0, -prev_i / (i - prev_i), dst=w_new)
                np.clip(w_new, 0.0, 1.0, out=w_new)
                cv2.subtract(1.0, w_new, dst=w_old)
                cv2.blendLinear(previous if n == 1 else acc, current, w_old, w_new, dst=acc)
            previous, prev_i = current, i
        return acc

    @staticmethod
    def _needed_levels(pos: np.ndarray, n: int) -> list[int]:
        """The first and last level, and those that a pixel's blur lies next to. A pixel on a
        level (within 1e-3, which absorbs float rounding) needs only that one, one between two
        levels needs both. Decided on 1 pixel in 16: a level missed this way is interpolated."""
        if n <= 2:
            return list(range(n))
        sample = np.clip(pos[::4, ::4], 0, n - 1).ravel()
        nearest = np.rint(sample)
        on_level = np.abs(sample - nearest) < 1e-3
        below = np.floor(sample[~on_level]).astype(np.intp)
        needed = np.zeros(n, bool)
        needed[[0, n - 1]] = True
        needed[nearest[on_level].astype(np.intp)] = True
        needed[below] = True
        needed[np.minimum(below + 1, n - 1)] = True
        return np.flatnonzero(needed).tolist()

    # ---- checks -----------------------------------------------------------------------------
    def _check(self, rgb, depth) -> tuple[np.ndarray, np.ndarray | None]:
        """Validate shapes and dtypes; OpenCV needs C-contiguous arrays (copied only if not)."""
        shape = (self.height, self.width, 3)
        if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8 or rgb.shape != shape:
            got = getattr(rgb, "shape", None), getattr(rgb, "dtype", type(rgb).__name__)
            raise ValueError(f"rgb must be a uint8 array of shape {shape}, got {got}")
        if depth is not None and (
            not isinstance(depth, np.ndarray) or depth.dtype != np.float32 or depth.shape != shape[:2]
        ):
            got = getattr(depth, "shape", None), getattr(depth, "dtype", type(depth).__name__)
            raise ValueError(f"depth must be a float32 array of shape {shape[:2]} or None, got {got}")
        rgb = np.ascontiguousarray(rgb)
        return rgb, (None if depth is None else np.ascontiguousarray(depth))


def _blur_image(src: np.ndarray, sigma: float, dst: np.ndarray) -> np.ndarray:
    """Blur a pixelated image by a Gaussian of `sigma` pixels (separable, mirrored borders)."""
    k = _pixel_kernel(sigma)
    return cv2.sepFilter2D(src, -1, k, k, dst=dst, borderType=cv2.BORDER_REFLECT)


def _pixel_kernel(sigma: float) -> np.ndarray:
    """1-D kernel of a Gaussian acting on a pixelated image: the Gaussian convolved with the
    triangle that two unit pixel boxes make (one for the source pixel, one for the receiving
    one), sampled at whole pixels. Unlike a sampled Gaussian it spreads light for sub-pixel
    sigma too, and tends to [0, 1, 0] as sigma goes to 0."""
    half = math.ceil(3.0 * sigma) + 1

    def ramp(x):  # the Gaussian convolved with max(x, 0)
        return x * 0.5 * (1.0 + math.erf(x / (sigma * math.sqrt(2.0)))) + sigma * math.exp(
            -0.5 * (x / sigma) ** 2
        ) / math.sqrt(2.0 * math.pi)

    r = [ramp(x) for x in range(-half - 1, half + 2)]
    k = np.array([r[i + 2] - 2.0 * r[i + 1] + r[i] for i in range(2 * half + 1)])
    keep = np.flatnonzero(k > 1e-3)  # taps under 1e-3 of the light: cut, then renormalise
    trim = min(keep[0], len(k) - 1 - keep[-1])
    k = k[trim : len(k) - trim]
    return (k / k.sum()).astype(np.float32)[:, None]


def _normal_codes() -> np.ndarray:
    """256 normal quantiles at (k + 1/2) / 256, rescaled to unit variance: byte -> N(0, 1)."""
    dist = statistics.NormalDist()
    z = np.array([dist.inv_cdf((k + 0.5) / 256) for k in range(256)])
    return (z / np.sqrt(np.mean(z**2))).astype(np.float32)


_NORMAL_CODES = _normal_codes()
