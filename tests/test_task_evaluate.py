"""`dijit evaluate --task NAME --policy P` for tasks scored by episodes (pursuit), and the
fixation path it keeps: `--policy baseline` names each task's baseline."""

from __future__ import annotations

import json

import pytest

import dijit_gym.evaluation.evaluate as evaluate_module
from dijit_gym.cli import main
from dijit_gym.evaluation.policies import resolve_policy
from dijit_gym.tasks import get_task
from dijit_gym.tasks.pursuit import PursuitTask


def _evaluate(out, *extra):
    return main(["evaluate", "--task", "pursuit", "--episodes", "2", "--out", str(out), "--no-progress", *extra])


def test_evaluate_pursuit_with_its_baseline_writes_the_report_table_and_plot(tmp_path, capsys, pursuit_calibration):
    out = tmp_path / "report"
    assert _evaluate(out, "--policy", "baseline", "--calibration", str(pursuit_calibration[1])) == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.png", "report.json", "report.md"]
    report = json.loads((out / "report.json").read_text())
    assert (report["task"], report["policy"], report["env_id"]) == ("pursuit", "homography-pursuit", "Dijit/Pursuit-v3")
    assert report["episodes"] == len(report["records"]) == 2 and report["main_metric"] == "rms_error_deg"
    keys = {key for m in PursuitTask.metrics for key in m.keys()}
    assert set(report["summary"]) == keys and all(set(r["metrics"]) == keys for r in report["records"])
    rms = [r["metrics"]["left_rms_error_deg"] for r in report["records"]]
    assert report["summary"]["left_rms_error_deg"]["mean"] == pytest.approx(sum(rms) / 2)
    assert all(r["condition"] in ("step_ramp", "sinusoid") for r in report["records"])
    assert (out / "metrics.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (out / "report.md").read_text()
    assert "| rms_error_deg | deg |" in table and "homography-pursuit" in table
    assert "wrote" in capsys.readouterr().out


def test_evaluate_stabilize_with_its_baseline_writes_the_report_table_and_plot(tmp_path, pursuit_calibration):
    from dijit_gym.tasks.stabilize import StabilizeTask

    out = tmp_path / "stabilize"
    argv = ["evaluate", "--task", "stabilize", "--episodes", "2", "--out", str(out), "--no-progress"]
    assert main([*argv, "--policy", "baseline", "--calibration", str(pursuit_calibration[1])]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.png", "report.json", "report.md"]
    report = json.loads((out / "report.json").read_text())
    assert (report["policy"], report["env_id"], report["main_metric"]) == (
        "homography-stabilize",
        "Dijit/Stabilize-v3",
        "rms_error_deg",
    )
    assert set(report["summary"]) == {key for m in StabilizeTask.metrics for key in m.keys()}
    assert all(r["condition"] in ("sinusoid", "random") for r in report["records"])
    assert report["summary"]["left_rms_error_deg"]["mean"] < 2.0  # the baseline holds the target
    assert "| rms_slip_deg_s | deg/s |" in (out / "report.md").read_text()


def test_every_policy_meets_the_same_seeded_episodes_and_a_rerun_is_identical(tmp_path):
    reports = []
    for name, policy in (("a", "random"), ("b", "random"), ("c", "naive")):
        assert _evaluate(tmp_path / name, "--policy", policy) == 0
        reports.append(json.loads((tmp_path / name / "report.json").read_text()))
    assert reports[0]["records"] == reports[1]["records"]
    assert [r["setup"] for r in reports[0]["records"]] == [r["setup"] for r in reports[2]["records"]]
    assert reports[0]["records"][0]["metrics"] != reports[2]["records"][0]["metrics"]
    assert reports[0]["records"][0]["setup"] != reports[0]["records"][1]["setup"]  # episodes differ


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--task", "pursuit", "--trials", "5", "5"], "--trials and --repeatability are the fixation protocol's"),
        (["--task", "fixation", "--episodes", "3"], "--episodes and --env-kwarg are for tasks scored by episodes"),
        (["--env-kwarg", "visual_latency_s=0.1"], "--episodes and --env-kwarg are for tasks scored by episodes"),
        (["--task", "pursuit", "--env-kwarg", "build_seed=3"], "--env-kwarg build_seed: set it with its own option"),
        (["--task", "saccade"], "unknown task 'saccade'; choose one of fixation, none, pursuit, search, stabilize"),
        (["--task", "none"], "task 'none' names no baseline policy"),
        (["--task", "pursuit", "--episodes", "0"], "--episodes must be >= 1"),
        (["--task", "pursuit", "--detector", "bogus"], "--detector must be one of"),
    ],
)
def test_bad_task_arguments_fail_before_any_work(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.setattr(evaluate_module, "make_env", lambda *a, **k: pytest.fail("an env was made"))
    monkeypatch.setattr(evaluate_module, "evaluate_task", lambda *a, **k: pytest.fail("episodes ran"))
    assert main(["evaluate", *argv, "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_fixation_baseline_is_homography_and_keeps_its_protocol_outputs(monkeypatch):
    seen = {}

    def fake_evaluate(policy, **kwargs):
        seen.update(policy=policy, **kwargs)
        raise SystemExit(0)

    monkeypatch.setattr(evaluate_module, "evaluate", fake_evaluate)
    with pytest.raises(SystemExit):
        main(["evaluate", "--no-progress"])
    assert seen["policy"] == "homography" and str(seen["out_dir"]) == "out/eval/homography_0"
    config = seen["config"]
    assert (config.n_home, config.n_previous, config.repeat_positions, config.repeats) == (91, 84, 10, 10)
    assert resolve_policy("baseline", get_task("pursuit")) == "homography-pursuit"
    assert resolve_policy("naive", get_task("fixation")) == "naive"


def test_env_kwargs_reach_the_task_and_the_report_and_bad_ones_are_one_line(tmp_path, capsys):
    out = tmp_path / "human"
    argv = ["--policy", "random", "--env-kwarg", "visual_latency_s=0.1", "--env-kwarg", "trajectory=sinusoid"]
    assert _evaluate(out, *argv) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["env_kwargs"] == {"visual_latency_s": 0.1, "trajectory": "sinusoid"}
    assert {r["setup"]["visual_latency_ticks"] for r in report["records"]} == {6}
    assert {r["condition"] for r in report["records"]} == {"sinusoid"}
    capsys.readouterr()
    assert _evaluate(tmp_path / "bad", "--policy", "random", "--env-kwarg", "latency=0.1") == 2
    err = capsys.readouterr().err
    assert "unexpected keyword arguments ['latency']" in err and err.count("\n") == 1
