"""benchmarks/unit_agents.py (figures.py's unit_agents section): bad options refused before any
work, which runs count as finished (benchmarks/agent_runs.py), and the figures taken over seeds. The section itself runs
in tests/test_figures.py's slow fresh run."""

import pytest

from conftest import load_benchmark

unit_agents = load_benchmark("unit_agents")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--builds", "0,x"], "--builds takes integers >= 0"),
        (["--builds", ""], "--builds takes integers >= 0"),
        (["--seeds", "-1"], "--seeds takes integers >= 0"),
        (["--timesteps", "0"], "--timesteps takes an integer >= 1"),
    ],
)
def test_bad_options_are_refused_in_one_line_before_any_work(argv, message, tmp_path, capsys):
    work = tmp_path / "work"
    assert unit_agents.main(["--work", str(work), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not work.exists()


def test_only_a_run_whose_training_ended_on_this_twin_counts_as_finished(tmp_path):
    """agent_runs.finished_run, which unit_agents.py (any config) and the other sections (their
    own config) use to score a finished run again instead of retraining it."""
    import agents
    from agents.config import save_config
    from dijit_gym import TWIN_VERSION

    finished_run = load_benchmark("agent_runs").finished_run
    run = tmp_path / "run"
    assert finished_run(run) is None
    run.mkdir()
    (run / "config.json").write_text("{not json")
    assert finished_run(run) is None
    config = agents.preset("features")
    save_config(config, run / "config.json", summary={"status": "training"})
    assert finished_run(run) is None
    save_config(config, run / "config.json", summary={"status": "done", "twin_version": TWIN_VERSION - 1})
    assert finished_run(run) is None  # an agent of another twin: trained again
    save_config(config, run / "config.json", summary={"status": "done"})
    assert finished_run(run)["status"] == "done"
    assert finished_run(run, config) is not None
    assert finished_run(run, agents.preset("pixels")) is None  # another config: trained again


def test_figures_over_seeds_and_against_each_other():
    per_seed = {"0": {"left": 0.7, "right": 0.9}, "1": {"left": 0.8, "right": 0.9}}
    over = unit_agents.over_seeds(per_seed)
    assert over["left"]["primary_mean_deg"] == pytest.approx(0.75)
    assert over["left"]["primary_sd_deg"] == pytest.approx(0.0707107, abs=1e-6)
    assert over["right"]["primary_sd_deg"] == 0.0 and over["left"]["per_seed"] == {"0": 0.7, "1": 0.8}
    homography = {"left": {"primary_mean_deg": 1.0}, "right": {"primary_mean_deg": 1.2}}
    below = unit_agents.per_eye(over, homography, unit_agents.share_below)
    assert below == {"left": pytest.approx(0.25), "right": pytest.approx(0.25)}
    assert unit_agents.run_name(("unit", 2, 1)) == "unit_build2_seed1"
    assert unit_agents.run_name(("distribution", None, 0)) == "distribution_seed0"


def test_the_twin_check_takes_the_standard_error_of_a_difference_of_means_over_protocol_seeds():
    true = unit_agents.over_seeds({"0": {"left": 1.0, "right": 1.1}, "1": {"left": 1.2, "right": 1.1}})
    ident = unit_agents.over_seeds({"0": {"left": 1.1, "right": 1.0}, "1": {"left": 1.1, "right": 1.2}})
    se = unit_agents.difference_se(ident, true)
    # sd 0.1414 over two seeds each: sqrt(0.02 / 2 + 0) and sqrt(0 + 0.02 / 2)
    assert se == {"left": pytest.approx(0.1, abs=1e-6), "right": pytest.approx(0.1, abs=1e-6)}
    assert unit_agents.per_eye(ident, true, float.__sub__) == {"left": 0.0, "right": 0.0}


def test_a_unit_identified_before_is_reused_only_with_both_files_sound_and_of_this_twin(tmp_path, pursuit_calibration):
    """unit_agents.identified_unit: what lets a second run skip the sweep and the fit."""
    import dataclasses

    from baselines.homography.calibration_file import save_calibration
    from dijit_gym import TWIN_VERSION
    from dijit_gym.sim import BuildParams
    from dijit_gym.sim.build_file import save_build

    cal, cal_path = pursuit_calibration
    unit = tmp_path / "unit.json"
    assert unit_agents.identified_unit(cal_path, unit) is None  # not identified yet
    report = {"calibration_build_id": cal.build_id, "duration_s": 4.25, "parameters": []}
    save_build(BuildParams.from_seed(0), unit, identification=report)
    assert unit_agents.identified_unit(cal_path, unit) == (cal.duration_s, 4.25)
    assert unit_agents.identified_unit(tmp_path / "missing.json", unit) is None
    save_build(BuildParams.from_seed(0), unit, identification={**report, "calibration_build_id": "seed7-0"})
    assert unit_agents.identified_unit(cal_path, unit) is None  # identified from another unit's sweep
    save_build(BuildParams.from_seed(0), unit, identification=report)
    old = save_calibration(dataclasses.replace(cal, twin_version=TWIN_VERSION - 1), tmp_path / "old.json")
    assert unit_agents.identified_unit(old, unit) is None  # a sweep on another twin version
    unit.write_text(unit.read_text()[:-20])  # an interrupted write
    assert unit_agents.identified_unit(cal_path, unit) is None


def test_an_agents_figure_is_its_mean_over_protocol_seeds():
    per_protocol = {
        "0": {"left": 0.7, "right": 0.8},
        "1": {"left": 0.9, "right": 0.8},
        "2": {"left": 0.8, "right": 1.1},
    }
    assert unit_agents.mean_per_eye(per_protocol) == {"left": pytest.approx(0.8), "right": pytest.approx(0.9)}


def test_a_refresh_keeps_only_agents_that_never_see_a_calibration_and_needs_their_record(tmp_path):
    """refresh_calibrated retrains the agents on identified twins (they depend on the calibration)
    and takes the others' figures from the record; refused before any work where it cannot."""
    assert unit_agents.CALIBRATED_KINDS == ("unit",)
    with pytest.raises(ValueError, match="need a recorded section"):
        unit_agents.unit_agents(tmp_path / "a", kinds=("unit",))
    with pytest.raises(ValueError, match="must include 'unit'"):
        unit_agents.unit_agents(tmp_path / "b", kinds=("true",), recorded={})
    with pytest.raises(ValueError, match="protocol seeds \\[0\\], not \\[0, 1, 2, 3\\]"):
        unit_agents.refresh_calibrated({"protocol_seeds": [0], "builds": {"0": {}}}, tmp_path / "c")
    assert not any((tmp_path / d).exists() for d in "abc")
