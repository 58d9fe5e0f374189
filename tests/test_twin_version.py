"""The twin's behaviour version: recorded in every file a user keeps (calibrations, trained agents,
evaluation reports), read as version 0 from files made before it was recorded, and a file of
another twin version refused on this twin with one line naming the file, both versions and the fix.

A file of another version is made as one would arrive: written by this code, its twin_version
edited (and a calibration's checksum made valid again, as the other version's code would have)."""

import json

import gymnasium as gym
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
import dijit_gym.sim as sim  # its TWIN_VERSION is read in each test (pristine code lacks it)

SMALL_GRID = {"step_deg": 10, "pan_range": (-10, 10), "tilt_range": (-10, 10)}


def test_the_env_ids_carry_the_twin_version():
    for name in ("Fixation", "FixationFrames", "Head"):
        gym.spec(f"Dijit/{name}-v{sim.TWIN_VERSION}")  # bump the ids with the version
        with pytest.raises(gym.error.Error, match=f"v{sim.TWIN_VERSION}"):  # old ids point to the new
            gym.make(f"Dijit/{name}-v{sim.TWIN_VERSION - 1}")


@pytest.fixture(scope="module")
def env():
    env = gym.make("Dijit/Fixation-v3", build_seed=2, corrective="never")
    yield env
    env.close()


def test_a_simulated_head_has_the_twin_version_a_hardware_head_none(env):
    head = env.unwrapped.head
    assert head.twin_version == sim.TWIN_VERSION == 3
    assert sim.twin_version_of(head) == sim.TWIN_VERSION
    assert sim.twin_version_of(object()) is None  # not a simulated head: no twin version


# ---- calibration files ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def calibration_file(env, tmp_path_factory):
    from baselines.homography.calibration import CalibrationConfig, calibrate
    from baselines.homography.calibration_file import save_calibration

    cal = calibrate(env.unwrapped.head, CalibrationConfig(**SMALL_GRID), progress=False)
    return save_calibration(cal, tmp_path_factory.mktemp("cal") / "cal.json")


def _edit_calibration(path, out, edit):
    from dijit_gym.checked_json import checksum

    doc = json.loads(path.read_text())
    edit(doc["calibration"])
    doc["sha256"] = checksum(doc["calibration"])  # as the other version's code would have written it
    out.write_text(json.dumps(doc))
    return out


def test_a_calibration_records_the_twin_version_it_was_taken_on(calibration_file):
    doc = json.loads(calibration_file.read_text())
    assert doc["calibration"]["twin_version"] == sim.TWIN_VERSION


def test_an_old_calibration_file_without_a_twin_version_reads_as_version_0_and_is_refused(
    env, calibration_file, tmp_path
):
    from baselines.homography.calibration_file import CalibrationMismatchError
    from baselines.homography.policy import HomographySaccadePolicy

    old = _edit_calibration(calibration_file, tmp_path / "old.json", lambda c: c.pop("twin_version", None))
    with pytest.raises(CalibrationMismatchError, match="twin version 0"):
        HomographySaccadePolicy.from_env(env, path=old, calibrate_if_missing=False)


def test_a_calibration_of_another_twin_version_is_refused_naming_file_versions_and_fix(env, calibration_file, tmp_path):
    from baselines.homography.calibration_file import CalibrationMismatchError
    from baselines.homography.policy import HomographySaccadePolicy

    other = _edit_calibration(calibration_file, tmp_path / "v7.json", lambda c: c.update(twin_version=7))
    with pytest.raises(CalibrationMismatchError) as exc:
        HomographySaccadePolicy.from_env(env, path=other, calibrate_if_missing=False)
    message = str(exc.value)
    assert "\n" not in message
    for needle in (str(other), "twin version 7", f"twin version {sim.TWIN_VERSION}", "recalibrate"):
        assert needle in message, (needle, message)


def test_the_cli_refuses_a_calibration_of_another_twin_version_in_one_line(calibration_file, tmp_path, capsys):
    from dijit_gym.cli import main

    other = _edit_calibration(calibration_file, tmp_path / "v7.json", lambda c: c.update(twin_version=7))
    argv = ["evaluate", "--build-seed", "2", "--calibration", str(other), "--out", str(tmp_path / "r")]
    assert main([*argv, "--trials", "1", "0", "--repeatability", "0", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(other) in err and "twin version 7" in err, err
    assert not (tmp_path / "r").exists()


def test_a_real_heads_calibration_is_not_checked_for_a_twin_version(calibration_file, tmp_path):
    from baselines.homography.calibration_file import load_calibration

    real = _edit_calibration(calibration_file, tmp_path / "real.json", lambda c: c.update(twin_version=None))
    cal = load_calibration(real)
    assert cal.twin_version is None
    cal.check_matches(cal.build_id, cal.image_size, sim.TWIN_VERSION)  # a real head's file: never refused
    simulated = load_calibration(
        _edit_calibration(calibration_file, tmp_path / "v7.json", lambda c: c.update(twin_version=7))
    )
    simulated.check_matches(cal.build_id, cal.image_size, None)  # on a real head: the build id decides


# ---- trained agents -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def agent_dir(tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    from agents import preset
    from agents.envs import make_vec_env
    from agents.presets import tiny
    from agents.train import make_model, save_agent

    out = tmp_path_factory.mktemp("agent")
    config = tiny(preset("features"))
    venv = make_vec_env(config)
    try:
        save_agent(make_model(config, venv), config, out)  # untrained: only the files matter here
    finally:
        venv.close()
    return out


def _edit_agent(agent_dir, tmp_path, edit):
    import shutil

    copy = tmp_path / "agent"
    shutil.copytree(agent_dir, copy)
    doc = json.loads((copy / "config.json").read_text())
    edit(doc["summary"])
    (copy / "config.json").write_text(json.dumps(doc))
    return copy


@pytest.fixture(scope="module")
def agent_env():
    env = gym.make("Dijit/Fixation-v3", build_seed=0)
    yield env
    env.close()


def test_an_agent_records_the_twin_version_it_was_trained_on(agent_dir):
    doc = json.loads((agent_dir / "config.json").read_text())
    assert doc["summary"]["twin_version"] == sim.TWIN_VERSION and doc["summary"]["status"] == "done"


def test_an_old_agent_without_a_twin_version_reads_as_version_0_and_is_refused(agent_dir, agent_env, tmp_path):
    from agents import AgentFileError, load_policy

    old = _edit_agent(agent_dir, tmp_path, lambda s: s.pop("twin_version", None))
    with pytest.raises(AgentFileError, match="twin version 0"):
        load_policy(old, agent_env)
    assert load_policy(old).predict(agent_env.reset(seed=0)[0])[0].shape == (4,)  # no env: nothing to compare


def test_an_agent_of_another_twin_version_is_refused_naming_file_versions_and_fix(agent_dir, agent_env, tmp_path):
    from agents import AgentFileError, load_policy

    other = _edit_agent(agent_dir, tmp_path, lambda s: s.update(twin_version=7))
    with pytest.raises(AgentFileError) as exc:
        load_policy(other, agent_env)
    message = str(exc.value)
    assert "\n" not in message
    for needle in (str(other / "config.json"), "twin version 7", f"twin version {sim.TWIN_VERSION}", "retrain"):
        assert needle in message, (needle, message)
    load_policy(other)  # with no env to use it on there is nothing to compare


def test_an_agent_twin_version_of_the_wrong_type_is_refused(agent_dir, tmp_path):
    from agents import AgentFileError, load_policy

    bad = _edit_agent(agent_dir, tmp_path, lambda s: s.update(twin_version="v0"))
    with pytest.raises(AgentFileError, match="twin_version must be a non-negative integer"):
        load_policy(bad)


# ---- evaluation reports ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def report_path(tmp_path_factory):
    from dijit_gym.evaluation import ProtocolConfig
    from dijit_gym.evaluation.evaluate import evaluate

    config = ProtocolConfig(n_home=2, n_previous=1, repeat_positions=0, repeats=0)
    _, out = evaluate("naive", build=2, out_dir=tmp_path_factory.mktemp("eval") / "r", config=config, progress=False)
    return out / "report.json"


def _edit_report(path, out, edit):
    doc = json.loads(path.read_text())
    edit(doc)
    out.write_text(json.dumps(doc))
    return out


def test_a_report_records_the_twin_version_it_was_measured_on(report_path):
    from dijit_gym.evaluation.report import load_report

    assert json.loads(report_path.read_text())["twin_version"] == sim.TWIN_VERSION
    assert load_report(report_path)["twin_version"] == sim.TWIN_VERSION


def test_an_old_report_without_a_twin_version_reads_as_version_0(report_path, tmp_path):
    from dijit_gym.evaluation.report import load_report

    old = _edit_report(report_path, tmp_path / "old.json", lambda d: d.pop("twin_version", None))
    with pytest.raises(ValueError, match="twin version 0"):
        load_report(old)
    assert load_report(old, twin_version=0)["policy"] == "naive"


def test_a_report_of_another_twin_version_is_refused_naming_file_versions_and_fix(report_path, tmp_path):
    from dijit_gym.evaluation.report import load_report

    other = _edit_report(report_path, tmp_path / "v7.json", lambda d: d.update(twin_version=7))
    with pytest.raises(ValueError) as exc:
        load_report(other)
    message = str(exc.value)
    assert "\n" not in message
    for needle in (str(other), "twin version 7", f"twin version {sim.TWIN_VERSION}", "re-evaluate"):
        assert needle in message, (needle, message)
    assert load_report(other, twin_version=7)["twin_version"] == 7
    assert load_report(other, twin_version=None)["twin_version"] == 7  # asked to read any version
    real = _edit_report(report_path, tmp_path / "real.json", lambda d: d.update(twin_version=None))
    assert load_report(real)["twin_version"] is None  # a real head's report: never refused for it
