"""Score trained agents beside the homography controller on the paper's protocol, per build.

Uses the evaluation harness (`dijit_gym.evaluation.evaluate`) for every policy, so an agent and a
baseline are scored by the same code on the same trials; writes one report folder per
(policy, build) and `comparison.json` / `comparison.md` with the mean error of each eye, after
the primary saccade and after the corrective one. The folder is written whole (see
`dijit_gym.atomic.folder_written_whole`); an earlier comparison there is replaced.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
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
    reuse: dict | None = None,
    progress: bool = False,
) -> list[dict]:
    """Every agent and baseline on every build (repeatability skipped); rows of mean errors.

    `reuse` maps a baseline's name to the report folder of an earlier evaluation of it on the
    one build given, with the same trials (its repeatability may differ: the trials come first
    and do not depend on it); that report is copied in instead of evaluating the baseline again.
    """
    from agents.config import POLICY_PREFIX, read_config_file
    from dijit_gym.evaluation.evaluate import evaluate
    from dijit_gym.evaluation.protocol import ProtocolConfig

    out_dir = check_comparison_dir(out_dir)
    configs = {str(a): read_config_file(Path(a) / "config.json") for a in agent_dirs}  # refused now, not later
    protocol = ProtocolConfig(n_home=trials[0], n_previous=trials[1], repeat_positions=0, repeats=0, seed=seed)
    reused = {name: _reusable_report(name, Path(folder), builds, protocol) for name, folder in (reuse or {}).items()}
    rows = []
    with folder_written_whole(out_dir) as work:
        for build in builds:
            for name in baselines:
                if name in reused:
                    shutil.copytree(reuse[name], work / f"{name}_{build}")
                    report = reused[name]
                else:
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


def _reusable_report(name: str, folder: Path, builds: list, protocol) -> dict:
    """The report in `folder`, or ValueError unless it is `name`'s on the one build with `protocol`'s trials."""
    from dijit_gym.evaluation.evaluate import REPORT_NAME
    from dijit_gym.sim import TWIN_VERSION

    path = folder / REPORT_NAME
    if not path.is_file():
        raise ValueError(f"no report to reuse for {name!r}: {path} does not exist")
    report = json.loads(path.read_text())
    trial_keys = [f.name for f in dataclasses.fields(protocol) if not f.name.startswith("repeat")]
    ours = dataclasses.asdict(protocol)
    theirs = report.get("protocol", {})
    differs = [k for k in trial_keys if json.loads(json.dumps(ours[k])) != theirs.get(k)]
    problems = [
        f"policy {report.get('policy')!r}" if report.get("policy") != name else "",
        f"builds {builds} (reuse is for one build, the report's: {report.get('build_seed')})"
        if list(builds) != [report.get("build_seed")]
        else "",
        f"twin version {report.get('twin_version')} (this twin: {TWIN_VERSION})"
        if report.get("twin_version") != TWIN_VERSION
        else "",
        f"protocol {', '.join(differs)}" if differs else "",
    ]
    problems = [p for p in problems if p]
    if problems:
        raise ValueError(f"cannot reuse {path} for {name!r}: it differs in {'; '.join(problems)}")
    return report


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
