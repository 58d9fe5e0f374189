"""The figures the README quotes: recorded in benchmarks/results/figures.json, each in its band.

Fast: the recorded file covers every band, every figure lies in its band, and README.md and
docs/agents.md contain each quoted text as the recorded figures give it. Slow: each section run afresh.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import load_benchmark

ROOT = Path(__file__).resolve().parents[1]
figures = load_benchmark("figures")


@pytest.fixture(scope="module")
def recorded():
    return json.loads(figures.DEFAULT_OUT.read_text())


def test_every_section_is_recorded_and_every_figure_lies_in_its_band(recorded):
    kept = {f"controller_twin{v}" for v in range(figures.TWIN_VERSION)}  # older twins' controllers
    assert set(figures.SECTIONS) <= set(recorded) <= set(figures.SECTIONS) | kept
    assert figures.check_bands(recorded) == []


def test_every_calibrated_section_was_measured_with_the_default_board(recorded):
    """A calibration with another board sees other views and corners: such a section is stale."""
    stale = [n for n in figures.CALIBRATED_SECTIONS if recorded[n].get("calibration_board") != figures.BOARD.tag]
    assert stale == [], f"calibrated with another board than {figures.BOARD.tag}: {stale}"


def test_a_section_of_an_older_twin_compares_with_that_twins_controller():
    recorded = {"controller": {"homography": "v1"}, "ppo": {}}  # neither says its version: 1
    figures.record_section(recorded, "controller", {"homography": "v2"}, twin_version=2)
    assert recorded["controller_twin1"] == {"homography": "v1"} and recorded["controller"]["twin_version"] == 2
    assert figures.controller_of(recorded, "ppo")["homography"] == "v1"
    figures.record_section(recorded, "ppo", {}, twin_version=2)
    assert figures.controller_of(recorded, "ppo")["homography"] == "v2"
    figures.record_section(recorded, "controller", {"homography": "v2, again"}, twin_version=2)
    assert recorded["controller_twin1"] == {"homography": "v1"}  # the same twin's rerun replaces it


def test_the_docs_quote_the_recorded_figures(recorded):
    docs = {}
    missing = []
    for name, (file, text) in figures.quotes(recorded).items():
        docs.setdefault(file, (ROOT / file).read_text())
        if text not in docs[file]:
            missing.append(f"{file}: {name}")
    assert missing == [], f"not quoted as recorded: {missing} (python benchmarks/figures.py --markdown)"


def test_ppo_figures_come_from_at_least_three_seeds(recorded):
    ppo = recorded["ppo"]
    assert len(ppo["seeds"]) >= 3 and len(ppo["per_seed"]) == len(ppo["seeds"])
    left = [s["0"]["left"]["primary"] for s in ppo["per_seed"].values()]
    assert ppo["build0"]["left"]["primary_mean_deg"] == pytest.approx(sum(left) / len(left), abs=1e-3)


def test_a_figure_outside_its_band_is_reported():
    broken = {"controller": {"naive": {"0": {"left": {"primary_mean_deg": 9.0}}}}}
    problems = figures.check_bands(broken, ["controller"])
    assert any("controller.naive.0.left.primary_mean_deg = 9" in p for p in problems)
    assert any("no such figure" in p for p in problems)  # the homography's bands match nothing here


def test_unknown_sections_are_refused():
    with pytest.raises(ValueError, match="--only takes sections among"):
        figures.parse_sections("controller,bogus")
    assert figures.parse_sections("bench, ppo") == ["bench", "ppo"]


def test_baselines_alone_are_refused_where_there_is_no_recorded_section_of_this_twin(tmp_path, capsys):
    out = tmp_path / "figures.json"
    out.write_text(json.dumps({"tasks_ppo": {"twin_version": figures.TWIN_VERSION - 1}}))
    cases = [
        (["--baselines"], "--baselines needs --only"),
        (["--baselines", "--only", "controller"], "--baselines takes sections among ablations, pixels_ppo, tasks_ppo"),
        (["--baselines", "--only", "pixels_ppo"], "pixels_ppo is not in the output file"),
        (["--baselines", "--only", "tasks_ppo"], f"measured on twin version {figures.TWIN_VERSION - 1}"),
    ]
    for argv, message in cases:
        assert figures.main([*argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert json.loads(out.read_text()) == {"tasks_ppo": {"twin_version": figures.TWIN_VERSION - 1}}


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.parametrize(
    "section",
    # tasks_ppo trains three agents of 0.3-1M steps (about 2 h on 2 cores), pixels_ppo six pixels
    # agents of 100k saccades (about 3-4 h), unit_agents 21 features agents of 100k (0.6-3 h)
    [
        pytest.param(s, marks=pytest.mark.timeout(14400)) if s in ("tasks_ppo", "pixels_ppo", "unit_agents") else s
        for s in figures.SECTIONS
    ],
)
def test_a_fresh_run_of_each_section_lies_in_its_bands(section, tmp_path):
    out = tmp_path / "figures.json"
    run = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "figures.py"), "--only", section, "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert figures.check_bands(json.loads(out.read_text()), [section]) == []
