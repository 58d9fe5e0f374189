"""The twin of one unit, end to end through the CLI (docs/your_head.md), on simulated units whose
truth is known: per build, calibrate with a second approach and identify; train agents on the
identified twin and on the true build itself (three seeds each), and score them on the true build
beside the homography calibrated there and the homography on the identified twin; on the builds
the distribution never held, beside agents trained over builds 1-16 too. Every agent goes without
its IMUs, as a unit's agent trains (docs/your_head.md says why). The twin itself is checked by the
homography calibrated and scored on the identified twin against on the unit. Every policy is scored
on four protocol seeds (a 175-trial mean alone has a standard error of about 0.05 deg, the
difference of two 0.08), an agent's figure the mean over its training seeds of its means over them.

figures.py's `unit_agents` section runs it; alone:
`MUJOCO_GL=egl python benchmarks/unit_agents.py --work DIR [--builds 0,1,2] [--seeds 0,1,2] [--out FILE]`.
Two commands run at a time (one torch thread each, for a 2-core machine). A finished training in
DIR is scored again, not retrained, and a unit already identified there (its calibration and build
file readable, of this twin version) is not identified again: delete a folder to redo it.
`refresh_calibrated` (figures.py `--baselines --only unit_agents`) measures again what depends on a
calibration (the sweeps, identifications, the agents trained on the identified twins, the
homography) and keeps the recorded scores of the agents trained on the true builds and over builds
1-16, which never see one.
"""

from __future__ import annotations

import argparse
import json
import math
import operator
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the other benchmark scripts, importable by name

from agent_runs import finished_run, write_json  # noqa: E402  (benchmarks/agent_runs.py)

ROOT = Path(__file__).resolve().parent.parent
BUILDS = (0, 1, 2)
SEEDS = (0, 1, 2)
UNSEEN_BY_DISTRIBUTION = (0,)  # of BUILDS, those the distribution's agents (builds 1-16) never trained on
EYES = ("left", "right")
TIMESTEPS = 100_000
LANDING_APPROACH_DEG = 10
SWEEP_SIZE = "320x216"
WORKERS = 2
SCORING = ["--repeatability", "0", "0", "--no-progress"]  # the paper's 175 trials, seed 0 unless --seed
PROTOCOL_SEEDS = (0, 1, 2, 3)  # every policy is scored on the 175 trials of each (`dijit evaluate --seed`)
AGENT_KINDS = ("unit", "true", "distribution")  # trained on the identified twin, on the unit, over builds 1-16
CALIBRATED_KINDS = ("unit",)  # the agents whose training depends on a calibration


def dijit(*args: str) -> list[str]:
    return [sys.executable, "-m", "dijit_gym.cli", *args]


def agent(timesteps: int, seed: int) -> list[str]:
    """`dijit train`'s options for every agent here: the features preset without its IMUs."""
    return [
        "--agent", "features", "--no-imu", "--timesteps", str(timesteps), "--seed", str(seed),
        "--set", "eval_freq=0", "--no-progress", "--no-tensorboard",
    ]  # fmt: skip


def run_all(cmds: dict[str, list[str]], work: Path, workers: int = WORKERS) -> dict[str, float]:
    """Run every command, `workers` at a time, with a calibration cache of their own under `work`
    (every calibration made afresh) and each one's output in work/logs; {name: wall time}. A
    failure stops the others and raises with its last line."""
    env = {**os.environ, "DIJIT_GYM_CACHE": str(work / "calibrations")}
    logs = work / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    queue, running, walls = list(cmds.items()), {}, {}
    while queue or running:
        while queue and len(running) < workers:
            name, cmd = queue.pop(0)
            log = logs / (name.replace("/", "_").replace(" ", "_") + ".log")
            with log.open("w") as f:
                proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT)
            running[name] = (proc, cmd, log, time.perf_counter())
        time.sleep(0.2)
        for name, (proc, cmd, log, t0) in list(running.items()):
            if proc.poll() is None:
                continue
            del running[name]
            if proc.returncode != 0:
                for other, *_ in running.values():
                    other.kill()
                last = log.read_text(errors="replace").strip().splitlines()[-1:]
                raise RuntimeError(f"{' '.join(cmd[2:])} failed ({log}): {last}")
            walls[name] = round(time.perf_counter() - t0, 1)
    return walls


def primary(report_dir: Path) -> dict:
    eyes = json.loads((report_dir / "report.json").read_text())["eyes"]
    return {cam: round(eyes[cam]["primary"]["mean_deg"], 6) for cam in EYES}


def over_seeds(per_seed: dict) -> dict:
    """Per eye: the mean primary error over seeds, its sd and each seed's."""
    return {
        cam: {
            "primary_mean_deg": round(statistics.fmean(s[cam] for s in per_seed.values()), 6),
            "primary_sd_deg": round(statistics.stdev(s[cam] for s in per_seed.values()), 6)
            if len(per_seed) > 1
            else 0.0,
            "per_seed": {seed: s[cam] for seed, s in per_seed.items()},
        }
        for cam in EYES
    }


def mean_per_eye(per_seed: dict) -> dict:
    """Per eye, the mean of {seed: {eye: value}}."""
    return {cam: round(statistics.fmean(v[cam] for v in per_seed.values()), 6) for cam in EYES}


def per_eye(a: dict, b: dict, how) -> dict:
    """`how(a's mean primary error, b's)` per eye."""
    return {cam: round(how(a[cam]["primary_mean_deg"], b[cam]["primary_mean_deg"]), 6) for cam in EYES}


def share_below(x: float, y: float) -> float:
    return 1.0 - x / y


def difference_se(a: dict, b: dict) -> dict:
    """Per eye, the standard error of the difference of two means over protocol seeds (`over_seeds`)."""
    return {
        cam: round(
            math.sqrt(
                a[cam]["primary_sd_deg"] ** 2 / len(a[cam]["per_seed"])
                + b[cam]["primary_sd_deg"] ** 2 / len(b[cam]["per_seed"])
            ),
            6,
        )
        for cam in EYES
    }


def identified_unit(cal: Path, unit: Path) -> tuple[float, float] | None:
    """(the sweep's duration, the fit's) of a unit identified before from `cal` into `unit`, both
    files readable and of this twin version; None where either is missing or cannot be used."""
    from baselines.homography.calibration_file import load_calibration
    from dijit_gym import TWIN_VERSION
    from dijit_gym.sim.build_file import load_build, read_build_file

    if not (cal.is_file() and unit.is_file()):
        return None
    try:
        load_build(unit)
        calibration = load_calibration(cal)
    except (ValueError, OSError):  # the files' errors are ValueErrors
        return None
    identification = read_build_file(unit)["identification"]
    if calibration.twin_version != TWIN_VERSION or identification["calibration_build_id"] != calibration.build_id:
        return None
    return calibration.duration_s, identification["duration_s"]


def run_name(key: tuple) -> str:
    """'unit_build0_seed1' for ("unit", 0, 1); the distribution's without a build."""
    kind, build, seed = key
    return f"{kind}_seed{seed}" if build is None else f"{kind}_build{build}_seed{seed}"


def unit_agents(
    work: Path, builds=BUILDS, seeds=SEEDS, timesteps: int = TIMESTEPS, kinds=AGENT_KINDS, recorded: dict | None = None
) -> dict:
    """figures.py's section: per build its identification, agents and scores. The agents of the
    kinds not in `kinds` are not trained or scored: their figures come from `recorded` (a section
    measured before, of the same builds, seeds and timesteps)."""
    if "unit" not in kinds or not set(kinds) <= set(AGENT_KINDS):
        raise ValueError(f"kinds must include 'unit', among {AGENT_KINDS}, got {kinds!r}")
    if set(kinds) != set(AGENT_KINDS) and recorded is None:
        raise ValueError("the agents not trained here need a recorded section to take their figures from")
    work.mkdir(parents=True, exist_ok=True)
    unit = {b: work / f"build{b}" / "unit.json" for b in builds}
    for b in builds:
        unit[b].parent.mkdir(parents=True, exist_ok=True)
    cal = {b: unit[b].parent / "cal.json" for b in builds}
    calibrate = ["--landing-approach", str(LANDING_APPROACH_DEG), "--image-size", SWEEP_SIZE, "--no-progress"]
    todo = [b for b in builds if identified_unit(cal[b], unit[b]) is None]
    run_all(
        {f"calibrate {b}": dijit("calibrate", "--build-seed", str(b), *calibrate, "--out", str(cal[b])) for b in todo},
        work,
    )
    ident = {
        f"identify {b}": dijit("identify", "--calibration", str(cal[b]), "--out", str(unit[b]), "--no-progress")
        for b in todo
    }
    run_all(ident, work, workers=1)  # alone: issue 11's 60 s target is for the fit
    durations = {b: identified_unit(cal[b], unit[b]) for b in builds}  # each tool's own timing, from its file

    runs = {}  # (kind, build or None, seed) -> run folder
    trainings = {}
    for seed in seeds:
        if any(b in UNSEEN_BY_DISTRIBUTION for b in builds):
            runs["distribution", None, seed] = work / f"distribution_seed{seed}"
            trainings["distribution", None, seed] = ["--builds", "distribution"]
        for b in builds:
            runs["unit", b, seed] = unit[b].parent / f"unit_agent_seed{seed}"
            trainings["unit", b, seed] = ["--build", str(unit[b]), "--build-spread", "1"]
            runs["true", b, seed] = unit[b].parent / f"true_agent_seed{seed}"
            trainings["true", b, seed] = ["--build-seed", str(b)]
    runs = {key: run_dir for key, run_dir in runs.items() if key[0] in kinds}
    trainings = {key: where for key, where in trainings.items() if key[0] in kinds}
    run_all(
        {
            run_name(key): dijit("train", *agent(timesteps, key[2]), *where, "--out", str(runs[key]))
            for key, where in trainings.items()
            if finished_run(runs[key]) is None  # `dijit train` names DIR.partial DIR when done
        },
        work,
    )
    train_s = {run_name(key): finished_run(run_dir)["train_wall_s"] for key, run_dir in runs.items()}

    scores = {}  # (policy name, protocol seed, build) -> report folder
    evaluations = {}
    for b in builds:
        head = ["--build-seed", str(b)]
        policies = {
            "homography": ["homography", *head],
            "homography_identified": ["homography", "--build", str(unit[b])],
        }
        for (kind, built, seed), run_dir in runs.items():
            if built in (b, None) and (kind != "distribution" or b in UNSEEN_BY_DISTRIBUTION):
                policies[f"{kind}_seed{seed}"] = [f"ppo:{run_dir}", *head]
        for name, args in policies.items():
            for p in PROTOCOL_SEEDS:
                scores[name, p, b] = unit[b].parent / (f"eval_{name}" + (f"_protocol{p}" if p else ""))
                evaluations[name, p, b] = [*args, "--seed", str(p)]
    run_all(
        {
            f"evaluate {name} protocol{p} build{b}": dijit(
                "evaluate", "--policy", *args, *SCORING, "--out", str(scores[name, p, b])
            )
            for (name, p, b), args in evaluations.items()
        },
        work,
    )

    def over_protocol_seeds(name: str, b: int) -> dict:
        """Per eye, the policy's mean primary error on each protocol seed."""
        return {str(p): primary(scores[name, p, b]) for p in PROTOCOL_SEEDS}

    out = {"timesteps": timesteps, "seeds": list(seeds), "protocol_seeds": list(PROTOCOL_SEEDS), "builds": {}}
    for b in builds:
        r = {
            "calibrate_s": round(durations[b][0], 1),
            "identify_s": round(durations[b][1], 1),
            # over the protocol seeds: per_seed is per protocol seed
            "homography": over_seeds(over_protocol_seeds("homography", b)),
            "homography_identified": over_seeds(over_protocol_seeds("homography_identified", b)),
        }
        for kind in AGENT_KINDS:
            if kind not in kinds:
                if f"{kind}_agent" in recorded["builds"][str(b)]:
                    r[f"{kind}_agent"] = recorded["builds"][str(b)][f"{kind}_agent"]
                continue
            # per training seed, its mean over the protocol seeds; sd: over the training seeds
            per_seed = {
                str(s): mean_per_eye(over_protocol_seeds(f"{kind}_seed{s}", b))
                for s in seeds
                if (f"{kind}_seed{s}", 0, b) in scores
            }
            if per_seed:
                r[f"{kind}_agent"] = over_seeds(per_seed)
        identified, true = r["homography_identified"], r["homography"]
        r["homography_identified_minus_true_deg"] = per_eye(identified, true, operator.sub)
        r["homography_identified_minus_true_se_deg"] = difference_se(identified, true)
        r["unit_agent_below_homography"] = per_eye(r["unit_agent"], r["homography"], share_below)
        r["unit_agent_over_true_agent"] = per_eye(r["unit_agent"], r["true_agent"], operator.truediv)
        if "distribution_agent" in r:
            r["unit_agent_below_distribution_agent"] = per_eye(r["unit_agent"], r["distribution_agent"], share_below)
        out["builds"][str(b)] = r
    kept = {} if recorded is None else recorded["train_wall_s"]
    out["train_wall_s"] = {name: kept[name] for name in sorted(kept) if name.split("_")[0] not in kinds} | train_s
    out["command"] = (
        f"per build N: dijit calibrate --build-seed N --landing-approach {LANDING_APPROACH_DEG} "
        f"--image-size {SWEEP_SIZE}; dijit identify; dijit train --agent features --no-imu --seed S "
        f"--timesteps {timesteps} --set eval_freq=0 with --build unit.json --build-spread 1, with --build-seed N "
        "and with --builds distribution; dijit evaluate --policy P --build-seed N --repeatability 0 0 "
        "--seed P (P = 0-3; the homography also with --build unit.json)"
    )
    return out


def refresh_calibrated(section: dict, work: Path) -> dict:
    """`section` (a recorded unit_agents section) with everything that depends on a calibration
    measured again (after a change to the calibration: its board, its sweep); the agents trained
    on the true builds and over builds 1-16 keep their recorded scores."""
    if section.get("protocol_seeds") != list(PROTOCOL_SEEDS):
        recorded = section.get("protocol_seeds")
        raise ValueError(f"the recorded section was scored on protocol seeds {recorded}, not {list(PROTOCOL_SEEDS)}")
    builds = [int(b) for b in section["builds"]]
    return unit_agents(work, builds, section["seeds"], section["timesteps"], CALIBRATED_KINDS, section)


def _ints(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or any(v < 0 for v in values):
        raise ValueError(f"{what} takes integers >= 0, comma-separated, got {text!r}")
    return values


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True, help="calibrations, build files, runs and reports go here")
    parser.add_argument("--builds", default=",".join(map(str, BUILDS)), help="comma-separated build seeds")
    parser.add_argument("--seeds", default=",".join(map(str, SEEDS)), help="comma-separated training seeds")
    parser.add_argument("--timesteps", type=int, default=TIMESTEPS, help=f"per agent (default {TIMESTEPS})")
    parser.add_argument("--out", type=Path, default=None, help="write the JSON here (default: print it)")
    args = parser.parse_args(argv)
    try:
        builds, seeds = _ints(args.builds, "--builds"), _ints(args.seeds, "--seeds")
        if args.timesteps < 1:
            raise ValueError(f"--timesteps takes an integer >= 1, got {args.timesteps}")
    except ValueError as e:
        print(f"unit_agents.py: {e}", file=sys.stderr)
        return 2
    write_json(unit_agents(args.work, builds, seeds, args.timesteps), args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
