"""The rllib engine without a cluster: its options are refused before Ray starts, its config and
networks match the SB3 agent's, and a saved policy.pt acts through the harness's `rllib:PATH`.
(tests/test_rllib_cluster.py trains on a real two-node Ray cluster.)"""

import json
import sys

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import dijit_gym  # noqa: E402,F401
from agents.config import AgentConfig, rllib_config  # noqa: E402
from agents.envs import ENV_ID  # noqa: E402
from agents.presets import preset, tiny  # noqa: E402
from dijit_gym.cli import main  # noqa: E402


def _ray_running() -> bool:
    return "ray" in sys.modules and sys.modules["ray"].is_initialized()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--num-env-runners", "-1"], "--num-env-runners: must be an integer >= 0"),
        (["--envs-per-runner", "0"], "--envs-per-runner: must be an integer >= 1"),
        (["--num-gpus-per-learner", "x"], "--num-gpus-per-learner: must be a number >= 0"),
        (["--num-env-runners", "64"], "need 64 CPUs, this machine has"),
        (["--n-envs", "4"], "no n_envs (an SB3 setting): use --envs-per-runner"),
        (["--set", "norm_obs=true"], "no norm_obs"),
        (["--env", "Dijit/Nope-v0"], "unknown env 'Dijit/Nope-v0'; choose one of"),
    ],
)
def test_bad_rllib_options_are_one_line_exit_2_before_ray(tmp_path, capsys, args, needle):
    out = tmp_path / "run"
    assert _exit_code(["train", "--engine", "rllib", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert needle in err[-1] and err[-1].startswith("dijit train: error:")
    assert not out.exists() and not (tmp_path / "run.partial").exists()
    assert not _ray_running()


def _exit_code(argv) -> int:
    """`dijit ARGV`'s exit code, whether the parser (SystemExit) or the command refused it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def test_rllib_options_need_the_rllib_engine(tmp_path, capsys):
    assert _exit_code(["train", "--num-env-runners", "2", "--out", str(tmp_path / "run")]) == 2
    assert "--num-env-runners is an --engine rllib option" in capsys.readouterr().err


def test_rllib_config_splits_the_envs_over_runners_and_round_trips():
    config = rllib_config(preset("features"), num_env_runners=2)
    assert (config.n_envs, config.rllib.envs_per_runner, config.engine) == (16, 8, "rllib")
    assert (config.norm_obs, config.device, config.rllib.connectors) == (False, "cpu", "lean")
    assert config.eval_freq == preset("features").eval_freq  # evaluated during training as SB3's runs are
    assert config.rollout_size == preset("features").rollout_size  # the same train batch as SB3's
    again = AgentConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config
    with pytest.raises(ValueError, match="2 env runner.* x 8 envs make 16"):
        AgentConfig(**{**config.__dict__, "n_envs": 12})
    with pytest.raises(ValueError, match="no norm_obs"):
        AgentConfig(**{**config.__dict__, "norm_obs": True})
    assert rllib_config(preset("features"), num_gpus_per_learner=1).device == "cuda"


@pytest.mark.parametrize("kind", ["linear", "cosine"])
def test_the_learning_rate_schedule_ends_where_sb3s_does(kind):
    from agents.rllib_train import lr_schedule
    from agents.train import LearningRateSchedule, config_with

    config = config_with(preset("features"), **{"ppo.lr_schedule": kind})
    points = np.array(lr_schedule(config))
    sb3 = LearningRateSchedule(config.ppo.learning_rate, kind, config.ppo.lr_final_fraction)
    assert points[0, 0] == 0 and points[-1, 0] == config.total_timesteps
    for t, lr in points:
        assert lr == pytest.approx(sb3(1 - t / config.total_timesteps))


@pytest.mark.parametrize("agent", ["features", "pixels"])
def test_the_networks_have_the_sb3_agents_shapes(agent):
    from agents.envs import make_env, make_vec_env
    from agents.nets import ActorCritic
    from agents.train import make_model

    config = tiny(preset(agent))
    venv = make_vec_env(config)
    env = make_env(config, 0, training=True)
    try:
        sb3 = make_model(config, venv).policy
        ours = ActorCritic(agent, env.observation_space, 4, config.ppo)
        shapes = lambda module: sorted(tuple(p.shape) for p in module.parameters())  # noqa: E731
        assert shapes(ours) == shapes(sb3)
        obs = env.reset(seed=0)[0]
        batch = {k: __import__("torch").as_tensor(np.asarray(v)[None]) for k, v in obs.items()}
        mean, log_std, _ = ours(batch)
        assert mean.shape == (1, 4) and float(log_std[0, 0].detach()) == pytest.approx(config.ppo.log_std_init)
    finally:
        venv.close()
        env.close()


def _saved_agent(folder, agent="features", status="done"):
    """A run folder as `dijit train --engine rllib` leaves it, from a freshly initialised network."""
    import torch

    from agents.config import save_config
    from agents.envs import make_env
    from agents.nets import ActorCritic
    from agents.rllib_train import POLICY_NAME, policy_file_bytes
    from agents.train import build_ids

    config = rllib_config(tiny(preset(agent)), num_env_runners=1)
    env = make_env(config, 0, training=True)
    torch.manual_seed(1)
    net = ActorCritic(agent, env.observation_space, 4, config.ppo)
    with torch.no_grad():
        net.mean.weight.normal_()  # actions far from zero, so a net that was not loaded would show
        net.mean.bias.uniform_(-0.5, 0.5)
    shapes = {k: s.shape for k, s in env.observation_space.spaces.items()}
    env.close()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / POLICY_NAME).write_bytes(policy_file_bytes(agent, shapes, 4, net.state_dict()))
    summary = {"status": status, "engine": "rllib", "build_ids": build_ids(config.build_seeds)}
    save_config(config, folder / "config.json", summary=summary)
    return net, config


@pytest.mark.parametrize("agent", ["features", "pixels"])
def test_a_saved_rllib_agent_acts_through_the_harness_policy_registry(tmp_path, agent):
    import torch

    from agents.policy import agent_view
    from dijit_gym.evaluation.policies import make_policy

    net, config = _saved_agent(tmp_path / "run", agent)
    env = gym.make(ENV_ID, obs_mode=agent, build_seed=0)
    policy = make_policy(f"rllib:{tmp_path / 'run'}", env)
    obs, _ = env.reset(seed=2)
    action, state = policy.predict(obs, deterministic=True)
    view = {k: torch.as_tensor(np.asarray(v)[None]) for k, v in agent_view(config, obs).items()}
    expected = np.clip(net(view)[0].detach().numpy()[0], -1, 1)
    assert action.shape == (4,) and state is None and np.abs(action).max() > 0.05
    np.testing.assert_allclose(action, expected, rtol=1e-6, atol=1e-7)
    batch, _ = policy.predict({k: np.stack([v, v]) for k, v in obs.items()})
    np.testing.assert_allclose(batch, np.stack([action, action]), atol=1e-5)  # batched matmuls round apart
    env.step(action)
    env.close()


def test_rllib_and_ppo_agents_are_told_apart(tmp_path):
    from agents.policy import AgentFileError, load_policy
    from agents.rllib_policy import load_rllib_policy

    _saved_agent(tmp_path / "rllib")
    with pytest.raises(AgentFileError, match="holds an rllib agent .*--policy rllib:PATH"):
        load_policy(tmp_path / "rllib")
    _saved_agent(tmp_path / "unfinished", status="training")
    with pytest.raises(AgentFileError, match="status is 'training'"):
        load_rllib_policy(tmp_path / "unfinished")
    (tmp_path / "rllib" / "policy.pt").write_bytes(b"not torch")
    with pytest.raises(AgentFileError, match="is not an rllib agent's policy.pt"):
        load_rllib_policy(tmp_path / "rllib")
    with pytest.raises(AgentFileError, match="no trained agent"):
        load_rllib_policy(tmp_path / "missing")


def test_a_pixels_agent_is_refused_on_a_features_env(tmp_path):
    from agents.policy import AgentFileError
    from agents.rllib_policy import load_rllib_policy

    _saved_agent(tmp_path / "run", "pixels")
    env = gym.make(ENV_ID, obs_mode="features", build_seed=0)
    with pytest.raises(AgentFileError, match="obs_mode 'pixels'"):
        load_rllib_policy(tmp_path / "run", env)
    env.close()


def test_the_comparison_table_takes_an_rllib_agent_unchanged(tmp_path):
    from agents.compare import compare, markdown

    _saved_agent(tmp_path / "run")
    rows = compare([tmp_path / "run"], [0], tmp_path / "cmp", baselines=(), trials=(3, 2))
    assert [r["policy"] for r in rows] == [f"rllib:{tmp_path / 'run'}"] and rows[0]["seen_in_training"] is True
    assert rows[0]["left_primary_deg"] > 0 and f"rllib:{tmp_path / 'run'}" in markdown(rows)
