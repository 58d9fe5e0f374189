"""benchmarks/task_agents.py: a task's run, its checkpoints as loadable agents, the training curve
from Monitor's files, and a finished run scored again rather than retrained."""

import dataclasses
import json

import pytest

from conftest import load_benchmark

task_agents = load_benchmark("task_agents")


def test_the_config_is_the_presets_with_the_seed_and_checkpoints():
    import agents

    config = task_agents.task_config("stabilize")
    assert config.task == "stabilize" and config.seed == 0 and config.checkpoint_freq == task_agents.CHECKPOINT_FREQ
    assert config.total_timesteps == agents.preset("features", task="stabilize").total_timesteps


def test_the_training_curve_bins_the_episodes_by_training_step(tmp_path):
    monitor = tmp_path / "monitor"
    monitor.mkdir()
    # Monitor's format: a JSON header line, then r, l, t per episode; two envs, interleaved in time.
    (monitor / "env0.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n-30,10,1.0\n-10,10,3.0\n')
    (monitor / "env1.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n-20,10,2.0\n-4,10,4.0\n')
    curve = task_agents.monitor_curve(tmp_path, bins=2)
    assert curve == {"timesteps": [10, 30], "reward_per_step": [-2.5, -0.7]}
    assert task_agents.monitor_curve(tmp_path / "nothing", bins=2) == {"timesteps": [], "reward_per_step": []}


@pytest.mark.timeout(300)
def test_a_tiny_run_is_scored_with_its_checkpoints_and_reused(tmp_path, monkeypatch):
    from agents import load_policy
    from agents.presets import tiny

    real = task_agents.task_config
    monkeypatch.setattr(
        task_agents, "task_config", lambda t: dataclasses.replace(tiny(real(t), timesteps=400), checkpoint_freq=200)
    )
    monkeypatch.setattr(task_agents, "EPISODES", 1)
    monkeypatch.setattr(task_agents, "CURVE_PNG", tmp_path / "curves.png")
    result = task_agents.tasks_ppo(tmp_path, ("pursuit",))["pursuit"]
    assert [p["timesteps"] for p in result["checkpoint_curve"]] == [200, 400]
    assert set(result["ppo"]) >= {"left_rms_error_deg", "right_rms_error_deg"}
    assert result["baseline"]["left_rms_error_deg"] < result["ppo"]["left_rms_error_deg"]  # 400 steps learn nothing
    assert result["training_curve"]["timesteps"], "the episodes that ended are on the curve"
    for folder in (tmp_path / "pursuit" / "checkpoints").iterdir():
        import gymnasium as gym

        env = gym.make("Dijit/Pursuit-v3", build_seed=0)
        try:
            load_policy(folder, env)  # a checkpoint is a run folder the harness loads
        finally:
            env.close()
    model = tmp_path / "pursuit" / "run" / "model.zip"
    before = model.stat().st_mtime_ns
    again = task_agents.tasks_ppo(tmp_path, ("pursuit",))["pursuit"]
    assert model.stat().st_mtime_ns == before  # the finished run is reused, not retrained
    assert json.dumps(again["ppo"]) == json.dumps(result["ppo"])
    assert (tmp_path / "curves.png").stat().st_size > 1000


def test_unknown_tasks_are_refused_before_any_work(tmp_path, capsys):
    assert task_agents.main(["--work", str(tmp_path / "w"), "--tasks", "pursuit,chase"]) == 2
    assert "--tasks takes names among pursuit, stabilize, search" in capsys.readouterr().err
    assert not (tmp_path / "w").exists()
