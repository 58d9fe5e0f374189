"""The twin of one unit, end to end through the CLI (docs/your_head.md), on simulated units whose
truth is known: per build, calibrate with a second approach, identify, train an agent on the
identified twin, and score it on the true build beside the homography calibrated there, the
homography on the identified twin, an agent trained on the true build itself and one trained over
builds 1-16 (every agent without its IMUs, as the unit's agent trains: docs/your_head.md says why).

figures.py's `unit_agents` section runs it; alone:
`MUJOCO_GL=egl python benchmarks/unit_agents.py --work DIR [--builds 0,1,2] [--out FILE]`.
Each build's two trainings run side by side (one torch thread each).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the other benchmark scripts, importable by name

from agent_runs import write_json  # noqa: E402  (benchmarks/agent_runs.py)

ROOT = Path(__file__).resolve().parent.parent
BUILDS = (0, 1, 2)
UNSEEN_BY_DISTRIBUTION = (0,)  # the builds the distribution's agent (builds 1-16) never trained on
EYES = ("left", "right")
TIMESTEPS = 100_000
LANDING_APPROACH_DEG = 10
SWEEP_SIZE = "320x216"
SCORING = ["--repeatability", "0", "0", "--no-progress"]  # the paper's 175 trials, seed 0


def dijit(*args: str) -> list[str]:
    return [sys.executable, "-m", "dijit_gym.cli", *args]


def agent(timesteps: int) -> list[str]:
    """`dijit train`'s options for every agent here: the features preset without its IMUs."""
    return ["--agent", "features", "--no-imu", "--timesteps", str(timesteps), "--set", "eval_freq=0", "--no-progress"]


def cli_env(work: Path) -> dict:
    """The commands' environment: a calibration cache of their own (every calibration made afresh)."""
    return {**os.environ, "DIJIT_GYM_CACHE": str(work / "calibrations")}


def run(cmd: list[str], env: dict) -> float:
    """Run one CLI command to its end; its wall time (a failure raises with its last line)."""
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[2:])} failed: {done.stderr.strip().splitlines()[-1:]}")
    return round(time.perf_counter() - t0, 1)


def run_side_by_side(cmds: list[list[str]], env: dict) -> list[float]:
    """Run the commands at once (one core each); each one's wall time."""
    t0 = time.perf_counter()
    procs = [
        subprocess.Popen(c, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        for c in cmds
    ]
    walls = []
    for cmd, proc in zip(cmds, procs, strict=True):
        _, err = proc.communicate()
        walls.append(round(time.perf_counter() - t0, 1))
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd[2:])} failed: {err.strip().splitlines()[-1:]}")
    return walls


def score(policy: str, head: list[str], out: Path, env: dict) -> dict:
    """Mean primary and corrective error per eye of `policy` on the head `head` names."""
    run(dijit("evaluate", "--policy", policy, *head, *SCORING, "--out", str(out)), env)
    eyes = json.loads((out / "report.json").read_text())["eyes"]
    return {
        cam: {f"{s}_mean_deg": round(eyes[cam][s]["mean_deg"], 6) for s in ("primary", "corrective")} for cam in EYES
    }


def per_eye(a: dict, b: dict, how) -> dict:
    return {cam: round(how(a[cam]["primary_mean_deg"], b[cam]["primary_mean_deg"]), 6) for cam in EYES}


def unit_result(build: int, work: Path, distribution_run: Path, timesteps: int, env: dict) -> dict:
    """One simulated unit: its calibration, identification, agents and scores."""
    work.mkdir(parents=True, exist_ok=True)
    cal, unit = work / "cal.json", work / "unit.json"
    true_head = ["--build-seed", str(build)]
    calibrate = ["calibrate", *true_head, "--landing-approach", str(LANDING_APPROACH_DEG), "--image-size", SWEEP_SIZE]
    calibrate_s = run(dijit(*calibrate, "--no-progress", "--out", str(cal)), env)
    identify_s = run(dijit("identify", "--calibration", str(cal), "--out", str(unit), "--no-progress"), env)
    unit_run, true_run = work / "unit_agent", work / "true_agent"
    unit_s, true_s = run_side_by_side(
        [
            dijit("train", *agent(timesteps), "--build", str(unit), "--build-spread", "1", "--out", str(unit_run)),
            dijit("train", *agent(timesteps), *true_head, "--out", str(true_run)),
        ],
        env,
    )
    result = {
        "calibrate_s": calibrate_s,
        "identify_s": identify_s,
        "train_wall_s": {"unit_agent": unit_s, "true_agent": true_s},
        "homography": score("homography", true_head, work / "eval_homography", env),
        "homography_identified": score("homography", ["--build", str(unit)], work / "eval_homography_identified", env),
        "unit_agent": score(f"ppo:{unit_run}", true_head, work / "eval_unit_agent", env),
        "true_agent": score(f"ppo:{true_run}", true_head, work / "eval_true_agent", env),
    }
    result["homography_identified_minus_true_deg"] = per_eye(
        result["homography_identified"], result["homography"], lambda a, b: a - b
    )
    result["unit_agent_below_homography"] = per_eye(result["unit_agent"], result["homography"], lambda a, b: 1 - a / b)
    result["unit_agent_over_true_agent"] = per_eye(result["unit_agent"], result["true_agent"], lambda a, b: a / b)
    if build in UNSEEN_BY_DISTRIBUTION:
        result["distribution_agent"] = score(
            f"ppo:{distribution_run}", true_head, work / "eval_distribution_agent", env
        )
        result["unit_agent_below_distribution_agent"] = per_eye(
            result["unit_agent"], result["distribution_agent"], lambda a, b: 1 - a / b
        )
    return result


def unit_agents(work: Path, builds=BUILDS, timesteps: int = TIMESTEPS) -> dict:
    """figures.py's section: every unit's result; the distribution's agent trained once."""
    env, distribution_run = cli_env(work), work / "distribution_agent"
    out = {"timesteps": timesteps, "builds": {}}
    if any(b in UNSEEN_BY_DISTRIBUTION for b in builds):
        train = dijit("train", *agent(timesteps), "--builds", "distribution", "--out", str(distribution_run))
        out["distribution_train_wall_s"] = run(train, env)
    for build in builds:
        out["builds"][str(build)] = unit_result(build, work / f"build{build}", distribution_run, timesteps, env)
    out["command"] = (
        f"per build N: dijit calibrate --build-seed N --landing-approach {LANDING_APPROACH_DEG} "
        f"--image-size {SWEEP_SIZE}; dijit identify; dijit train --agent features --no-imu --build unit.json "
        f"--build-spread 1 (and --build-seed N; and --builds distribution) --timesteps {timesteps} "
        "--set eval_freq=0; dijit evaluate --policy P --build-seed N --repeatability 0 0 (and the homography "
        "with --build unit.json)"
    )
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True, help="calibrations, build files, runs and reports go here")
    parser.add_argument("--builds", default=",".join(map(str, BUILDS)), help="comma-separated build seeds")
    parser.add_argument("--timesteps", type=int, default=TIMESTEPS, help=f"per agent (default {TIMESTEPS})")
    parser.add_argument("--out", type=Path, default=None, help="write the JSON here (default: print it)")
    args = parser.parse_args(argv)
    try:
        builds = [int(b) for b in args.builds.split(",") if b.strip()]
        if not builds or any(b < 0 for b in builds):
            raise ValueError
    except ValueError:
        print(f"unit_agents.py: --builds takes build seeds >= 0, comma-separated, got {args.builds!r}", file=sys.stderr)
        return 2
    args.work.mkdir(parents=True, exist_ok=True)
    if args.timesteps < 1:
        print(f"unit_agents.py: --timesteps takes an integer >= 1, got {args.timesteps}", file=sys.stderr)
        return 2
    write_json(unit_agents(args.work, builds, args.timesteps), args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
