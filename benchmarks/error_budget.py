"""Where the homography controller's error comes from: the protocol on variants of one build.

Each variant switches servo imperfections off or on (deadband, backlash, potentiometer
repeatability); the linkage and optics deviations stay. With `--load`, the build first gets the
settings of shape_targets.py's "best" variant (load effects, off in every build today, with the
scatter and play meant to go with them), and the variants switch the load effects off, all and
each in turn. Prints JSON: mean primary and corrective error per eye.
Usage: python benchmarks/error_budget.py [BUILD_SEED] [--load] (about 10 s a variant: each calibrates).
"""

import argparse
import dataclasses
import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from shape_targets import VARIANTS, apply_settings, fresh_calibration_cache  # noqa: E402  (beside this script)

from dijit_gym.evaluation.evaluate import evaluate  # noqa: E402
from dijit_gym.head import N_MOTORS  # noqa: E402
from dijit_gym.sim.build import LOAD_EFFECT_RANGES, BuildParams  # noqa: E402

SOURCES = ("deadband_deg", "backlash_deg", "repeatability_deg")


def variant(build: BuildParams, keep: tuple[str, ...]) -> BuildParams:
    off = {name: (0.0,) * N_MOTORS for name in SOURCES if name not in keep}
    label = "+".join(k.removesuffix("_deg") for k in keep) or "none"
    return dataclasses.replace(build, name=f"{build.name}-{label}", **off)


def without_load_effect(build: BuildParams, effect: str) -> BuildParams:
    """`build` with one load effect (a BuildParams field of LOAD_EFFECT_RANGES) switched off."""
    return dataclasses.replace(build, name=f"{build.name}-no-{effect}", **{effect: (0.0,) * N_MOTORS})


def _plans(base: BuildParams, load: bool) -> list[tuple[str, BuildParams]]:
    if not load:
        keeps = [(), ("deadband_deg",), ("backlash_deg",), ("repeatability_deg",), SOURCES]
        return [("+".join(keep) or "no servo imperfections", variant(base, keep)) for keep in keeps]
    loaded = apply_settings(base, VARIANTS["best"], "best")
    on = [e for e in LOAD_EFFECT_RANGES if any(getattr(loaded, e))]
    none = dataclasses.replace(loaded, name=f"{loaded.name}-none", **{e: (0.0,) * N_MOTORS for e in on})
    plans = [("today's build", base), ("all load effects", loaded), ("no load effects", none)]
    return plans + [(f"all but {e}", without_load_effect(loaded, e)) for e in on]


def main(seed: int, load: bool = False) -> dict:
    out = {"build_seed": seed, "policy": "homography", "load_effects": load, "variants": {}}
    with fresh_calibration_cache() as tmp:
        for label, build in _plans(BuildParams.from_seed(seed), load):
            report, _ = evaluate("homography", build=build, out_dir=os.path.join(tmp, build.name), progress=False)
            eyes = report["eyes"]
            out["variants"][label] = {
                cam: {
                    "primary_mean_deg": eyes[cam]["primary"]["mean_deg"],
                    "corrective_mean_deg": eyes[cam]["corrective"]["mean_deg"],
                    "primary_bins_deg": {k: v["mean_deg"] for k, v in eyes[cam]["primary"]["bins"].items()},
                }
                for cam in ("left", "right")
            }
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seed", nargs="?", type=int, default=0, help="build seed (default 0)")
    parser.add_argument("--load", action="store_true", help="with the load effects on, each switched off in turn")
    args = parser.parse_args()
    print(json.dumps(main(args.seed, args.load), indent=2))
