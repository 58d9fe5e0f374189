"""Score trained agents beside the homography controller on the paper's protocol, per build.

Uses the evaluation harness (`dijit_gym.evaluation.evaluate`) for every policy, so an agent and a
baseline are scored by the same code on the same trials; writes one report folder per
(policy, build) and `comparison.json` / `comparison.md` with the mean error of each eye, after
the primary saccade and after the corrective one. The folder is written whole (see
`dijit_gym.atomic.folder_written_whole`); an earlier comparison there is replaced.
"""

from __future__ import annotations

import json
from pathlib import Path

from agents.io import atomic_write_text
from dijit_gym.atomic import check_output_dir, folder_written_whole

COMPARISON_NAME = "comparison.json"


def check_comparison_dir(out_dir) -> Path:
    """OutputPathError unless `out_dir` is new, empty or an earlier comparison."""
    return check_output_dir(out_dir, "comparison folder", replaceable=lambda p: (p / COMPARISON_NAME).is_file())


EVAL_ENV_KEYS = ("max_delta_deg", "neck", "obs_image_size")  # what must match the training env


def agent_env_kwargs(config) -> dict:
    return {k: v for k, v in config.env_kwargs.items() if k in EVAL_ENV_KEYS}


def _row(policy: str, build, report: dict, trained_on) -> dict:
    eyes = report["eyes"]
    return {
        "policy": policy,
        "build": build,
        "build_id": report["build_id"],
        "seen_in_training": trained_on,
        **{
            f"{cam}_{stage}_deg": float(eyes[cam][stage]["mean_deg"])
            for cam in ("left", "right")
            for stage in ("primary", "corrective")
        },
    }


def compare(
    agent_dirs: list,
    builds: list,
    out_dir,
    *,
    baselines=("homography", "naive"),
    trials=(91, 84),
    seed: int = 0,
    progress: bool = False,
) -> list[dict]:
    """Every agent and baseline on every build (repeatability skipped); rows of mean errors."""
    from agents.config import POLICY_PREFIX, read_config_file
    from dijit_gym.evaluation.evaluate import evaluate
    from dijit_gym.evaluation.protocol import ProtocolConfig

    out_dir = check_comparison_dir(out_dir)
    configs = {str(a): read_config_file(Path(a) / "config.json") for a in agent_dirs}  # refused now, not later
    protocol = ProtocolConfig(n_home=trials[0], n_previous=trials[1], repeat_positions=0, repeats=0, seed=seed)
    rows = []
    with folder_written_whole(out_dir) as work:
        for build in builds:
            for name in baselines:
                report, _ = evaluate(
                    name, build=build, out_dir=work / f"{name}_{build}", config=protocol, progress=progress
                )
                rows.append(_row(name, build, report, None))
            for agent_dir in agent_dirs:
                config, summary = configs[str(agent_dir)]
                label = f"{POLICY_PREFIX[config.engine]}:{agent_dir}"
                report, _ = evaluate(
                    label,
                    build=build,
                    out_dir=work / f"{Path(agent_dir).name}_{build}",
                    config=protocol,
                    obs_mode=config.obs_mode,
                    image_size=config.image_size,
                    env_kwargs=agent_env_kwargs(config),
                    progress=progress,
                )
                seen = report["build_id"] in summary.get("build_ids", {}).values()
                rows.append(_row(label, build, report, seen))
        atomic_write_text(work / COMPARISON_NAME, json.dumps(rows, indent=1) + "\n")
        atomic_write_text(work / "comparison.md", markdown(rows))
    return rows


def markdown(rows: list[dict]) -> str:
    lines = [
        "| policy | build | trained on it | left primary | right primary | left corrective | right corrective |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        seen = "n/a" if r["seen_in_training"] is None else ("yes" if r["seen_in_training"] else "no")
        lines.append(
            f"| {r['policy']} | {r['build']} | {seen} "
            f"| {r['left_primary_deg']:.2f} | {r['right_primary_deg']:.2f} "
            f"| {r['left_corrective_deg']:.2f} | {r['right_corrective_deg']:.2f} |"
        )
    return (
        "\n".join(lines) + "\n\nMean error (deg) over the paper's 175 trials; corrective: the paper's rule "
        "(a second saccade only where the primary error exceeds 1 deg).\n"
    )
