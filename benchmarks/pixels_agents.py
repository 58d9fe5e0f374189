"""The image-only agent beside the paper's controller: the pixels preset (`dijit train --agent
pixels`: both eye images and the motor values, no detector features) trained on build 0 for three
seeds, each scored on the paper's protocol at its checkpoints (every 50k saccades) and at the end;
one ablation per choice the preset makes; the homography calibrated on build 0 on the same trials;
the preset trained over builds 1-16 and scored on builds it never saw; and the learning curves
(docs/pixels_learning_curve.png).

figures.py's `pixels_ppo` section runs it; alone:
`MUJOCO_GL=egl python benchmarks/pixels_agents.py --work DIR [--out FILE]`.
A finished run folder in DIR whose config is the one asked for is scored again, not retrained.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the other benchmark scripts, importable by name

from agent_runs import (  # noqa: E402  (benchmarks/agent_runs.py)
    HELD_OUT_BUILDS,
    checkpoint_runs,
    monitor_curve,
    protocol_score,
    trained_run,
    write_json,
)

ROOT = Path(__file__).resolve().parent.parent
SEEDS = (0, 1, 2)
CHECKPOINT_FREQ = 50_000
TRIALS = (91, 84)  # the paper's protocol: from home, from the previous fixation
EYES = ("left", "right")
CURVE_PNG = ROOT / "docs" / "pixels_learning_curve.png"
# name -> (what the preset's config changes, as `dijit train --set` would): the preset without one
# of its choices, trained on seed 0
ABLATIONS = {
    # the preset before this one: `--set ppo.batch_size=64`
    "batch_64": {"ppo": {"batch_size": 64}},
    # the one before that, as run: `--set ppo.batch_size=256 --set checkpoint_freq=0`
    "batch_256": {"ppo": {"batch_size": 256}, "checkpoint_freq": 0},
}
ABLATION_LABELS = {"batch_64": "minibatches of 64", "batch_256": "minibatches of 256 (the first preset)"}


def ablation_order(ablations: dict) -> list[str]:
    """The ablations' names in ABLATION_LABELS' order (figures.json sorts its keys), then any others."""
    labelled = [n for n in ABLATION_LABELS if n in ablations]
    return labelled + sorted(set(ablations) - set(labelled))


def pixels_config(seed: int = 0, changes: dict | None = None, builds: str = "single"):
    """The pixels preset as `dijit train --agent pixels [--builds B] --set seed=S --set eval_freq=0
    --set checkpoint_freq=50000` makes it, with `changes` (top-level fields, and "ppo": {field: value})."""
    import agents

    changes = dict(changes or {})
    base = agents.preset("pixels", builds=builds)
    ppo = dataclasses.replace(base.ppo, **changes.pop("ppo", {}))
    fields = {"seed": seed, "eval_freq": 0, "checkpoint_freq": CHECKPOINT_FREQ, "ppo": ppo, **changes}
    return dataclasses.replace(base, **fields)


def score(policy: str, out_dir: Path, *, build=0, env_kwargs=None) -> dict:
    """A pixels agent's `protocol_score` on TRIALS."""
    return protocol_score(policy, out_dir, build=build, obs_mode="pixels", env_kwargs=env_kwargs, trials=TRIALS)


def run_figures(summary: dict, run_dir: Path) -> dict:
    """What a run's summary and Monitor's files say: its length, wall time, rate and training curve."""
    return {
        "timesteps": summary["timesteps"],
        "train_wall_s": summary["train_wall_s"],
        "steps_per_s": summary["steps_per_s"],
        "training_curve": monitor_curve(run_dir),
    }


def run_result(config, run_dir: Path, work: Path) -> dict:
    """Train (or reuse) one run; its final agent's and its checkpoints' scores, its training curve."""
    from agents.compare import agent_env_kwargs

    summary = trained_run(config, run_dir)
    kwargs = agent_env_kwargs(config)
    checkpoints = {
        str(steps): score(f"ppo:{folder}", work / f"eval_{steps}", env_kwargs=kwargs)
        for steps, folder in checkpoint_runs(config, run_dir, work / "checkpoints")
        if steps < summary["timesteps"]  # a checkpoint at the last step is the final agent itself
    }
    return {
        **run_figures(summary, run_dir),
        "final": score(f"ppo:{run_dir}", work / "eval_final", env_kwargs=kwargs),
        "checkpoints": checkpoints,
    }


def over_builds(work: Path) -> dict:
    """The preset trained over the distribution (builds 1-16, one env each), scored on builds it
    never saw; the homography on those builds is the controller section's (the same trials)."""
    from agents.compare import agent_env_kwargs

    config = pixels_config(0, builds="distribution")
    run_dir = work / "pixels_distribution"
    summary = trained_run(config, run_dir)
    kwargs = agent_env_kwargs(config)
    return {
        **run_figures(summary, run_dir),
        "builds": {
            str(b): score(f"ppo:{run_dir}", work / f"distribution_eval_{b}", build=b, env_kwargs=kwargs)
            for b in HELD_OUT_BUILDS
        },
    }


def summarise(per_seed: dict, homography: dict) -> dict:
    """Mean, sd, min and max over seeds of each eye's final primary and corrective error, and how
    far below the homography's the mean primary error is."""
    out = {}
    for cam in EYES:
        primary = [r["final"][cam]["primary_mean_deg"] for r in per_seed.values()]
        corrective = [r["final"][cam]["corrective_mean_deg"] for r in per_seed.values()]
        mean = statistics.fmean(primary)
        out[cam] = {
            "primary_mean_deg": round(mean, 6),
            "primary_sd_deg": round(statistics.stdev(primary), 6) if len(primary) > 1 else 0.0,
            "primary_min_deg": min(primary),
            "primary_max_deg": max(primary),
            "corrective_mean_deg": round(statistics.fmean(corrective), 6),
            "below_homography": round(1.0 - mean / homography[cam]["primary_mean_deg"], 6),
        }
    return out


def draw_curves(result: dict, path: Path | None = None) -> Path:
    """Left: each seed's primary error (mean of the eyes) at its checkpoints and at the end, beside the
    homography's; right: the training episodes' reward per step, per seed and per ablation."""
    from dijit_gym.evaluation.comparison_plots import pyplot, save_figure

    def both(scores: dict) -> float:
        return statistics.fmean(scores[cam]["primary_mean_deg"] for cam in EYES)

    def scored(r: dict) -> tuple:
        """(saccades, error) at the run's checkpoints and at its end."""
        points = sorted((int(k), both(v)) for k, v in r["checkpoints"].items()) + [(r["timesteps"], both(r["final"]))]
        return tuple(zip(*points, strict=True))

    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for seed, r in result["seeds"].items():
        left.plot(*scored(r), "o-", label=f"pixels PPO, seed {seed}")
        right.plot(r["training_curve"]["timesteps"], r["training_curve"]["reward_per_step"], label=f"seed {seed}")
    # each ablation in its own grey, marker and dash, so that they stay apart from each other
    styles = itertools.cycle(zip(("0.35", "0.6", "0.8"), "s^v", (":", "--", "-."), strict=True))
    for name, (grey, marker, dash) in zip(ablation_order(result["ablations"]), styles):
        r, label = result["ablations"][name], ABLATION_LABELS.get(name, name)
        left.plot(*scored(r), marker=marker, ls=dash, color=grey, label=f"{label}, seed 0")
        curve = r["training_curve"]
        right.plot(curve["timesteps"], curve["reward_per_step"], color=grey, ls=dash, label=label)
    left.axhline(both(result["homography"]), color="k", ls="--", lw=1, label="homography (calibrated)")
    left.set_xlabel("training saccades")
    left.set_ylabel("mean primary error, both eyes (deg)")
    left.set_title("the paper's 175 trials, build 0")
    left.legend(fontsize=7, loc="lower left")
    right.set_xlabel("training saccades")
    right.set_ylabel("training reward per step (-deg)")
    right.set_title("training episodes (with exploration noise)")
    right.legend(fontsize=7)
    return save_figure(fig, path or CURVE_PNG)


def pixels_ppo(work: Path) -> dict:
    """figures.py's section: the seeds, the ablations, the homography, the curves drawn."""
    homography = protocol_score("homography", work / "eval_homography", trials=TRIALS)
    seeds = {str(s): run_result(pixels_config(s), work / f"pixels_seed{s}", work / f"seed{s}") for s in SEEDS}
    ablations = {
        name: run_result(pixels_config(0, changes), work / f"pixels_{name}", work / name)
        for name, changes in ABLATIONS.items()
    }
    result = {
        "timesteps": next(iter(seeds.values()))["timesteps"],
        "seeds": seeds,
        "summary": summarise(seeds, homography),
        "ablations": ablations,
        "homography": homography,
        "over_builds": over_builds(work),
        "train_wall_s_mean": round(statistics.fmean(r["train_wall_s"] for r in seeds.values()), 1),
        "command": f"dijit train --agent pixels --set seed=S --set eval_freq=0 --set checkpoint_freq={CHECKPOINT_FREQ} "
        "(S = 0, 1, 2; and --builds distribution, seed 0), then dijit evaluate --policy ppo:RUN --obs-mode pixels "
        "--repeatability 0 0 --build-seed N",
    }
    draw_curves(result)
    return result


def refresh_homography(section: dict, work: Path) -> dict:
    """`section` (a recorded pixels_ppo section) with its homography measured again on the same
    trials and the summary against it recomputed; the agents' recorded scores are kept."""
    homography = protocol_score("homography", work / "eval_homography", trials=TRIALS)
    result = {**section, "homography": homography, "summary": summarise(section["seeds"], homography)}
    draw_curves(result)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True, help="run folders and reports go here")
    parser.add_argument("--out", type=Path, default=None, help="write the JSON here (default: print it)")
    args = parser.parse_args(argv)
    write_json(pixels_ppo(args.work), args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
