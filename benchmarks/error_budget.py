"""Where the homography controller's error comes from: the protocol on variants of one build.

Each cause of error the twin models beside the build's geometry (lens distortion, the servos'
deadband, backlash and potentiometer repeatability, and the load effects: tilt preload, the
amplitude-proportional landing error, the potentiometer track error, static friction) is switched
on alone (`--all-but`: also off alone); the geometry deviations stay in every variant. Detection is the
ground-truth projection throughout, so the figures are the physical causes', and one more run
detects with ArUco as the protocol does by default. Prints JSON: per variant and eye, the mean
primary error, per amplitude bin, and the mean after the corrective saccade.

Usage: python benchmarks/error_budget.py [BUILD_SEED] [--causes NAME,...] [--all-but]
(about 20 s a variant here: each calibrates afresh; the default 11 variants: ~4 minutes).
"""

import argparse
import dataclasses
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

from shape_targets import fresh_calibration_cache  # noqa: E402  (beside this script)

from dijit_gym.camera_model import NO_DISTORTION  # noqa: E402
from dijit_gym.evaluation.evaluate import evaluate  # noqa: E402
from dijit_gym.evaluation.protocol import ProtocolConfig  # noqa: E402
from dijit_gym.head import N_MOTORS  # noqa: E402
from dijit_gym.sim.build import BuildParams  # noqa: E402

# Each cause: the BuildParams fields that carry it (the lens: every eye's distortion).
CAUSES = {
    "lens": (),
    "deadband": ("deadband_deg",),
    "backlash": ("backlash_deg",),
    "repeatability": ("repeatability_deg",),
    "preload": ("preload",),
    "overshoot": ("overshoot", "overshoot_cv"),
    "track": ("track_sd_deg",),
    "breakaway": ("breakaway_deg",),
}


def without(build: BuildParams, causes, label: str) -> BuildParams:
    """`build` with the given causes switched off, under a name of its own."""
    changes = {field: (0.0,) * N_MOTORS for cause in causes for field in CAUSES[cause]}
    if "lens" in causes:
        changes["eyes"] = {cam: dataclasses.replace(eye, distortion=NO_DISTORTION) for cam, eye in build.eyes.items()}
    return dataclasses.replace(build, name=f"{build.name}-{label}", **changes)


def plans(base: BuildParams, causes: tuple[str, ...], all_but: bool = False) -> list[tuple[str, BuildParams, str]]:
    """(label, build, detector) of every variant: none, each cause alone, all (and, with `all_but`,
    all but each)."""
    out = [("none", without(base, tuple(CAUSES), "none"), "projection")]
    for cause in causes:
        others = tuple(c for c in CAUSES if c != cause)
        out.append((f"{cause} alone", without(base, others, f"only-{cause}"), "projection"))
    out += [("all", base, "projection"), ("all, ArUco detection", base, "aruco")]
    if all_but:
        out += [(f"all but {cause}", without(base, (cause,), f"no-{cause}"), "projection") for cause in causes]
    return out


def main(seed: int, causes: tuple[str, ...] = tuple(CAUSES), all_but: bool = False) -> dict:
    out = {"build_seed": seed, "policy": "homography", "variants": {}}
    with fresh_calibration_cache() as tmp:
        for label, build, detector in plans(BuildParams.from_seed(seed), causes, all_but):
            config = ProtocolConfig(repeat_positions=0, repeats=0, detector=detector)
            where = os.path.join(tmp, f"{build.name}-{detector}")
            report, _ = evaluate("homography", build=build, out_dir=where, config=config, progress=False)
            eyes = report["eyes"]
            out["variants"][label] = {
                cam: {
                    "primary_mean_deg": eyes[cam]["primary"]["mean_deg"],
                    "primary_bins_deg": {k: v["mean_deg"] for k, v in eyes[cam]["primary"]["bins"].items()},
                    "corrective_mean_deg": eyes[cam]["corrective"]["mean_deg"],
                }
                for cam in ("left", "right")
            }
    return out


def _causes(text: str) -> tuple[str, ...]:
    names = tuple(n for n in text.split(",") if n)
    unknown = [n for n in names if n not in CAUSES]
    if unknown or not names:
        raise ValueError(f"--causes takes names among {', '.join(CAUSES)}, got {text!r}")
    return names


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seed", nargs="?", type=int, default=0, help="build seed (default 0)")
    parser.add_argument("--causes", default=",".join(CAUSES), help=f"which causes to vary: {', '.join(CAUSES)}")
    parser.add_argument("--all-but", action="store_true", help="also all causes but each one in turn")
    args = parser.parse_args()
    try:
        chosen = _causes(args.causes)
        if args.seed < 0:
            raise ValueError(f"BUILD_SEED must be a non-negative integer, got {args.seed}")
    except ValueError as exc:
        print(f"error_budget: {exc}", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(main(args.seed, chosen, args.all_but), indent=2))
