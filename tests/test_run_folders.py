"""Report and run folders are written whole: an interruption mid-write (an exception, Ctrl-C, a
SIGINT to a training process) leaves the old folder exactly as it was, never a mix of two runs."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import dijit_gym

REPO = Path(dijit_gym.__file__).resolve().parents[1]  # subprocesses run the code under test


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("interrupt", [RuntimeError("disk full"), KeyboardInterrupt()])
def test_an_interrupted_folder_write_leaves_the_old_folder_intact(tmp_path, interrupt):
    from dijit_gym.atomic import folder_written_whole

    out = tmp_path / "out"
    with folder_written_whole(out) as work:
        (work / "a.json").write_text("old a")
        (work / "b.png").write_text("old b")
    before = _snapshot(out)
    with pytest.raises(type(interrupt)):
        with folder_written_whole(out) as work:
            (work / "a.json").write_text("new a")
            raise interrupt  # between the two files
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing half-made left beside it


def test_a_complete_write_replaces_the_whole_folder(tmp_path):
    from dijit_gym.atomic import folder_written_whole

    out = tmp_path / "out"
    with folder_written_whole(out) as work:
        (work / "stale.png").write_text("from the first run")
    with folder_written_whole(out) as work:
        (work / "a.json").write_text("second")
    assert _snapshot(out) == {"a.json": b"second"}


def test_check_output_dir_refuses_files_and_foreign_folders(tmp_path):
    from dijit_gym.atomic import OutputPathError, check_output_dir

    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputPathError, match="is a file"):
        check_output_dir(tmp_path / "f")
    with pytest.raises(OutputPathError, match="not a folder"):
        check_output_dir(tmp_path / "f" / "sub")
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x").write_text("x")
    with pytest.raises(OutputPathError, match="other files"):
        check_output_dir(tmp_path / "d")
    assert check_output_dir(tmp_path / "d", replaceable=lambda p: True) == tmp_path / "d"
    assert check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"


def _evaluate(out, seed, **kwargs):
    from dijit_gym.evaluation.evaluate import evaluate
    from dijit_gym.evaluation.protocol import ProtocolConfig

    config = ProtocolConfig(n_home=3, n_previous=2, repeat_positions=0, repeats=0, seed=seed)
    return evaluate("naive", build="nominal", out_dir=out, config=config, image_size=(320, 216), progress=False)


def test_ctrl_c_between_report_and_plot_keeps_the_earlier_report_whole(tmp_path, monkeypatch):
    import dijit_gym.evaluation.evaluate as evaluate_module

    out = tmp_path / "report"
    _evaluate(out, seed=0)
    before = _snapshot(out)
    assert set(before) == {"report.json", "report.md", "amplitude_vs_error.png"}

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt  # report.json and report.md of the new run are written by now

    monkeypatch.setattr(evaluate_module, "save_amplitude_error_plot", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _evaluate(out, seed=1)
    assert _snapshot(out) == before
    assert json.loads((out / "report.json").read_text())["protocol"]["seed"] == 0
    monkeypatch.undo()
    _evaluate(out, seed=1)  # a complete rerun replaces the earlier report
    assert json.loads((out / "report.json").read_text())["protocol"]["seed"] == 1


# ---- trained agents ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    from agents import preset
    from agents.presets import tiny
    from agents.train import train

    out = tmp_path_factory.mktemp("runs") / "agent"
    train(tiny(preset("features"), timesteps=32), out, progress_bar=False, tensorboard=False)
    return out


def test_retraining_into_a_run_folder_needs_overwrite(run_folder):
    from agents import preset
    from agents.presets import tiny
    from agents.train import train

    before = _snapshot(run_folder)
    with pytest.raises(ValueError, match="overwrite"):
        train(tiny(preset("features"), timesteps=32), run_folder, progress_bar=False, tensorboard=False)
    assert _snapshot(run_folder) == before


def test_load_policy_refuses_a_run_that_is_not_done(run_folder, tmp_path):
    import shutil

    from agents import AgentFileError, load_policy

    copy = tmp_path / "copy"
    shutil.copytree(run_folder, copy)
    config = json.loads((copy / "config.json").read_text())
    config["summary"] = {"status": "training"}
    (copy / "config.json").write_text(json.dumps(config))
    with pytest.raises(AgentFileError, match="status is 'training'"):
        load_policy(copy)
    load_policy(run_folder)  # the done one loads


def test_ctrl_c_while_a_retrain_saves_leaves_the_old_run_whole(run_folder, monkeypatch):
    """Ctrl-C after the new model.zip is written and before its config.json: the old run stays."""
    from agents import load_policy, preset
    from agents.presets import tiny

    train_module = sys.modules["agents.train"]  # the module (`agents.train` is also a function)

    before = _snapshot(run_folder)
    real_write = train_module.atomic_write_bytes

    def write_then_interrupt(path, data):
        real_write(path, data)
        raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "atomic_write_bytes", write_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        train_module.train(
            tiny(preset("features"), timesteps=32), run_folder, overwrite=True, progress_bar=False, tensorboard=False
        )
    assert _snapshot(run_folder) == before
    load_policy(run_folder)


@pytest.mark.slow
def test_sigint_during_a_retrain_leaves_the_old_run_loadable(run_folder):
    """A real `dijit train --overwrite` process, interrupted with SIGINT while it trains (about 10 s)."""
    from agents import load_policy

    before = _snapshot(run_folder)
    partial = run_folder.parent / f"{run_folder.name}.partial"
    cmd = [sys.executable, "-m", "dijit_gym.cli", "train", "--out", str(run_folder), "--overwrite"]
    cmd += ["--timesteps", "1000000", "--n-envs", "1", "--device", "cpu", "--no-progress", "--no-tensorboard"]
    cmd += ["--set", "eval_freq=0", "--set", "checkpoint_freq=0", "--set", "ppo.n_steps=16"]
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(REPO))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
    try:
        deadline = time.monotonic() + 120  # a busy host imports torch slowly
        while not list((partial / "monitor").glob("*.csv")) and proc.poll() is None:
            assert time.monotonic() < deadline, "training never started"
            time.sleep(0.1)
        time.sleep(0.5)  # well inside model.learn
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    assert _snapshot(run_folder) == before  # the old run, every byte
    assert json.loads((partial / "config.json").read_text())["summary"]["status"] == "training"
    load_policy(run_folder)
