"""The paper's evaluation protocol, run on `Dijit/Fixation-v3` with any `predict()` policy.

Paper, "Experimental Results": 175 binocular trials, 91 starting from home and 84 from where the
last saccade ended; targets placed so that 58 % of amplitudes are below 6 deg, 27 % in 6-12 deg
and 15 % above 12 deg; the error of each eye after the primary saccade, and after a corrective
saccade made only where the primary error exceeded 1 deg. Repeatability: 10 target positions x
10 saccades from home.

The harness drives the env through reset options, step and info, and the policy only through
`predict(obs, state, episode_start, deterministic)`, so PPO agents are scored exactly like the
baselines. Beyond the Gymnasium API it reads `env.unwrapped.head` (intrinsics, and
`locate_target()` in pixel modes; the scene's ground truth where a detection failed) and
`corrective_threshold_deg`. Records are plain dicts (see `stats`), so the statistics are pure and
testable.

Detection (`ProtocolConfig.detector`): the simulated head reports the target either by projecting
its true position (plus 0.1 px noise; fast, and it never fails while the target is in the image)
or by detecting the ArUco marker in the rendered frames with OpenCV, as the paper does on the real
head, which can fail (blur, exposure, a marker cut by the image border). An eye's target is
*lost* in a trial when the detector missed it while it was in that eye's image: at the start (the
policy has nothing to aim at), after the primary saccade or after the corrective one (the error
could not be measured as on the real head; in pixels mode the policy sees images, not a
detector, so only the landings count). Such a trial is kept in the records with the stage it
was lost at (`lost`), counted in that eye's `n_lost` and left out of that eye's statistics; its
error is never replaced by a made-up number. A target that really left the image is no detector
failure: it is a miss, charged its true angle as before. A head with no ground truth (a real head)
cannot tell the two apart, so there every missed detection is lost. The error itself is the env's
(`info`): from the detected pixel where the target was found, its true projection where not.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from dijit_gym.camera_model import angle_from_center
from dijit_gym.envs import targets
from dijit_gym.head import CAMERAS, simulation_access
from dijit_gym.tasks.fixation import TargetOutsideBin

# The paper's bins (envs/targets.py), with no target closer than 0.3 deg to the image centre.
PAPER_BINS_DEG = ((0.3, targets.PAPER_BINS_DEG[0][1]),) + targets.PAPER_BINS_DEG[1:]
PAPER_BIN_SHARES = targets.PAPER_BIN_PROBS
# How the simulated head reports the target (SimHead's target_detector): see the module docstring.
DETECTORS = ("projection", "aruco")
# The stages a trial's target can be lost at: the values of a record's `lost`.
START, PRIMARY, CORRECTIVE = "start", "primary", "corrective"


@dataclasses.dataclass(frozen=True)
class ProtocolConfig:
    """How many trials of which kind, and where targets go. Defaults: the paper's protocol."""

    n_home: int = 91
    n_previous: int = 84
    bins_deg: tuple[tuple[float, float], ...] = PAPER_BINS_DEG
    bin_shares: tuple[float, ...] = PAPER_BIN_SHARES
    depth_m: tuple[float, float] = (0.45, 1.5)  # the protocol's target depths (estimate: the paper gives none)
    repeat_positions: int = 10
    repeats: int = 10
    # The paper's repeatability targets averaged 11.67 / 11.25 deg from home.
    repeat_amplitude_deg: tuple[float, float] = (6.0, 17.0)
    seed: int = 0
    max_steps: int = 2  # primary + corrective
    placement_retries: int = 60
    # "aruco" (OpenCV on the rendered frames, as on the real head) or "projection" (ground truth
    # plus noise: fast, never fails; the default of twin version 0).
    detector: str = "aruco"

    def __post_init__(self):
        if self.detector not in DETECTORS:
            raise ValueError(f"detector must be one of {', '.join(DETECTORS)}, got {self.detector!r}")
        if self.n_home < 1 or self.n_previous < 0:
            raise ValueError(
                f"need n_home >= 1 (the first trial starts from home) and n_previous >= 0, "
                f"got {self.n_home}, {self.n_previous}"
            )
        if len(self.bins_deg) != len(self.bin_shares) or not np.isclose(sum(self.bin_shares), 1.0):
            raise ValueError(f"bin_shares must match bins_deg and sum to 1, got {self.bin_shares}")
        if self.repeat_positions < 0 or self.repeats < 0 or (self.repeat_positions > 0) != (self.repeats > 0):
            raise ValueError("repeat_positions and repeats must both be positive, or both 0 (no repeatability)")
        if not 0.2 <= self.depth_m[0] <= self.depth_m[1]:
            raise ValueError(f"depth_m must be (near, far) metres, got {self.depth_m}")

    @property
    def n_trials(self) -> int:
        return self.n_home + self.n_previous


def bin_counts(n: int, shares) -> list[int]:
    """Whole trial counts per bin closest to the shares (largest remainder), summing to n."""
    exact = np.asarray(shares, dtype=np.float64) * n
    counts = np.floor(exact).astype(int)
    order = np.argsort(-(exact - counts), kind="stable")
    counts[order[: n - counts.sum()]] += 1
    return counts.tolist()


def plan_trials(config: ProtocolConfig) -> list[dict]:
    """The trial list: start kind, target amplitude (deg, from the cyclopean gaze), direction, depth.

    The first trial starts from home (there is no previous fixation yet); the rest are shuffled.
    """
    rng = np.random.default_rng([config.seed, 175])
    n = config.n_trials
    bins = np.repeat(np.arange(len(config.bins_deg)), bin_counts(n, config.bin_shares))
    rng.shuffle(bins)
    starts = ["home"] + list(rng.permutation(["home"] * (config.n_home - 1) + ["previous"] * config.n_previous))
    plan = []
    for i in range(n):
        lo, hi = config.bins_deg[bins[i]]
        plan.append(
            {
                "index": i,
                "start": str(starts[i]),
                "bin": int(bins[i]),
                "amplitude_deg": float(rng.uniform(lo, hi)),
                "direction_deg": float(rng.uniform(0.0, 360.0)),
                "depth_m": float(rng.uniform(*config.depth_m)),
            }
        )
    return plan


def plan_repeatability(config: ProtocolConfig) -> list[dict]:
    """The fixed target positions (as amplitude/direction/depth from home) of the repeatability test."""
    rng = np.random.default_rng([config.seed, 100])
    return [
        {
            "amplitude_deg": float(rng.uniform(*config.repeat_amplitude_deg)),
            "direction_deg": float(rng.uniform(0.0, 360.0)),
            "depth_m": float(rng.uniform(*config.depth_m)),
        }
        for _ in range(config.repeat_positions)
    ]


# ---- running -----------------------------------------------------------------------------------


class _Timer:
    def __init__(self):
        self.ms: list[float] = []


def place_target(env, start: str, target: dict, rng: np.random.Generator, config: ProtocolConfig, bin_index=None):
    """Reset with this target; returns (obs, info, target used). Also used by training's evaluation.

    With a bin, the target must land in that amplitude bin for both eyes (the paper's shares are
    per camera; the env places targets by their angle from the cyclopean gaze, which parallax
    and vergence turn into different per-eye amplitudes). Where the env cannot place a target
    (not in view of both eyes) or it misses the bin, try other directions, then other depths
    and amplitudes of the bin, and in the last third of the tries start from home instead of
    the previous fixation (the record keeps the start the env reports). If no try fits the bin,
    the last placed target is used: the records hold the amplitudes it really had.
    """
    target, retries, last, placed = dict(target), config.placement_retries, None, None
    placed_options, reset_failed, outside_bin = None, False, None
    for attempt in range(retries + 1):
        options = {"start": start, "target": dict(target)}
        try:
            if bin_index is not None and "position" not in target:
                # the env refuses a target outside the bin before capturing and detecting it
                options["target"]["amplitude_bin_deg"] = _bin_bounds(bin_index, config)
            obs, info = env.reset(options=options)
            placed, placed_options, reset_failed = (obs, info, dict(target)), options, False
            if bin_index is None or _in_bin(info, bin_index, config):
                return placed
        except TargetOutsideBin:  # placed, but outside the bin: kept in case no try fits it
            outside_bin, reset_failed = {"start": start, "target": dict(target)}, True
        except ValueError as exc:  # no such position in view of both cameras
            last, reset_failed = exc, True
        if "position" in target:
            break
        target["direction_deg"] = float(rng.uniform(0.0, 360.0))
        if attempt >= retries // 3:
            target["depth_m"] = float(rng.uniform(*config.depth_m))
            if bin_index is not None:
                target["amplitude_deg"] = float(rng.uniform(*config.bins_deg[bin_index]))
        if attempt >= 2 * retries // 3:
            start = "home"
    if placed is None and outside_bin is not None:  # no try fit the bin: the last placed target, as it is
        obs, info = env.reset(options=outside_bin)
        return obs, info, outside_bin["target"]
    if placed is not None:
        if reset_failed:  # the env needs a reset after the failed try: place the last fitting target again
            obs, info = env.reset(options=placed_options)
            placed = (obs, info, placed[2])
        return placed
    raise RuntimeError(f"could not place a target like {target} after {retries + 1} tries: {last}")


def _bin_bounds(bin_index: int, config: ProtocolConfig) -> tuple[float, float]:
    """The amplitude bin (deg) both eyes' targets must fall in; the top bin reaches to 20 deg at least."""
    lo, hi = config.bins_deg[bin_index]
    if bin_index == len(config.bins_deg) - 1:
        hi = max(hi, 20.0)
    return float(lo), float(hi)


def _in_bin(info: dict, bin_index: int, config: ProtocolConfig) -> bool:
    """Both eyes' amplitudes (reset info) inside the bin; the top bin reaches to 20 deg at least."""
    amplitudes = info.get("amplitude_deg")
    if not isinstance(amplitudes, dict):
        return True  # an env that does not report them: take the target as placed
    lo, hi = _bin_bounds(bin_index, config)
    return all(lo <= float(a) < hi for a in amplitudes.values())


def check_detector(env, config: ProtocolConfig) -> None:
    """ValueError unless a simulated head detects the target as `config.detector` says (a hardware
    head detects with its own camera source: ArUco in the images of real cameras)."""
    from dijit_gym.sim.sim_head import SimHead

    head = env.unwrapped.head
    if isinstance(head, SimHead) and head.target_detector != config.detector:
        raise ValueError(
            f"the protocol asks for the {config.detector!r} detector, this env's head uses "
            f"{head.target_detector!r}; make the env with head_kwargs={{'target_detector': {config.detector!r}}} "
            "(evaluate() does)"
        )


def lost_eyes(env, detected: dict) -> dict:
    """Per eye, whether the detector missed a target that was in that eye's image (see the module
    docstring); without ground truth (a real head) every miss counts."""
    out = dict.fromkeys(CAMERAS, False)
    missed = [cam for cam in CAMERAS if not detected[cam]]
    if not missed:
        return out  # the common case: no ground truth is touched
    access = simulation_access(env.unwrapped.head)  # as the env finds it (also behind the emulator)
    for cam in missed:
        if access is None:
            out[cam] = True
            continue
        sim = access.head
        pixel = sim.project(cam, access.target_position)
        out[cam] = pixel is not None and sim.true_intrinsics(cam).in_image(pixel, margin=2)
    return out


def _detected_in_obs(obs) -> dict | None:
    """Per eye, whether the observation reports the target (features modes); None in pixels mode,
    where the policy sees images and no detector."""
    if not isinstance(obs, dict) or "target_visible" not in obs:
        return None
    seen = np.asarray(obs["target_visible"], dtype=np.float64).reshape(-1)
    return {cam: bool(seen[e] > 0.5) for e, cam in enumerate(CAMERAS)}


def _episode(env, policy, obs, timer: _Timer, max_steps: int):
    """One trial: the primary saccade, then the corrective one if the env asks for it. Also, per
    step, which eyes lost the target on landing (`lost_eyes`)."""
    state, episode_start = None, np.ones(1, dtype=bool)
    infos, observations, lost = [], [], []
    for _ in range(max_steps):
        t0 = time.perf_counter()
        action, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        timer.ms.append((time.perf_counter() - t0) * 1e3)
        obs, _reward, terminated, truncated, info = env.step(action)
        infos.append(info)
        observations.append(obs)
        lost.append(lost_eyes(env, {cam: not info.get(f"{cam}_target_lost", False) for cam in CAMERAS}))
        episode_start = np.zeros(1, dtype=bool)
        if terminated or truncated:
            break
    return infos, observations, lost


def _lost_stage(cam: str, at_start: dict | None, on_landing: list[dict]) -> str | None:
    """The first stage at which `cam` lost the target, or None."""
    if at_start is not None and at_start[cam]:
        return START
    for stage, lost in zip((PRIMARY, CORRECTIVE), on_landing):
        if lost[cam]:
            return stage
    return None


def _eye_record(cam: str, primary: dict, final: dict, corrected: bool, lost: str | None) -> dict:
    return {
        "amplitude_deg": float(primary[f"{cam}_amplitude_deg"]),
        "primary_deg": float(primary[f"{cam}_error_deg"]),
        "primary_h_deg": float(primary[f"{cam}_error_h_deg"]),
        "primary_v_deg": float(primary[f"{cam}_error_v_deg"]),
        "corrective_deg": float(final[f"{cam}_error_deg"]),
        "corrective_h_deg": float(final[f"{cam}_error_h_deg"]),
        "corrective_v_deg": float(final[f"{cam}_error_v_deg"]),
        "corrected": bool(corrected),
        "target_lost": bool(final.get(f"{cam}_target_lost", False)),  # not detected after the last saccade
        "lost": lost,  # None, or the stage the detector lost an in-view target at: left out of the statistics
    }


def run_trials(env, policy, config: ProtocolConfig | None = None, *, progress: bool = False, timer=None) -> list[dict]:
    """The 175 trials (or config's number); one record per trial."""
    from tqdm.auto import tqdm

    config = config or ProtocolConfig()
    check_detector(env, config)
    threshold = float(getattr(env.unwrapped, "corrective_threshold_deg", 1.0))
    rng = np.random.default_rng([config.seed, 7])
    timer = timer or _Timer()
    records = []
    # Seed once with a plain reset (it cannot fail; Gymnasium's checker wrapper breaks when the first
    # reset raises), then every trial continues from the last: the "previous" starts need that.
    env.reset(seed=config.seed)
    for spec in tqdm(plan_trials(config), desc="trials", unit="trial", disable=not progress):
        target = {key: spec[key] for key in ("amplitude_deg", "direction_deg", "depth_m")}
        obs, info, used = place_target(env, spec["start"], target, rng, config, spec["bin"])
        detected = _detected_in_obs(obs)
        at_start = None if detected is None else lost_eyes(env, detected)
        infos, _, on_landing = _episode(env, policy, obs, timer, config.max_steps)
        primary, final = infos[0], infos[-1]
        rec = {
            "index": spec["index"],
            "start": info.get("start", spec["start"]),
            "steps": len(infos),
            "bin": spec["bin"],  # the planned amplitude bin (index into config.bins_deg)
            "target": used,
        }
        for cam in CAMERAS:
            corrected = len(infos) > 1 and primary[f"{cam}_error_deg"] > threshold
            rec[cam] = _eye_record(cam, primary, final, corrected, _lost_stage(cam, at_start, on_landing))
        records.append(rec)
    return records


def signed_angles(intrinsics, pixel) -> tuple[float, float]:
    """Horizontal and vertical angle of a pixel from the image centre, signed (+ right, + down)."""
    err = angle_from_center(intrinsics, pixel)
    du, dv = np.asarray(pixel, dtype=np.float64) - intrinsics.center
    return float(np.copysign(err.horizontal_deg, du)), float(np.copysign(err.vertical_deg, dv))


def _target_pixels(env, obs) -> dict:
    """The target pixel per eye from the observation, or from the head's detector in pixel modes."""
    if isinstance(obs, dict) and "target_px" in obs:
        px = np.asarray(obs["target_px"], dtype=np.float64)
        seen = np.asarray(obs.get("target_visible", np.ones(2)), dtype=np.float64)
        return {cam: (px[e] if seen[e] > 0.5 else None) for e, cam in enumerate(CAMERAS)}
    return env.unwrapped.head.locate_target()


def run_repeatability(
    env, policy, config: ProtocolConfig | None = None, *, progress: bool = False, timer=None
) -> list[dict]:
    """10 positions x 10 primary saccades from home; signed eccentricities and landing errors."""
    from tqdm.auto import tqdm

    config = config or ProtocolConfig()
    check_detector(env, config)
    if config.repeat_positions == 0:
        return []
    rng = np.random.default_rng([config.seed, 10])
    timer = timer or _Timer()
    head = env.unwrapped.head
    intrinsics = {cam: head.intrinsics(cam) for cam in CAMERAS}
    env.reset(seed=config.seed)  # independent of whatever ran before
    records = []
    total = config.repeat_positions * config.repeats
    with tqdm(total=total, desc="repeatability", unit="saccade", disable=not progress) as bar:
        for p, spec in enumerate(plan_repeatability(config)):
            target = spec
            for r in range(config.repeats):
                obs, _info, target = place_target(env, "home", target, rng, config)
                home_px = _target_pixels(env, obs)
                at_home = lost_eyes(env, {cam: home_px[cam] is not None for cam in CAMERAS})
                infos, observations, _ = _episode(env, policy, obs, timer, 1)
                landing_px = _target_pixels(env, observations[0])
                on_landing = lost_eyes(env, {cam: landing_px[cam] is not None for cam in CAMERAS})
                info = infos[0]
                position = info.get("ground_truth", {}).get("target_position")
                if r == 0 and position is not None:
                    target = {"position": [float(x) for x in position]}  # the same place every repeat
                rec = {"position": p, "repeat": r}
                for cam in CAMERAS:
                    hh, hv = signed_angles(intrinsics[cam], home_px[cam]) if home_px[cam] is not None else (np.nan,) * 2
                    lh, lv = (
                        signed_angles(intrinsics[cam], landing_px[cam])
                        if landing_px[cam] is not None
                        else (np.nan,) * 2
                    )
                    rec[cam] = {
                        "amplitude_deg": float(info[f"{cam}_amplitude_deg"]),
                        "error_deg": float(info[f"{cam}_error_deg"]),
                        "home_h_deg": hh,
                        "home_v_deg": hv,
                        "error_h_deg": lh,
                        "error_v_deg": lv,
                        "lost": _lost_stage(cam, at_home, [on_landing]),
                    }
                records.append(rec)
                bar.update(1)
    return records


@dataclasses.dataclass
class ProtocolResult:
    trials: list[dict]
    repeatability: list[dict]
    predict_ms: list[float]
    wall_s: float


def run_protocol(env, policy, config: ProtocolConfig | None = None, *, progress: bool = False) -> ProtocolResult:
    """Trials, then repeatability, on one env; deterministic for a fixed config.seed."""
    config = config or ProtocolConfig()
    timer = _Timer()
    t0 = time.perf_counter()
    trials = run_trials(env, policy, config, progress=progress, timer=timer)
    rep = run_repeatability(env, policy, config, progress=progress, timer=timer)
    return ProtocolResult(trials, rep, timer.ms, time.perf_counter() - t0)
