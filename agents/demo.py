"""`dijit demo`: the main job end to end on defaults that finish in minutes.

Renders both eye views of one simulated build, calibrates it, scores the homography and the
naive controllers on the paper's protocol (tables beside the paper's numbers), then trains a
features PPO agent on a short budget and ends with the comparison: a Markdown table and charts
(learning curve, error per policy and amplitude bin).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

BASELINES = ("homography", "naive")
# Most of the demo's time (minutes; it scales with the CPU's speed); already below the homography's error.
DEMO_TIMESTEPS = 100_000


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="render, calibrate, evaluate, train PPO and compare on one build")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default: out/demo)")
    p.add_argument("--build-seed", type=int, default=0, help="the simulated unit (default: 0)")
    p.add_argument(
        "--timesteps",
        type=int,
        default=DEMO_TIMESTEPS,
        help=f"PPO training budget in saccades (default {DEMO_TIMESTEPS}; 0 skips PPO)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dijit_gym.atomic import check_output_dir
    from dijit_gym.commands import render
    from dijit_gym.evaluation.evaluate import evaluate
    from dijit_gym.evaluation.report import markdown_table

    if args.timesteps < 0:
        raise ValueError(f"--timesteps must be >= 0, got {args.timesteps}")
    check_output_dir(args.out, "demo folder", replaceable=lambda _: True)  # its parts are replaced one by one
    args.out.mkdir(parents=True, exist_ok=True)
    render.run(
        argparse.Namespace(
            out=args.out / "eyes.png",
            build=str(args.build_seed),
            size=(640, 432),
            scene="target",
            pan=0,
            tilt=0,
        )
    )
    for policy in BASELINES:
        report, out_dir = evaluate(policy, build=args.build_seed, out_dir=args.out / policy)
        print(markdown_table(report))
        print(f"(report.json, report.md and amplitude_vs_error.png in {out_dir})\n")
    if args.timesteps:
        _train_and_compare(args)
    return 0


def _train_and_compare(args: argparse.Namespace) -> None:
    import agents
    from agents.compare import compare, markdown
    from dijit_gym.evaluation.comparison_plots import save_bin_chart, save_learning_curves

    agent_dir = args.out / "ppo_features"
    config = dataclasses.replace(
        agents.preset("features"), build_seeds=(args.build_seed,), total_timesteps=args.timesteps
    )
    print(f"training the features PPO agent for {args.timesteps} saccades on build {args.build_seed} ...")
    agents.train(config, agent_dir, overwrite=True)  # the demo's own folder: a rerun replaces it
    compare_dir = args.out / "comparison"
    # The baselines' trials were scored above (the protocol's trials come before its repeatability
    # test): their reports are reused, only the agent is scored now.
    earlier = {name: args.out / name for name in BASELINES}
    rows = compare([agent_dir], [args.build_seed], compare_dir, baselines=BASELINES, reuse=earlier, progress=True)
    print(markdown(rows))
    # compare() writes one report folder per policy: NAME_BUILD, NAME the agent folder's name.
    names = [Path(row["policy"].removeprefix("ppo:")).name for row in rows]
    reports = {
        name: json.loads((compare_dir / f"{name}_{args.build_seed}" / "report.json").read_text()) for name in names
    }
    bins = save_bin_chart(reports, compare_dir / "error_per_bin.png")
    curve_file = agent_dir / "learning_curve.json"
    curve = json.loads(curve_file.read_text()) if curve_file.exists() else []
    levels = {
        f"{r['policy']} (calibrated)" if r["policy"] == "homography" else r["policy"]: (
            r["left_primary_deg"] + r["right_primary_deg"]
        )
        / 2
        for r in rows
        if r["policy"] in BASELINES
    }
    curves = save_learning_curves({"PPO features": curve}, compare_dir / "learning_curve.png", levels)
    print(f"comparison.md, comparison.json, {bins.name} and {curves.name} in {compare_dir}")
