"""Regenerate every figure README.md and docs/agents.md quote, as JSON, with each figure's band.

Sections (`--only A,B` runs some; the others keep their recorded values in the output file):
- controller: homography and naive on builds 0, 1, 2 and the held-out builds 100-102, random
  on build 0; the paper's 175 trials, seed 0 (deterministic on a given machine).
- controller_seeds: the homography on the same builds on protocol seeds 1-3.
- error_budget: the homography on build 0 with each cause of error alone and all together.
- bench: `dijit bench` (fair floors), with the C tick loop and with the numpy one.
- calibration_bench: `benchmarks/bench_calibration.py` (calibration beside its floor, saccade time).
- training_bench: `benchmarks/bench_training.py` (PPO training rate beside the env's own).
- ppo: the features PPO agent at the demo's scale (100k saccades, build 0) for three training
  seeds, scored on build 0 and the held-out builds: mean and spread over seeds.
- ablations: what the features agent's lead comes from: the ppo section's run (seed 0) retrained
  with one thing changed (its IMUs' white noise raised a hundredfold, its IMUs hidden), scored on
  build 0 as the ppo section scores it.
- pixels_ppo: the image-only agent (`benchmarks/pixels_agents.py`): the pixels preset trained on
  build 0 for three seeds (scored at 50k and 100k saccades) and with the earlier presets'
  minibatches (64, 256), beside the homography on the same trials; and trained over builds 1-16,
  scored on the held-out builds; draws docs/pixels_learning_curve.png.
- tasks_ppo: each task's PPO preset (pursuit, stabilize, search; `benchmarks/task_agents.py`)
  trained on build 0 and scored, with its checkpoints, beside the task's baseline on the same 20
  seeded episodes; draws docs/task_learning_curves.png.
- unit_agents: the twin of one unit through the CLI (`benchmarks/unit_agents.py`): builds 0-2
  calibrated with a second approach and identified; per build agents trained on the identified
  twin and on the true build (three seeds each), scored on the true build beside the homography
  calibrated there and on the identified twin, and on build 0 beside agents trained over builds 1-16;
  every policy on protocol seeds 0-3.
- demo: the wall time of `dijit demo` (set-up excluded) and of its parts.
- hardware_link: the README's hardware example as written: `dijit emulator --build 3` in its own
  process, then `dijit calibrate` and `dijit evaluate --backend hardware --cameras twin` over its pty.
- line_noise: `benchmarks/bench_line_noise.py` on this checkout and on the last commit whose
  frames had no leading delimiter (LINE_NOISE_BEFORE, extracted with `git archive`).

`--baselines --only ablations,pixels_ppo,tasks_ppo,unit_agents` measures only those sections'
baselines again (the homography calibrated afresh) and keeps their agents' recorded scores, with the
agents' time and machine; the section says when and where its baselines were measured
(`baselines_remeasured`). In unit_agents, whatever depends on a calibration counts as a baseline:
the sweeps, the identifications and the agents trained on the identified twins are made again.

Every section records the twin version it was measured on (`twin_version`; sections without it are
version 1's). When the controller section is remeasured on a new twin version, the previous one is
kept as `controller_twinN`: the tables of sections still measured on version N (the PPO agents, the
ablations) compare against the controller of their own twin, and the shape table sets the two
twins side by side.

BANDS below states, once, the range each figure must lie in; tests/test_figures.py checks the
recorded file against them (and, marked slow, a fresh run). Timings depend on the machine and
its load: their bands are wide and the file records the machine.

Run: `MUJOCO_GL=egl python benchmarks/figures.py [--only SECTION[,SECTION]] [--out FILE]`
(default out: benchmarks/results/figures.json; all sections take 7-9 hours on 2 cores,
the PPO trainings most of it: tasks_ppo about 2 h, pixels_ppo 3-4 h, unit_agents 0.6-3 h).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the other benchmark scripts, importable by name

from agent_runs import HELD_OUT_BUILDS, protocol_score  # noqa: E402
from machine_info import machine_info  # noqa: E402
from pixels_agents import ABLATION_LABELS as PIXELS_ABLATION_LABELS  # noqa: E402
from pixels_agents import ablation_order as pixels_ablation_order  # noqa: E402
from pixels_agents import pixels_ppo, refresh_homography  # noqa: E402
from task_agents import refresh_baselines, tasks_ppo  # noqa: E402
from unit_agents import refresh_calibrated, unit_agents  # noqa: E402

from dijit_gym import TWIN_VERSION  # noqa: E402
from dijit_gym.markers import BOARD  # noqa: E402

ROOT = HERE.parent
DEFAULT_OUT = HERE / "results" / "figures.json"
CONTROLLER_BUILDS = (0, 1, 2, 100, 101, 102)
PPO_SEEDS = (0, 1, 2)
PPO_TIMESTEPS = 100_000  # the demo's budget (agents/demo.py)
EYES = ("left", "right")

# name pattern -> (low, high). A "*" matches one path component. Every recorded figure whose
# dotted path matches a pattern must lie in its band; every pattern must match a figure.
BANDS = {
    # Deterministic evaluations on the twin: bands of about +/-0.1 deg around the recorded run,
    # wide enough for another platform's floating point, narrow enough to catch a twin change.
    "controller.homography.0.*.primary_mean_deg": (0.95, 1.3),
    "controller.homography.1.*.primary_mean_deg": (0.85, 1.85),  # its left eye: 1.56, 1.71 with pan -40..40
    "controller.homography.2.*.primary_mean_deg": (0.9, 1.25),
    "controller.homography.100.*.primary_mean_deg": (1.1, 1.55),
    "controller.homography.101.*.primary_mean_deg": (0.9, 1.2),
    "controller.homography.102.*.primary_mean_deg": (1.0, 1.4),
    "controller.homography.*.*.corrective_mean_deg": (0.55, 1.0),
    "controller.homography.*.*.primary_frac_lt_1": (0.25, 0.75),
    "controller.homography.*.*.primary_frac_lt_2": (0.65, 1.0),  # build 1 left 0.70; the 75 % target: the mean
    "controller.homography.*.*.fig5_ratio": (0.6, 2.6),  # the > 12 deg bin holds 26 trials: noisy
    "controller.homography.*.*.std_over_mean": (0.38, 0.8),
    # Issue 10's targets: under 2 % of the 175 trials lost by ArUco (3 at most), no saccade beyond
    # the calibration (with pan -35..35 and the 12 x 9 board: 2 on build 100's left eye; 4 lost on
    # build 0's left eye).
    "controller.homography.*.*.n_lost": (0, 3),
    "controller.homography.*.*.out_of_range_plans": (0, 0),
    "controller.naive.*.*.primary_mean_deg": (2.4, 3.2),
    "controller.naive.*.*.corrective_mean_deg": (0.9, 1.4),
    "controller.random.0.*.primary_mean_deg": (14.0, 20.0),
    # The homography on protocol seeds 1-3: each run's figures as wide as the per-build bands above.
    "controller_seeds.homography.*.*.*.primary_mean_deg": (0.85, 1.9),
    "controller_seeds.homography.*.*.*.std_over_mean": (0.38, 0.9),
    "controller_seeds.homography.*.*.*.n_lost": (0, 3),
    "controller_seeds.homography.*.*.*.out_of_range_plans": (0, 0),
    "error_budget.variants.none.*.primary_mean_deg": (0.2, 0.45),
    "error_budget.variants.all.*.primary_mean_deg": (0.85, 1.3),
    "error_budget.variants.overshoot alone.*.primary_mean_deg": (0.3, 0.7),  # the amplitude-dependent cause
    # Timings: 2-core machines, idle to shared with other work (README, Benchmarks), whose speed
    # differs 2-3x from one session to the next; the ratios move by a third from one run to the
    # next when the other core is busy. Calibration sweeps 187 views (from twin version 1 to pan
    # -40..40: 165; 117 before).
    "bench.c.features.env_steps_per_s": (150, 3000),
    "bench.c.features.overhead_ratio": (1.0, 2.2),
    "bench.c.pixels.env_steps_per_s": (80, 1500),
    "bench.c.pixels.overhead_ratio": (1.0, 2.5),
    "bench.c.pixels.render_floor_ms_per_image": (0.1, 2.0),
    "bench.python.features.overhead_ratio": (1.1, 3.0),
    "bench.python.pixels.overhead_ratio": (1.0, 3.0),
    "bench.tasks.pursuit.vs_fixation_frames_median_round": (0.8, 1.6),  # issue 13's target: at least 0.8x
    "bench.tasks.stabilize.vs_fixation_frames_median_round": (0.8, 1.6),
    "bench.tasks.search.vs_fixation_frames_median_round": (1.5, 10.0),  # simulated ticks per step
    "calibration_bench.calibration_s": (2.0, 25.0),
    "calibration_bench.ratio_to_floor": (0.7, 1.6),
    "calibration_bench.saccade_ms_median": (0.005, 1.0),
    "training_bench.features.env_*_steps_per_s": (150, 4000),
    "training_bench.features.train_steps_per_s": (200, 3000),
    "training_bench.pixels.env_*_steps_per_s": (100, 1500),
    "training_bench.pixels.train_steps_per_s": (30, 600),
    "training_bench.pixels_side_by_side.*_steps_per_s": (15, 600),
    # The pixels preset over three seeds on build 0 (recorded: 0.71 / 0.77 deg, sd 0.03 / 0.04, against
    # the homography's 1.08 / 1.01 on the same trials), the earlier presets (64: 0.75 / 0.89; 256: 0.96 / 1.02),
    # and over builds 1-16.
    "pixels_ppo.summary.*.primary_mean_deg": (0.6, 1.05),
    "pixels_ppo.summary.*.primary_sd_deg": (0.0, 0.2),
    "pixels_ppo.seeds.*.final.*.primary_mean_deg": (0.55, 1.15),
    "pixels_ppo.seeds.*.checkpoints.*.*.primary_mean_deg": (0.55, 1.4),
    "pixels_ppo.ablations.*.final.*.primary_mean_deg": (0.6, 1.4),
    "pixels_ppo.homography.*.primary_mean_deg": (0.9, 1.25),
    "pixels_ppo.over_builds.builds.*.*.primary_mean_deg": (0.7, 2.0),
    "pixels_ppo.train_wall_s_mean": (300, 9000),
    # the pixels CNN's per-eye passes and minibatches of 32 against TRAINING_BEFORE: 1.14x recorded (target 1.5x)
    "training_bench.pixels_side_by_side.ratio": (0.9, 3.0),
    # PPO at 100k saccades over three seeds (the spread is a seed's luck, not the machine's).
    "ppo.build0.*.primary_mean_deg": (0.6, 0.95),
    "ppo.build0.*.primary_sd_deg": (0.0, 0.15),
    "ppo.build0.*.corrective_mean_deg": (0.45, 0.75),
    "ppo.held_out.*.*.primary_mean_deg": (1.5, 5.0),
    "ppo.train_wall_s_mean": (60, 1800),
    "ablations.*.*.primary_mean_deg": (0.3, 1.6),
    "ablations.*_off.homography.*.primary_mean_deg": (0.3, 1.6),
    "ablations.*.*.corrective_mean_deg": (0.25, 1.4),
    "ablations.*.train_wall_s": (60, 1800),
    # Each task's preset trained once on build 0 (seed 0), 20 scored episodes: PPO's bands are wide (one
    # training seed); the baselines' are deterministic on a machine. Recorded: pursuit 1.51 / 1.87 against
    # 1.86 / 2.71 deg; stabilize 0.85 / 1.12 against 0.74 / 0.98 deg; search 5 % against 100 %.
    "tasks_ppo.pursuit.ppo.*_rms_error_deg": (1.0, 2.5),
    "tasks_ppo.pursuit.baseline.*_rms_error_deg": (1.6, 3.0),
    "tasks_ppo.stabilize.ppo.*_rms_error_deg": (0.5, 1.6),
    "tasks_ppo.stabilize.baseline.*_rms_error_deg": (0.55, 1.2),
    "tasks_ppo.search.ppo.success": (0.0, 0.6),
    "tasks_ppo.search.baseline.success": (0.85, 1.0),
    "tasks_ppo.*.train_wall_s": (300, 10800),
    "unit_agents.builds.*.homography.*.primary_mean_deg": (0.8, 1.6),
    "unit_agents.builds.*.homography_identified_minus_true_deg.*": (-0.15, 0.15),  # issue 11: within 0.1 deg
    "unit_agents.builds.*.homography_identified_minus_true_se_deg.*": (0.0, 0.08),
    "unit_agents.builds.*.unit_agent.*.primary_mean_deg": (0.5, 1.4),
    "unit_agents.builds.*.unit_agent.*.primary_sd_deg": (0.0, 0.2),
    "unit_agents.builds.*.true_agent.*.primary_mean_deg": (0.5, 1.3),
    "unit_agents.builds.*.unit_agent_over_true_agent.*": (0.8, 1.3),  # issue 11: at most 1.1
    "unit_agents.builds.0.distribution_agent.*.primary_mean_deg": (0.6, 2.0),
    "unit_agents.builds.*.identify_s": (2, 300),
    "unit_agents.train_wall_s.*": (60, 3600),
    "demo.total_s": (60, 2400),  # loaded machines: 25 min at a load average of 10
    "hardware_link.calibrate_s": (5, 300),
    "hardware_link.evaluate_s": (20, 900),
    # build 3 over the link (the twin cameras replay every tick): 1.29 / 1.50 deg, in simulation 1.44 / 1.51 (README)
    "hardware_link.homography.*.primary_mean_deg": (1.0, 2.0),
    "hardware_link.simulation.*.primary_mean_deg": (1.0, 2.0),
    "line_noise.after.host_to_device.link_timeouts": (0, 0),
    "line_noise.after.*.tick_latency_ms.p50": (10, 30),
    "line_noise.before.host_to_device.link_timeouts": (2, 40),
    "line_noise.before.device_to_host.tick_latency_ms.p50": (40, 250),
}


# ---- sections ----------------------------------------------------------------------------------


def _eye_figures(report: dict) -> dict:
    out = {}
    for cam in EYES:
        eye = report["eyes"][cam]
        bins = eye["primary"]["bins"]
        out[cam] = {
            "primary_mean_deg": round(eye["primary"]["mean_deg"], 6),
            "primary_frac_lt_1": round(eye["primary"]["frac_lt_1"], 6),
            "primary_frac_lt_2": round(eye["primary"]["frac_lt_2"], 6),
            "fig5_ratio": round(bins["12+"]["mean_deg"] / bins["0-6"]["mean_deg"], 6),
            "std_over_mean": round(eye["primary"]["std_deg"] / eye["primary"]["mean_deg"], 6),
            "corrective_mean_deg": round(eye["corrective"]["mean_deg"], 6),
            "n_lost": int(eye.get("n_lost", 0)),
        }
        if "out_of_range_plans" in report:
            out[cam]["out_of_range_plans"] = int(report["out_of_range_plans"][cam])
    return out


def _protocol(seed: int = 0):
    from dijit_gym.evaluation.protocol import ProtocolConfig

    return ProtocolConfig(repeat_positions=0, repeats=0, seed=seed)  # the 175 trials; as `dijit evaluate`'s


def controller(work: Path) -> dict:
    from dijit_gym.evaluation.evaluate import evaluate

    out = {"homography": {}, "naive": {}, "random": {}}
    plan = [(p, b) for b in CONTROLLER_BUILDS for p in ("homography", "naive")] + [("random", 0)]
    for policy, build in plan:
        report, _ = evaluate(
            policy, build=build, out_dir=work / f"{policy}_{build}", config=_protocol(), progress=False
        )
        out[policy][str(build)] = {"build_id": report["build_id"], **_eye_figures(report)}
    out["command"] = "dijit evaluate --policy P --build-seed N  (175 trials, seed 0)"
    return out


CONTROLLER_PROTOCOL_SEEDS = (1, 2, 3)  # beside the controller section's protocol seed 0


def controller_seeds(work: Path) -> dict:
    """The homography on the controller builds on protocol seeds 1-3 (the controller section holds
    seed 0): four 175-trial runs a build, so that a shape statistic's miss on one run can be told
    from its noise (a different plan changes every later random draw, so runs differ)."""
    from dijit_gym.evaluation.evaluate import evaluate

    out = {"seeds": list(CONTROLLER_PROTOCOL_SEEDS), "homography": {}}
    for build in CONTROLLER_BUILDS:
        runs = out["homography"][str(build)] = {}
        for seed in CONTROLLER_PROTOCOL_SEEDS:
            folder = work / f"homography_{build}_seed{seed}"
            report, _ = evaluate("homography", build=build, out_dir=folder, config=_protocol(seed), progress=False)
            runs[str(seed)] = _eye_figures(report)
    out["command"] = "dijit evaluate --policy homography --build-seed N --seed S --repeatability 0 0  (S = 1-3)"
    return out


def error_budget(work: Path) -> dict:
    import error_budget as budget

    result = budget.main(0)
    variants = {
        label: {
            cam: {
                "primary_mean_deg": round(v[cam]["primary_mean_deg"], 6),
                "bins_deg": {b: round(m, 6) for b, m in v[cam]["primary_bins_deg"].items()},
            }
            for cam in EYES
        }
        for label, v in result["variants"].items()
    }
    return {"build_seed": 0, "variants": variants, "command": "python benchmarks/error_budget.py 0"}


def _run_json(cmd: list[str], env: dict | None = None, out_file: Path | None = None, cwd: Path = ROOT) -> dict:
    run = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})}, cwd=cwd)
    if run.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {run.stderr.strip().splitlines()[-1:]}")
    return json.loads(out_file.read_text() if out_file is not None else run.stdout)


def bench(work: Path, seconds: float = 4.0) -> dict:
    out = {}
    for loop, env in (("c", {}), ("python", {"DIJIT_TICK_LOOP": "python"})):
        file = work / f"bench_{loop}.json"
        cmd = [sys.executable, "-m", "dijit_gym.cli", "bench", "--seconds", str(seconds), "--no-fail"]
        result = _run_json([*cmd, "--out", str(file)], env, file)
        out[loop] = {
            mode: {
                "env_steps_per_s": round(result[mode]["env_steps_per_s"], 1),
                "floor_steps_per_s": round(result[mode]["floor_steps_per_s"], 1),
                "overhead_ratio": round(result[mode]["overhead_ratio"], 3),
                "overhead_ratio_rounds": result[mode]["overhead_ratio_rounds"],
                "ticks_per_step": round(result[mode]["ticks_per_step"], 2),
                "frames_per_step": round(result[mode]["frames_per_step"], 2),
                **(
                    {"render_floor_ms_per_image": round(result[mode]["render_floor_ms_per_image"], 3)}
                    if mode == "pixels"
                    else {}
                ),
            }
            for mode in ("features", "pixels")
        }
        out[loop]["pass"] = result["pass"]
        out[loop]["floor_renderer"] = result["pixels"].get("floor_renderer")
        if loop == "c":  # each task env beside the frame-level fixation env, alternating rounds
            out["tasks"] = {
                name: {
                    "env_id": t["env_id"],
                    "unit": t["unit"],
                    "per_s": round(t[f"env_{t['unit']}_per_s"], 1),
                    **(
                        {"vs_fixation_frames_median_round": round(t["vs_fixation_frames_median_round"], 3)}
                        if name != "fixation_frames"
                        else {}
                    ),
                }
                for name, t in result["tasks"].items()
                if isinstance(t, dict)
            }
    out["targets"] = result["targets"]
    out["command"] = f"dijit bench --seconds {seconds:g}  (DIJIT_TICK_LOOP=python for the numpy tick loop)"
    return out


def calibration_bench(work: Path) -> dict:
    result = _run_json([sys.executable, str(HERE / "bench_calibration.py")])
    keep = ("calibration_s", "calibration_capture_s", "floor_s", "floor_capture_s", "floor_detect_s", "ratio_to_floor")
    out = {k: round(result[k], 3) for k in keep}
    out |= {k: round(result[k], 4) for k in ("saccade_ms_median", "predict_ms_median")}
    out |= {"views_per_camera": result["views_per_camera"], "targets": result["targets"], "pass": result["pass"]}
    out["command"] = "python benchmarks/bench_calibration.py"
    return out


TRAINING_BEFORE = "c26e9f3"  # the last commit before the pixels agent's per-eye passes and smaller minibatches
# one pixels training measurement: its preset for PIXELS_AB_STEPS steps, by the code under sys.argv[1]
PIXELS_AB_SCRIPT = """
import dataclasses, json, sys
sys.path.insert(0, sys.argv[1] + "/benchmarks")
from bench_training import train_rate
from agents.presets import preset
config = dataclasses.replace(preset("pixels"), eval_freq=0, checkpoint_freq=0, device="cpu")
print(json.dumps(train_rate(config, int(sys.argv[2]))))
"""
PIXELS_AB_STEPS = 2048
PIXELS_AB_ROUNDS = 2


def training_bench(work: Path) -> dict:
    result = _run_json([sys.executable, str(HERE / "bench_training.py")])
    out = {
        agent: {
            "env_random_actions_steps_per_s": result[agent]["env_random_actions"]["steps_per_s"],
            "env_small_actions_steps_per_s": result[agent]["env_small_actions"]["steps_per_s"],
            "train_steps_per_s": result[agent]["train"]["steps_per_s"],
        }
        for agent in ("features", "pixels")
    }
    out["pixels_side_by_side"] = pixels_training_side_by_side(work)
    out["command"] = "python benchmarks/bench_training.py"
    return out


def pixels_training_side_by_side(work: Path) -> dict:
    """Pixels PPO training steps/s of TRAINING_BEFORE's code and preset and of this checkout's, in
    alternating rounds, each in its own process on the same machine (its C tick loop copied in)."""
    before = extract_commit(TRAINING_BEFORE, work / "before", ("agents", "baselines", "benchmarks", "dijit_gym"))
    for kernel in (ROOT / "dijit_gym" / "sim").glob("_tick_loop*.so"):
        shutil.copy2(kernel, before / "dijit_gym" / "sim" / kernel.name)
    rounds = {"before": [], "after": []}
    for r in range(PIXELS_AB_ROUNDS):
        for label in ("before", "after") if r % 2 == 0 else ("after", "before"):
            code = before if label == "before" else ROOT
            env = {**os.environ, "PYTHONPATH": str(code), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
            # run in the code's own folder: `python -c` puts the working directory first on sys.path
            cmd = [sys.executable, "-c", PIXELS_AB_SCRIPT, str(code), str(PIXELS_AB_STEPS)]
            row = _run_json(cmd, env=env, cwd=code)
            rounds[label].append({k: row[k] for k in ("steps_per_s", "rollout_share")})
    median = {k: statistics.median(r["steps_per_s"] for r in v) for k, v in rounds.items()}
    return {
        "before_commit": TRAINING_BEFORE,
        "rounds": rounds,
        "before_steps_per_s": median["before"],
        "after_steps_per_s": median["after"],
        "ratio": round(median["after"] / median["before"], 3),
        "target_ratio": 1.5,
    }


def extract_commit(commit: str, dest: Path, paths: tuple[str, ...]) -> Path:
    """`paths` of `commit` written under `dest` (git archive; a clone with its history is needed)."""
    dest.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, *paths], capture_output=True)
    if archive.returncode != 0:
        raise RuntimeError(f"git archive {commit} failed (a clone with its history is needed)")
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest


def ppo(work: Path) -> dict:
    import dataclasses

    import agents
    from agents.compare import compare

    per_seed = {}
    for seed in PPO_SEEDS:
        run_dir = work / f"ppo_features_seed{seed}"
        # No in-training evaluation: the figures are the harness's scores of the final model, and
        # evaluating does not change what is learned (it only reads the VecNormalize statistics).
        config = dataclasses.replace(
            agents.preset("features"),
            build_seeds=(0,),
            total_timesteps=PPO_TIMESTEPS,
            seed=seed,
            eval_freq=0,
            checkpoint_freq=0,
        )
        summary = agents.train(config, run_dir, progress_bar=False, tensorboard=False)
        rows = compare([run_dir], [0, *HELD_OUT_BUILDS], work / f"compare_seed{seed}", baselines=())
        per_seed[str(seed)] = {
            "train_wall_s": summary["train_wall_s"],
            "steps_per_s": summary["steps_per_s"],
            **{
                str(r["build"]): {
                    cam: {s: round(r[f"{cam}_{s}_deg"], 6) for s in ("primary", "corrective")} for cam in EYES
                }
                for r in rows
            },
        }

    def spread(values: list[float]) -> dict:
        return {"mean": round(statistics.fmean(values), 6), "sd": round(statistics.stdev(values), 6)}

    seeds = list(per_seed.values())
    build0 = {}
    for cam in EYES:
        primary = spread([s["0"][cam]["primary"] for s in seeds])
        corrective = spread([s["0"][cam]["corrective"] for s in seeds])
        build0[cam] = {
            "primary_mean_deg": primary["mean"],
            "primary_sd_deg": primary["sd"],
            "primary_min_deg": min(s["0"][cam]["primary"] for s in seeds),
            "primary_max_deg": max(s["0"][cam]["primary"] for s in seeds),
            "corrective_mean_deg": corrective["mean"],
            "corrective_sd_deg": corrective["sd"],
        }
    held_out = {
        str(b): {cam: {"primary_mean_deg": spread([s[str(b)][cam]["primary"] for s in seeds])["mean"]} for cam in EYES}
        for b in HELD_OUT_BUILDS
    }
    return {
        "timesteps": PPO_TIMESTEPS,
        "seeds": list(PPO_SEEDS),
        "build0": build0,
        "held_out": held_out,
        "train_wall_s_mean": round(statistics.fmean(s["train_wall_s"] for s in seeds), 1),
        "per_seed": per_seed,
        "command": "dijit train --agent features --timesteps 100000 --set seed=S --set eval_freq=0 "
        "--out runs/s_S, then dijit evaluate --policy ppo:runs/s_S --build-seed N  (S = 0, 1, 2)",
    }


# name -> (what changes in the agent's config, the head kwargs of its training and scoring env,
# the causes of error switched off in build 0 for training and scoring: benchmarks/error_budget.py)
ABLATIONS = {
    "imu_noise_x100": ({}, {"imu_white_noise_deg": 1.0}, ()),  # the estimate is 0.01 deg (dijit_gym/sim/imu.py)
    "imu_hidden": ({"observe": ("target_offset", "target_visible", "motors")}, {}, ()),
    "backlash_off": ({}, {}, ("backlash",)),
    "overshoot_off": ({}, {}, ("overshoot",)),
}


def ablations(work: Path) -> dict:
    out = {name: ablation(name, work) for name in ABLATIONS}
    out["reference"] = "ppo.per_seed.0: the same config and seed, build 0 as drawn, every feature, the default IMU"
    out["command"] = "python benchmarks/figures.py --only ablations  (each: 100k saccades, seed 0, build 0)"
    return out


def _ablation_build(name: str, work: Path):
    """Build 0, or build 0 with the ablation's causes of error off (a build file in `work`)."""
    from error_budget import without

    from dijit_gym.sim.build import BuildParams
    from dijit_gym.sim.build_file import save_build

    causes_off = ABLATIONS[name][2]
    if not causes_off:
        return 0
    variant = without(BuildParams.from_seed(0), causes_off, f"no-{'-'.join(causes_off)}")
    return str(save_build(variant, work / f"build0_{name}.json"))


def refresh_ablation_homography(section: dict, work: Path) -> dict:
    """`section` (a recorded ablations section) with the homography calibrated and scored again on
    each changed head; the agents' recorded scores are kept."""
    result = dict(section)
    for name in ABLATIONS:
        if "homography" in section.get(name, {}):
            build = _ablation_build(name, work)
            homography = protocol_score("homography", work / f"ablation_{name}_homography", build=build)
            result[name] = {**section[name], "homography": homography}
    return result


def ablation(name: str, work: Path) -> dict:
    """One ablation: train the ppo section's seed-0 agent with one change, score it on build 0 so
    changed (and, where the head itself changed, the homography controller calibrated on it)."""
    import dataclasses

    import agents
    from agents.compare import agent_env_kwargs

    changes, head_kwargs, causes_off = ABLATIONS[name]
    build = _ablation_build(name, work)
    base = agents.preset("features")
    config = dataclasses.replace(
        base,
        build_seeds=(build,),
        total_timesteps=PPO_TIMESTEPS,
        seed=0,
        eval_freq=0,
        checkpoint_freq=0,
        env_kwargs={**base.env_kwargs, **({"head_kwargs": head_kwargs} if head_kwargs else {})},
        **changes,
    )
    run_dir = work / f"ablation_{name}"
    summary = agents.train(config, run_dir, progress_bar=False, tensorboard=False)
    scoring = {**agent_env_kwargs(config), **({"head_kwargs": dict(head_kwargs)} if head_kwargs else {})}
    policies = [(f"ppo:{run_dir}", "agent", scoring)] + ([("homography", "homography", {})] if causes_off else [])
    result = {"train_wall_s": summary["train_wall_s"]}
    for policy, key, env_kwargs in policies:
        figures = protocol_score(policy, work / f"ablation_{name}_{key}", build=build, env_kwargs=env_kwargs)
        if key == "agent":
            result.update(figures)
        else:
            result[key] = figures
    return result


def demo(work: Path) -> dict:
    t0 = time.perf_counter()
    run = subprocess.run(
        [sys.executable, "-m", "dijit_gym.cli", "demo", "--out", str(work / "demo")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "DIJIT_GYM_CACHE": str(work / "cache")},  # calibrate afresh, as a new clone does
    )
    total = time.perf_counter() - t0
    if run.returncode != 0:
        raise RuntimeError(f"dijit demo failed: {run.stderr.strip().splitlines()[-1:]}")
    config = json.loads((work / "demo" / "ppo_features" / "config.json").read_text())
    train_s = config["summary"]["train_wall_s"]
    return {
        "total_s": round(total, 1),
        "ppo_train_s": train_s,
        "rest_s": round(total - train_s, 1),
        "command": "time dijit demo  (after set-up: make install)",
    }


def hardware_link(work: Path) -> dict:
    """The README's hardware example against `dijit emulator` in another process, timed."""
    dijit = [sys.executable, "-m", "dijit_gym.cli"]
    env = {**os.environ, "DIJIT_GYM_CACHE": str(work / "cache")}
    emulator = subprocess.Popen(
        [*dijit, "emulator", "--build", "3", "--link-dir", str(work), "--seconds", "1800"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
    )
    try:
        port = emulator.stdout.readline().strip()
        link = ["--backend", "hardware", "--port", port, "--cameras", "twin", "--no-progress"]
        times = {}
        for name, args in (
            ("calibrate", ["calibrate", *link, "--out", str(work / "cal.json")]),
            ("evaluate", ["evaluate", *link, "--calibration", str(work / "cal.json"), "--out", str(work / "eval")]),
        ):
            t0 = time.perf_counter()
            run = subprocess.run([*dijit, *args], capture_output=True, text=True, cwd=ROOT, env=env)
            times[f"{name}_s"] = round(time.perf_counter() - t0, 1)
            if run.returncode != 0:
                raise RuntimeError(f"dijit {name} over the link failed: {run.stderr.strip().splitlines()[-1:]}")
    finally:
        emulator.terminate()
        emulator.wait(timeout=30)
    # The same two steps on build 3 in simulation, without the link: what the link should give.
    sim = ["--build-seed", "3", "--no-progress"]
    for args in (
        ["calibrate", *sim, "--out", str(work / "cal_sim.json")],
        ["evaluate", *sim, "--calibration", str(work / "cal_sim.json"), "--out", str(work / "eval_sim")],
    ):
        run = subprocess.run([*dijit, *args], capture_output=True, text=True, cwd=ROOT, env=env)
        if run.returncode != 0:
            raise RuntimeError(f"dijit {args[0]} in simulation failed: {run.stderr.strip().splitlines()[-1:]}")
    report = json.loads((work / "eval" / "report.json").read_text())
    return {
        **times,
        "homography": _eye_figures(report),
        "simulation": _eye_figures(json.loads((work / "eval_sim" / "report.json").read_text())),
        "build_id": report["build_id"],
        "command": "the README's hardware example (dijit emulator --build 3; calibrate, evaluate --cameras twin), "
        "then the same on build 3 in simulation (dijit calibrate / evaluate --build-seed 3)",
    }


LINE_NOISE_BEFORE = "9b0ebf2"  # the last commit whose frames had no leading delimiter (issue 9)


def line_noise(work: Path) -> dict:
    """Line-noise campaign on this code and on LINE_NOISE_BEFORE's, same machine, same run."""
    before = extract_commit(LINE_NOISE_BEFORE, work / "before", ("hw_bridge", "dijit_gym"))
    script = [sys.executable, str(HERE / "bench_line_noise.py")]
    keep = ("link_timeouts", "ticks_completed", "commands_resent", "tick_latency_ms")
    out = {}
    for label, extra in (("after", []), ("before", ["--code", str(before)])):
        result = _run_json([*script, *extra])
        out[label] = {d: {k: result[d][k] for k in keep} for d in ("no_noise", "host_to_device", "device_to_host")}
    out["before_commit"] = LINE_NOISE_BEFORE
    out["command"] = f"python benchmarks/bench_line_noise.py [--code CHECKOUT_OF_{LINE_NOISE_BEFORE}]"
    return out


SECTIONS = {
    "controller": controller,
    "controller_seeds": controller_seeds,
    "error_budget": error_budget,
    "bench": bench,
    "calibration_bench": calibration_bench,
    "training_bench": training_bench,
    "ppo": ppo,
    "ablations": ablations,
    "pixels_ppo": pixels_ppo,
    "tasks_ppo": tasks_ppo,
    "unit_agents": unit_agents,
    "demo": demo,
    "hardware_link": hardware_link,
    "line_noise": line_noise,
}
# The sections whose figures depend on a calibration (the board it was taken with is recorded).
CALIBRATED_SECTIONS = (
    "controller", "controller_seeds", "error_budget", "calibration_bench", "ablations", "pixels_ppo", "tasks_ppo",
    "unit_agents", "demo", "hardware_link",
)  # fmt: skip
# The sections whose baselines `--baselines` measures again, keeping their agents' recorded scores
# (agents take hours to train; a baseline, minutes).
BASELINE_REFRESH = {
    "ablations": refresh_ablation_homography,
    "pixels_ppo": refresh_homography,
    "tasks_ppo": refresh_baselines,
    "unit_agents": refresh_calibrated,  # the agents trained on identified twins too: they depend on a calibration
}


# ---- bands -------------------------------------------------------------------------------------


def flatten(tree, prefix: str = "") -> dict[str, float]:
    """{dotted.path: number} for every number in the nested dicts (lists and strings skipped)."""
    out = {}
    if isinstance(tree, dict):
        for k, v in tree.items():
            out |= flatten(v, f"{prefix}{k}.")
    elif isinstance(tree, (int, float)) and not isinstance(tree, bool):
        out[prefix[:-1]] = float(tree)
    return out


def _matches(pattern: str, path: str) -> bool:
    from fnmatch import fnmatchcase

    parts, pats = path.split("."), pattern.split(".")
    return len(parts) == len(pats) and all(fnmatchcase(p, q) for p, q in zip(parts, pats, strict=True))


def check_bands(figures: dict, sections=None) -> list[str]:
    """Problems: figures outside their band, and bands of the given sections that match nothing."""
    flat = flatten({k: v for k, v in figures.items() if sections is None or k in sections})
    problems = []
    for pattern, (lo, hi) in BANDS.items():
        if sections is not None and pattern.split(".")[0] not in sections:
            continue
        hits = {p: v for p, v in flat.items() if _matches(pattern, p)}
        if not hits:
            problems.append(f"{pattern}: no such figure")
        for path, value in hits.items():
            if not (math.isfinite(value) and lo <= value <= hi):
                problems.append(f"{path} = {value:g}, outside its band [{lo:g}, {hi:g}] ({pattern})")
    return problems


# ---- what the README quotes --------------------------------------------------------------------


def _pair(eyes: dict, key: str | None = None) -> str:
    """'L / R' to two decimals, from {eye: value} or {eye: {key: value}}."""
    return " / ".join(f"{(eyes[cam] if key is None else eyes[cam][key]):.2f}" for cam in EYES)


def _pct(eyes: dict, key: str) -> str:
    return " / ".join(f"{100 * eyes[cam][key]:.0f}" for cam in EYES)


def _verdict(section: dict, key: str) -> str:
    return "met" if section["pass"][key] else "missed"


def controller_table(f: dict) -> str:
    rows = [
        "| build | homography mean | < 1 deg | < 2 deg | > 12 / < 6 deg bins | after corrective "
        "| lost by ArUco | naive mean | naive after corrective |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for build in CONTROLLER_BUILDS:
        h, n = f["homography"][str(build)], f["naive"][str(build)]
        label = f"{build} (unseen by PPO)" if build in HELD_OUT_BUILDS else str(build)
        lost = " / ".join(str(h[cam]["n_lost"]) for cam in EYES)
        rows.append(
            f"| {label} | {_pair(h, 'primary_mean_deg')} deg | {_pct(h, 'primary_frac_lt_1')} % "
            f"| {_pct(h, 'primary_frac_lt_2')} % | {_pair(h, 'fig5_ratio')}x | {_pair(h, 'corrective_mean_deg')} deg "
            f"| {lost} | {_pair(n, 'primary_mean_deg')} deg | {_pair(n, 'corrective_mean_deg')} deg |"
        )
    return "\n".join(rows)


def controller_seeds_text(seed0: dict, seeds: dict) -> str:
    """The homography over protocol seeds 0-3 on the controller builds, on the mean, left / right."""
    runs = [
        run
        for build in CONTROLLER_BUILDS
        for run in (seed0["homography"][str(build)], *seeds["homography"][str(build)].values())
    ]

    def mean(cam: str, key: str) -> float:
        return statistics.fmean(r[cam][key] for r in runs)

    beyond = sum(r[cam]["out_of_range_plans"] for r in runs for cam in EYES)
    lost = max(r[cam]["n_lost"] for r in runs for cam in EYES)
    beyond_text = "no saccade is planned beyond the" if beyond == 0 else f"{beyond} saccades are planned beyond the"
    return (
        f"{len(runs)} runs of 175 trials an eye) the std / mean is "
        + " / ".join(f"{mean(cam, 'std_over_mean'):.2f}" for cam in EYES)
        + " on the mean, the mean primary error "
        + " / ".join(f"{mean(cam, 'primary_mean_deg'):.2f}" for cam in EYES)
        + f" deg, {beyond_text}\ncalibration and at most {lost} of a run's 175 targets are lost "
        + f"({100 * lost / 175:.1f} %)."
    )


def error_budget_table(variants: dict) -> str:
    """Mean primary error per amplitude bin and overall, left / right, for each variant."""
    rows = ["| variant | < 6 deg | 6-12 deg | > 12 deg | all trials |", "|---|---|---|---|---|"]
    for label, eyes in variants.items():
        bins = [" / ".join(f"{eyes[cam]['bins_deg'][b]:.2f}" for cam in EYES) for b in ("0-6", "6-12", "12+")]
        rows.append(f"| {label} | " + " | ".join(bins) + f" | {_pair(eyes, 'primary_mean_deg')} |")
    return "\n".join(rows)


def twin_version_of(section: dict) -> int:
    """The twin version a section was measured on (files from before it was recorded: 1)."""
    return int(section.get("twin_version", 1))


def record_section(figures: dict, name: str, result: dict, twin_version: int = TWIN_VERSION) -> None:
    """Put a freshly measured section into `figures`, marked with the twin version; a controller
    section of another twin version that it replaces stays, as `controller_twinN`."""
    result["twin_version"] = twin_version
    previous = figures.get(name)
    if name == "controller" and previous is not None and twin_version_of(previous) != twin_version:
        figures[f"controller_twin{twin_version_of(previous)}"] = previous  # for its twin's tables
    figures[name] = result


def controller_of(figures: dict, section: str) -> dict:
    """The controller section measured on the same twin version as `section`."""
    version, current = twin_version_of(figures[section]), figures["controller"]
    return current if twin_version_of(current) == version else figures[f"controller_twin{version}"]


def paper_shape(key: str, cam: str) -> float:
    """The paper's value of a shape-table statistic for one eye (the real head, homography)."""
    from dijit_gym.evaluation.report import PAPER

    eye = PAPER["eyes"][cam]
    primary = eye["primary"]
    return {
        "primary_mean_deg": primary["mean_deg"],
        "primary_frac_lt_1": primary["frac_lt_1"],
        "primary_frac_lt_2": primary["frac_lt_2"],
        "fig5_ratio": primary["bins"]["12+"] / primary["bins"]["0-6"],
        "std_over_mean": primary["std_deg"] / primary["mean_deg"],
        "corrective_mean_deg": eye["corrective"]["mean_deg"],
    }[key]


# Each statistic: its label, format and the target issue 10 set for the twin.
SHAPE_LABELS = {
    "primary_mean_deg": ("mean primary error, deg", "{:.2f}", "paper -0.2 / +0.25"),
    "primary_frac_lt_1": ("share below 1 deg", "{:.0%}", "42-65 %"),
    "primary_frac_lt_2": ("share below 2 deg", "{:.0%}", "75-95 %"),
    "fig5_ratio": ("> 12 deg bin over < 6 deg bin", "{:.2f}", ">= 1.25"),
    "std_over_mean": ("std / mean", "{:.2f}", ">= 0.58"),
    "corrective_mean_deg": ("after the corrective saccade, deg", "{:.2f}", "0.75-1.10"),
}


def shape_table(figures: dict) -> str:
    """The homography's error shape, mean over the controller builds, left / right: the paper, the
    previous twin version (where recorded) and this one."""
    current = figures["controller"]
    version = twin_version_of(current)
    columns = [(f"twin version {version}", current)]
    if f"controller_twin{version - 1}" in figures:
        columns.insert(0, (f"twin version {version - 1}", figures[f"controller_twin{version - 1}"]))

    def mean(section: dict, cam: str, key: str) -> float:
        return statistics.fmean(section["homography"][str(b)][cam][key] for b in CONTROLLER_BUILDS)

    header = "| statistic | paper | target | " + " | ".join(name for name, _ in columns) + " |"
    rows = [header, "|---" * (3 + len(columns)) + "|"]
    for key, (label, fmt, target) in SHAPE_LABELS.items():
        cells = [" / ".join(fmt.format(paper_shape(key, cam)) for cam in EYES), target]
        cells += [" / ".join(fmt.format(mean(section, cam, key)) for cam in EYES) for _, section in columns]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def ppo_table(f: dict, controller: dict, pixels: dict) -> str:
    b0, rnd = f["build0"], controller["random"]["0"]
    primary = " / ".join(f"{b0[c]['primary_mean_deg']:.2f} (sd {b0[c]['primary_sd_deg']:.2f})" for c in EYES)
    held = ", ".join(_pair(f["held_out"][str(b)], "primary_mean_deg").replace(" ", "") for b in HELD_OUT_BUILDS)
    homography = controller["homography"]["0"]
    held_h = ", ".join(
        _pair(controller["homography"][str(b)], "primary_mean_deg").replace(" ", "") for b in HELD_OUT_BUILDS
    )
    return "\n".join(
        [
            "| policy | build 0 primary | build 0 after corrective | unseen builds 100 / 101 / 102 primary |",
            "|---|---|---|---|",
            f"| PPO features, trained on build 0, {f['timesteps'] // 1000}k saccades, mean (sd) over "
            f"{len(f['seeds'])} seeds | {primary} | {_pair(b0, 'corrective_mean_deg')} | {held} |",
            *pixels_rows(pixels, twin_version_of(f)),
            f"| homography, calibrated on each build (twin version {twin_version_of(controller)}) "
            f"| {_pair(homography, 'primary_mean_deg')} | {_pair(homography, 'corrective_mean_deg')} | {held_h} |",
            f"| random actions | {_pair(rnd, 'primary_mean_deg')} | {_pair(rnd, 'corrective_mean_deg')} | |",
        ]
    )


ABLATION_LABELS = {
    "imu_noise_x100": "its IMUs' white noise raised a hundredfold (1 deg per reading), in training and scoring",
    "imu_hidden": "its IMUs hidden (`observe` without `imu`)",
    "backlash_off": "build 0 without backlash (`backlash_deg` 0), in training and scoring",
    "overshoot_off": "build 0 without landing short by a share of the move (`overshoot` 0), in training and scoring",
}


def ablation_table(f: dict, ppo_f: dict, controller: dict) -> str:
    seed0 = ppo_f["per_seed"]["0"]["0"]
    homography = controller["homography"]["0"]
    rows = [
        "| features agent, build 0, 100k saccades, seed 0 | primary | after corrective "
        "| homography on that head, primary |",
        "|---|---|---|---|",
        f"| as trained (the ppo section's seed 0) | {_pair(seed0, 'primary')} | {_pair(seed0, 'corrective')} "
        f"| {_pair(homography, 'primary_mean_deg')} |",
    ]
    for name, label in ABLATION_LABELS.items():
        r = f[name]
        own = r.get("homography", homography)  # the IMU's changes leave the homography's head as it was
        rows.append(
            f"| {label} | {_pair(r, 'primary_mean_deg')} | {_pair(r, 'corrective_mean_deg')} "
            f"| {_pair(own, 'primary_mean_deg')} |"
        )
    return "\n".join(rows)


# Per task: the metrics its table shows, (report key without the eye, label, unit).
TASK_TABLE_METRICS = {
    "pursuit": (
        ("rms_error_deg", "RMS error", "deg"),
        ("within_1deg", "within 1 deg", "%"),
        ("gain", "gain", ""),
        ("catch_up_saccades", "catch-up saccades", ""),
    ),
    "stabilize": (
        ("rms_error_deg", "RMS error", "deg"),
        ("within_1deg", "within 1 deg", "%"),
        ("rms_slip_deg_s", "RMS slip", "deg/s"),
    ),
    "search": (
        ("success", "success", "%"),
        ("time_to_fixate_s", "time to fixate", "s"),
        ("neck_travel_deg", "neck travel", "deg"),
    ),
}


def _task_cell(scores: dict, key: str, unit: str) -> str:
    """One metric's mean, or both eyes' (`left_KEY`, `right_KEY`) to the same precision; n/a where
    no episode had it (a time to fixate without a success)."""
    keys = [key] if key in scores or f"left_{key}" not in scores else [f"{cam}_{key}" for cam in EYES]
    values = [scores.get(k) for k in keys]
    if any(v is None for v in values):
        return "n/a"
    if unit == "%":
        return " / ".join(f"{100 * v:.0f}" for v in values) + " %"
    digits = 0 if max(abs(v) for v in values) >= 10 else 2
    return (" / ".join(f"{v:.{digits}f}" for v in values) + f" {unit}").rstrip()


def task_bench_text(tasks: dict) -> str:
    ref, pursuit, stabilize, search = (tasks[k] for k in ("fixation_frames", "pursuit", "stabilize", "search"))
    return (
        f"`{pursuit['env_id']}` {pursuit['per_s']:.0f} steps/s and `{stabilize['env_id']}` {stabilize['per_s']:.0f}\n"
        f"beside the fixation env's {ref['per_s']:.0f}: {pursuit['vs_fixation_frames_median_round']:.2f}x and "
        f"{stabilize['vs_fixation_frames_median_round']:.2f}x on the median round; `{search['env_id']}`\n"
        f"{search['per_s']:.0f} ticks/s, {search['vs_fixation_frames_median_round']:.1f}x"
    )


def pixels_rows(f: dict, table_twin: int) -> list[str]:
    """The image-only agent's rows of the PPO table: over seeds on build 0, and over builds 1-16;
    measured on another twin version than the table's, they say so and give that twin's homography."""
    s, over = f["summary"], f["over_builds"]
    primary = " / ".join(f"{s[c]['primary_mean_deg']:.2f} (sd {s[c]['primary_sd_deg']:.2f})" for c in EYES)
    held = ", ".join(_pair(over["builds"][str(b)], "primary_mean_deg").replace(" ", "") for b in HELD_OUT_BUILDS)
    twin = f"; twin version {twin_version_of(f)}" if twin_version_of(f) != table_twin else ""
    homography = f", where the homography had {_pair(f['homography'], 'primary_mean_deg')}" if twin else ""
    return [
        f"| PPO pixels (eye images and motor values only), trained on build 0, {f['timesteps'] // 1000}k saccades, "
        f"mean (sd) over {len(f['seeds'])} seeds{twin}{homography} | {primary} | {_pair(s, 'corrective_mean_deg')} | |",
        f"| PPO pixels, trained on builds 1-16, {over['timesteps'] // 1000}k saccades, seed 0{twin} | | | {held} |",
    ]


def pixels_ablation_table(f: dict) -> str:
    """The pixels preset over seeds and at its checkpoints, its ablations, and the homography on the same trials."""
    home = f["homography"]

    def mean_of(runs: list, stage: str) -> dict:
        return {c: statistics.fmean(r[c][f"{stage}_mean_deg"] for r in runs) for c in EYES}

    def row(policy: str, runs: list, wall_s: float | None = None) -> str:
        primary = mean_of(runs, "primary")
        below = " / ".join(f"{round(100 * (1 - primary[c] / home[c]['primary_mean_deg']))}" for c in EYES)
        wall = "" if wall_s is None else f"{wall_s / 60:.0f} min"
        return f"| {policy} | {_pair(primary)} | {below} % | {_pair(mean_of(runs, 'corrective'))} | {wall} |"

    seeds = f["seeds"]
    rows = [
        "| pixels agent, build 0 | primary | below the homography | after corrective | training |",
        "|---|---|---|---|---|",
        row(
            f"the preset, {f['timesteps'] // 1000}k saccades, mean of {len(seeds)} seeds",
            [r["final"] for r in seeds.values()],
            f["train_wall_s_mean"],
        ),
        row("the preset, seed 0", [seeds["0"]["final"]], seeds["0"]["train_wall_s"]),
    ]
    for steps in sorted({int(k) for r in seeds.values() for k in r["checkpoints"]}):
        runs = [r["checkpoints"][str(steps)] for r in seeds.values() if str(steps) in r["checkpoints"]]
        rows.append(row(f"its checkpoint at {steps // 1000}k saccades, mean of {len(runs)} seeds", runs))
    for name in pixels_ablation_order(f["ablations"]):
        r = f["ablations"][name]
        rows.append(row(f"{PIXELS_ABLATION_LABELS.get(name, name)}, seed 0", [r["final"]], r["train_wall_s"]))
    rows.append(
        f"| homography, calibrated on build 0 (the same trials) | {_pair(home, 'primary_mean_deg')} | "
        f"| {_pair(home, 'corrective_mean_deg')} | |"
    )
    return "\n".join(rows)


def task_agents_table(f: dict) -> str:
    """Each task's PPO agent beside its baseline on the same episodes (left / right where per eye)."""
    rows = ["| task | policy | scores (left / right where per eye) |", "|---|---|---|"]
    for task, metrics in TASK_TABLE_METRICS.items():
        r = f[task]
        ppo = f"PPO, {round(r['timesteps'], -4) / 1000:.0f}k steps ({r['train_wall_s'] / 60:.0f} min)"
        for policy, scores in ((ppo, r["ppo"]), (r["baseline_policy"], r["baseline"])):
            cells = "; ".join(f"{label} {_task_cell(scores, key, unit)}" for key, label, unit in metrics)
            rows.append(f"| {r['env_id']} | {policy} | {cells} |")
    return "\n".join(rows)


def unit_agents_table(f: dict) -> str:
    """Per simulated unit: the homography on it, the agents scored on it (over the protocol seeds)."""
    rows = [
        "| build (the unit) | homography, calibrated on the unit "
        "| agent trained on the identified twin (sd) | below the homography | agent trained on the unit itself (sd) "
        "| the first over the second | agent trained on builds 1-16 (sd) |",
        "|---|---|---|---|---|---|---|",
    ]
    for build, r in f["builds"].items():
        below = " / ".join(f"{100 * r['unit_agent_below_homography'][cam]:.0f}" for cam in EYES)
        over = " / ".join(f"{r['unit_agent_over_true_agent'][cam]:.2f}" for cam in EYES)
        mean = {"homography": _pair(r["homography"], "primary_mean_deg")}
        for k in ("unit_agent", "true_agent", "distribution_agent"):
            if k in r:
                mean[k] = f"{_pair(r[k], 'primary_mean_deg')} ({_pair(r[k], 'primary_sd_deg')})"
        spread = mean.get("distribution_agent", "(trained on it)")
        rows.append(
            f"| {build} | {mean['homography']} | {mean['unit_agent']} | {below} % "
            f"| {mean['true_agent']} | {over}x | {spread} |"
        )
    return "\n".join(rows)


def unit_twin_table(f: dict) -> str:
    """Per simulated unit: the homography calibrated and scored on it and on its identified twin, over
    the protocol seeds, and how far apart."""
    seeds = f["protocol_seeds"]
    label = f"protocol seeds {seeds[0]}-{seeds[-1]}"
    rows = [
        f"| build (the unit) | homography on the unit, {label} (sd of one seed) | on the identified twin (sd) "
        "| identified twin minus unit (standard error) |",
        "|---|---|---|---|",
    ]
    for build, r in f["builds"].items():
        true, ident = r["homography"], r["homography_identified"]
        cells = [f"{_pair(x, 'primary_mean_deg')} ({_pair(x, 'primary_sd_deg')})" for x in (true, ident)]
        apart = " / ".join(f"{r['homography_identified_minus_true_deg'][cam]:+.2f}" for cam in EYES)
        se = " / ".join(f"{r['homography_identified_minus_true_se_deg'][cam]:.2f}" for cam in EYES)
        rows.append(f"| {build} | {cells[0]} | {cells[1]} | {apart} ({se}) |")
    return "\n".join(rows)


def bench_table(f: dict) -> str:
    t = f["targets"]
    goals = {
        "features": (f"at most {t['features_overhead_ratio_max']:g}x", "features_overhead"),
        "pixels": (f"at least {t['pixels_env_steps_per_s_min']:g} steps/s", "pixels_rate"),
    }
    rows = ["| mode | env steps/s | floor steps/s | env time / floor | target |", "|---|---|---|---|---|"]
    for loop, suffix in (("c", ""), ("python", ", numpy tick loop")):
        for mode in ("features", "pixels"):
            r = f[loop][mode]
            goal, key = goals[mode]
            verdict = f"{goal}: {'met' if f[loop]['pass'][key] else 'missed'}" if loop == "c" else ""
            name = "pixels (84x84, both eyes)" if mode == "pixels" else mode
            rows.append(
                f"| {name}{suffix} | {r['env_steps_per_s']:.0f} | {r['floor_steps_per_s']:.0f} "
                f"| {r['overhead_ratio']:.2f}x | {verdict} |"
            )
    return "\n".join(rows)


def hardware_link_text(f: dict) -> str:
    return (
        f"the calibration took {f['calibrate_s']:.0f} s over the link, the evaluation "
        f"{f['evaluate_s'] / 60:.1f} min;\nhomography on build 3 over the link: "
        f"{_pair(f['homography'], 'primary_mean_deg')} deg mean primary error, left / right; the same steps in\n"
        f"simulation: {_pair(f['simulation'], 'primary_mean_deg')} deg"
    )


def line_noise_table(f: dict) -> str:
    def cell(r: dict) -> tuple[str, str]:
        timeouts = f"{r['link_timeouts']} ({r['ticks_completed']} ticks, {r['commands_resent']} resent)"
        latency = r["tick_latency_ms"]
        return timeouts, f"{latency['p50']:.1f} ms ({latency['p90']:.1f})"

    rows = [
        "| direction, 50 bursts/s | before: link timeouts in 4 s | before: tick median (p90) "
        "| after: link timeouts in 4 s | after: tick median (p90) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for key, label in (
        ("no_noise", "none (floor)"),
        ("host_to_device", "host -> device"),
        ("device_to_host", "device -> host"),
    ):
        rows.append("| " + " | ".join([label, *cell(f["before"][key]), *cell(f["after"][key])]) + " |")
    return "\n".join(rows)


def quotes(figures: dict) -> dict[str, tuple[str, str]]:
    """Each text the docs quote from the recorded figures: {name: (file, text)}; the file contains it."""
    v = figures["error_budget"]["variants"]
    cal, bench, demo_f, ppo_f = figures["calibration_bench"], figures["bench"], figures["demo"], figures["ppo"]
    train = figures["training_bench"]
    readme = {
        "controller table": controller_table(figures["controller"]),
        "shape table": shape_table(figures),
        "ppo table": ppo_table(ppo_f, controller_of(figures, "ppo"), figures["pixels_ppo"]),
        "bench table": bench_table(bench),
        "error budget": error_budget_table(v),
        "render floor": f"{bench['c']['pixels']['render_floor_ms_per_image']:.2f} ms per 84x84 image",
        "steps": (
            f"{bench['c']['features']['ticks_per_step']:.1f} ticks of 60 Hz on average, homing moves included);\n"
            f"a pixels step needs {bench['c']['pixels']['frames_per_step']:.1f} frames on average"
        ),
        "calibration bench": (
            f"takes {cal['calibration_s']:.1f} s, {cal['ratio_to_floor']:.2f}x its floor ({cal['floor_s']:.1f} s; "
            f"targets: {cal['targets']['calibration_s']:g} s {_verdict(cal, 'calibration_s')}, "
            f"{cal['targets']['ratio_to_floor']:g}x {_verdict(cal, 'ratio_to_floor')})"
        ),
        "saccade time": f"{cal['saccade_ms_median']:.2f} ms median (target 1 ms: {_verdict(cal, 'saccade_ms')}",
        "ppo training time": f"{ppo_f['train_wall_s_mean']:.0f} s of training per seed",
        "demo time": (
            f"{demo_f['total_s'] / 60:.1f} minutes here, {demo_f['ppo_train_s'] / 60:.1f} of them PPO training"
        ),
    }
    seeds = "; ".join(
        f"seed {seed}: {_pair(r['0'], 'primary')} ({_pair(r['0'], 'corrective')})"
        for seed, r in ppo_f["per_seed"].items()
    )
    rows = [
        f"| {agent} ({n} envs) | {train[agent]['env_random_actions_steps_per_s']:.0f} steps/s "
        f"| {train[agent]['env_small_actions_steps_per_s']:.0f} | {train[agent]['train_steps_per_s']:.0f} steps/s | | |"
        for agent, n in (("features", 16), ("pixels", 8))
    ]
    readme["hardware link"] = hardware_link_text(figures["hardware_link"])
    readme["controller over seeds"] = controller_seeds_text(figures["controller"], figures["controller_seeds"])
    agents_md = {"ppo seeds": seeds, "training bench": "\n".join(rows)}
    agents_md["pixels ablations"] = pixels_ablation_table(figures["pixels_ppo"])
    agents_md["ablations"] = ablation_table(figures["ablations"], ppo_f, controller_of(figures, "ablations"))
    readme["task agents table"] = task_agents_table(figures["tasks_ppo"])
    readme["unit agents table"] = unit_agents_table(figures["unit_agents"])
    readme["unit twin table"] = unit_twin_table(figures["unit_agents"])
    readme["task bench"] = task_bench_text(bench["tasks"])
    hardware_md = {"line noise table": line_noise_table(figures["line_noise"])}
    side = train["pixels_side_by_side"]
    verdict = "met" if side["ratio"] >= side["target_ratio"] else "missed"
    performance_md = {
        "pixels training side by side": (
            f"{side['before_steps_per_s']:.1f} steps/s before, {side['after_steps_per_s']:.1f} after: "
            f"{side['ratio']:.2f}x (target {side['target_ratio']:g}x: {verdict})"
        )
    }
    return (
        {name: ("README.md", text) for name, text in readme.items()}
        | {name: ("docs/agents.md", text) for name, text in agents_md.items()}
        | {name: ("docs/hardware.md", text) for name, text in hardware_md.items()}
        | {name: ("docs/performance.md", text) for name, text in performance_md.items()}
    )


# ---- main --------------------------------------------------------------------------------------


def parse_sections(text: str | None) -> list[str]:
    if text is None:
        return list(SECTIONS)
    names = [s.strip() for s in text.split(",") if s.strip()]
    unknown = [s for s in names if s not in SECTIONS]
    if unknown or not names:
        raise ValueError(f"--only takes sections among {', '.join(SECTIONS)}, got {text!r}")
    return names


def _utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def check_baseline_refresh(figures: dict, sections: list[str]) -> None:
    """Refuse `--baselines` for sections without baselines to refresh, absent from the file, or
    measured on another twin version (their agents would be scored on another twin)."""
    for name in sections:
        if name not in BASELINE_REFRESH:
            raise ValueError(f"--baselines takes sections among {', '.join(BASELINE_REFRESH)}, got {name!r}")
        if name not in figures:
            raise ValueError(f"--baselines: {name} is not in the output file: measure it whole first")
        if twin_version_of(figures[name]) != TWIN_VERSION:
            raise ValueError(
                f"--baselines: {name} was measured on twin version {twin_version_of(figures[name])}, "
                f"this is {TWIN_VERSION}: measure it whole"
            )


def run_section(figures: dict, name: str, work: Path, out: Path, baselines: bool = False) -> None:
    """Measure one section into `figures` (with `baselines`, only its baselines, the rest kept
    with its own time and machine) and save the whole file at once (each section is kept as soon
    as it is done)."""
    t0 = time.perf_counter()
    machine = machine_info()
    (work / name).mkdir(parents=True, exist_ok=True)
    if baselines:
        result = BASELINE_REFRESH[name](figures[name], work / name)
        result["baselines_remeasured"] = {
            "wall_s": round(time.perf_counter() - t0, 1),
            "machine": machine,
            "measured_utc": _utc_now(),
        }
    else:
        result = SECTIONS[name](work / name)
        result.pop("baselines_remeasured", None)
        result["section_wall_s"] = round(time.perf_counter() - t0, 1)
        result["machine"] = machine
        result["measured_utc"] = _utc_now()
    result["calibration_board"] = BOARD.tag  # every calibration of the run was taken with it
    record_section(figures, name, result)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_file = out.with_suffix(".tmp")
    tmp_file.write_text(json.dumps(figures, indent=1, sort_keys=True) + "\n")
    tmp_file.replace(out)
    print(f"{name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default=None, help=f"comma-separated sections among: {', '.join(SECTIONS)}")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"JSON file (default: {DEFAULT_OUT})")
    parser.add_argument("--work", type=Path, default=None, help="keep run folders here (default: a temporary one)")
    parser.add_argument(
        "--baselines",
        action="store_true",
        help=f"with --only among {', '.join(BASELINE_REFRESH)}: only the baselines again, the agents' scores kept",
    )
    parser.add_argument("--markdown", action="store_true", help="print what the README quotes from --out; run nothing")
    args = parser.parse_args(argv)
    if args.markdown:
        for name, (file, text) in quotes(json.loads(args.out.read_text())).items():
            print(f"<!-- {file}: {name} -->\n{text}\n")
        return 0
    figures = json.loads(args.out.read_text()) if args.out.exists() else {}
    try:
        if args.baselines and args.only is None:
            raise ValueError(f"--baselines needs --only, among {', '.join(BASELINE_REFRESH)}")
        sections = parse_sections(args.only)
        if args.baselines:
            check_baseline_refresh(figures, sections)
    except ValueError as e:
        print(f"figures.py: {e}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryDirectory() as cache:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        # Every calibration made afresh by this checkout, as on a new clone: a calibration in the
        # user cache carries its build id and twin version but not the code that took it, and one
        # taken while a twin version was being built would otherwise be reused.
        before = os.environ.get("DIJIT_GYM_CACHE")
        os.environ["DIJIT_GYM_CACHE"] = cache
        try:
            for name in sections:
                run_section(figures, name, work, args.out, baselines=args.baselines)
        finally:
            if before is None:
                os.environ.pop("DIJIT_GYM_CACHE", None)
            else:
                os.environ["DIJIT_GYM_CACHE"] = before
    problems = check_bands(figures, sections)
    for p in problems:
        print(f"out of band: {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
