"""PPO agents with tiny budgets: training runs, saved agents load and act the same, the harness
scores them, and bad agent files fail with errors that say what was expected."""

import dataclasses
import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import dijit_gym  # noqa: E402,F401
from agents import AgentConfig, AgentFileError, PPOParams, load_policy, preset  # noqa: E402
from agents.presets import tiny  # noqa: E402


def _env(obs_mode="features", **kwargs):
    return gym.make("Dijit/Fixation-v3", obs_mode=obs_mode, build_seed=0, **kwargs)


def _observations(env, n=6, seed=3):
    out = []
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(n):
        out.append(obs)
        obs, _, term, trunc, _ = env.step(rng.uniform(-0.3, 0.3, 4).astype(np.float32))
        if term or trunc:
            obs, _ = env.reset()
    return out


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A 64-step features agent, and the in-memory model and VecNormalize it was saved from."""
    from agents.envs import make_vec_env
    from agents.train import make_model, save_agent

    out = tmp_path_factory.mktemp("features_agent")
    config = tiny(preset("features"))
    venv = make_vec_env(config)
    model = make_model(config, venv)
    model.learn(config.total_timesteps)
    save_agent(model, config, out)
    yield out, model, venv
    venv.close()


def test_training_smoke_writes_a_complete_run_folder(tmp_path):
    from agents.train import train

    config = tiny(preset("features"), timesteps=64)
    config = AgentConfig(**{**config.__dict__, "eval_freq": 32, "eval_trials": (2, 1), "checkpoint_freq": 32})
    summary = train(config, tmp_path, progress_bar=False)
    assert summary["status"] == "done" and summary["timesteps"] >= 64
    for name in ("model.zip", "vecnormalize.pkl", "config.json", "learning_curve.json"):
        assert (tmp_path / name).is_file(), name
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["format"] == "dijit-gym/ppo-agent" and saved["format_version"] == 1
    assert saved["summary"]["status"] == "done" and saved["agent"] == "features"
    curve = json.loads((tmp_path / "learning_curve.json").read_text())
    assert curve and {"left_primary_deg", "right_final_deg"} <= set(curve[0])
    assert list((tmp_path / "checkpoints").glob("*.zip")) and list((tmp_path / "tb").iterdir())
    assert list((tmp_path / "monitor").glob("*.monitor.csv"))


def test_save_then_load_gives_identical_actions(trained):
    from agents.wrappers import scale_features

    out, model, venv = trained
    env = _env()
    policy = load_policy(out, env)
    for obs in _observations(env):
        expected, _ = model.predict(venv.normalize_obs(scale_features(obs, (640, 432))), deterministic=True)
        got, state = policy.predict(obs, state=None, episode_start=np.ones(1, bool), deterministic=True)
        assert got.shape == (4,) and state is None
        np.testing.assert_array_equal(got, expected)
    # The model.zip path works as well as the folder.
    again = load_policy(out / "model.zip", env)
    obs = _observations(env, 1)[0]
    np.testing.assert_array_equal(again.predict(obs)[0], policy.predict(obs)[0])
    env.close()


def test_pixels_agent_trains_saves_and_acts(tmp_path):
    from agents.train import train

    config = tiny(preset("pixels"))
    train(config, tmp_path, progress_bar=False, tensorboard=False)
    env = _env("pixels")
    policy = load_policy(tmp_path, env)
    obs = _observations(env, 2)
    a1, a2 = policy.predict(obs[0])[0], policy.predict(obs[0])[0]
    assert a1.shape == (4,) and np.all(np.isfinite(a1))
    np.testing.assert_array_equal(a1, a2)  # deterministic
    env.close()


def test_tiny_agent_scored_by_the_evaluation_harness(trained, tmp_path):
    from dijit_gym.evaluation.evaluate import evaluate
    from dijit_gym.evaluation.protocol import ProtocolConfig

    out, _, _ = trained
    config = ProtocolConfig(n_home=3, n_previous=2, repeat_positions=2, repeats=2)
    report, folder = evaluate(f"ppo:{out}", build=0, out_dir=tmp_path, config=config, progress=False)
    assert report["trials"] == 5
    for cam in ("left", "right"):
        assert np.isfinite(report["eyes"][cam]["primary"]["mean_deg"])
    assert (folder / "report.json").is_file()


def test_missing_agent_is_a_clear_error(tmp_path):
    with pytest.raises(AgentFileError, match="model.zip"):
        load_policy(tmp_path / "nowhere", None)
    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(AgentFileError, match="model.zip is missing"):
        load_policy(tmp_path, None)


def test_incompatible_agent_files_are_clear_errors(trained, tmp_path):
    out, _, _ = trained
    pixels_env = _env("pixels")
    with pytest.raises(AgentFileError, match="obs_mode 'features'"):
        load_policy(out, pixels_env)
    pixels_env.close()
    scaled = _env(max_delta_deg=10.0)
    with pytest.raises(AgentFileError, match="max_delta_deg=30.0"):
        load_policy(out, scaled)
    scaled.close()
    # Another format version, another format, a model that is not a zip.
    for name in ("model.zip", "vecnormalize.pkl"):
        (tmp_path / name).write_bytes((out / name).read_bytes())
    data = json.loads((out / "config.json").read_text())
    (tmp_path / "config.json").write_text(json.dumps({**data, "format_version": 99}))
    with pytest.raises(AgentFileError, match="version 99.*reads version 1"):
        load_policy(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({**data, "format": "something-else"}))
    with pytest.raises(AgentFileError, match="expected 'dijit-gym/ppo-agent'"):
        load_policy(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps(data))
    (tmp_path / "model.zip").write_text("not a model")
    with pytest.raises(AgentFileError, match="not a stable-baselines3 model"):
        load_policy(tmp_path)
    # A pixels config beside a features model: the model's observations do not match.
    with zipfile.ZipFile(tmp_path / "model.zip", "w") as z:
        z.writestr("junk", "x")
    with pytest.raises(AgentFileError, match="could not be loaded"):
        load_policy(tmp_path)
    (tmp_path / "model.zip").write_bytes((out / "model.zip").read_bytes())
    (tmp_path / "config.json").write_text(json.dumps({**data, "agent": "pixels", "norm_obs": False}))
    with pytest.raises(AgentFileError, match="observes"):
        load_policy(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps(data))
    (tmp_path / "vecnormalize.pkl").write_bytes(b"garbage")
    with pytest.raises(AgentFileError, match="not SB3 VecNormalize statistics"):
        load_policy(tmp_path)
    (tmp_path / "vecnormalize.pkl").unlink()
    with pytest.raises(AgentFileError, match="VecNormalize statistics"):
        load_policy(tmp_path)


def test_config_round_trip_and_validation():
    config = preset("features", builds="distribution")
    again = AgentConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config and len(again.build_seeds) == 16
    with pytest.raises(ValueError, match="agent must be one of"):
        AgentConfig(agent="depth")
    with pytest.raises(ValueError, match="may not set"):
        AgentConfig(env_kwargs={"obs_mode": "pixels"})
    with pytest.raises(ValueError, match="build"):
        AgentConfig(build_seeds=(-1,))
    with pytest.raises(ValueError, match="lr_schedule"):
        PPOParams(lr_schedule="step")


def test_builds_are_cycled_over_the_vector_envs():
    from agents.envs import make_vec_env

    config = AgentConfig(**{**tiny(preset("features")).__dict__, "n_envs": 3, "build_seeds": (4, 5)})
    venv = make_vec_env(config)
    ids = [e.unwrapped.head.build_id for e in venv.venv.envs]
    assert ids[0] == ids[2] != ids[1]
    assert venv.observation_space["target_offset"].shape == (2, 2)
    venv.close()


def test_protocol_resets_follow_the_plan():
    from agents.wrappers import ProtocolResets

    plan = [
        {"start": "home", "amplitude_deg": 3.0, "direction_deg": 0.0, "depth_m": 1.0},
        {"start": "home", "amplitude_deg": 10.0, "direction_deg": 90.0, "depth_m": 1.0},
    ]
    env = ProtocolResets(_env(), plan)
    amplitudes = []
    for _ in range(3):
        _, info = env.reset()
        amplitudes.append(np.mean(list(info["amplitude_deg"].values())))
    assert amplitudes[0] < 6 < amplitudes[1] and abs(amplitudes[2] - amplitudes[0]) < 1.5
    env.close()


def test_scaled_features_single_and_batched_agree():
    from agents.wrappers import scale_features

    env = _env()
    obs = _observations(env, 2)
    single = [scale_features(o, (640, 432)) for o in obs]
    batch = scale_features({k: np.stack([o[k] for o in obs]) for k in obs[0]}, (640, 432))
    for key in single[0]:
        np.testing.assert_allclose(batch[key][1], single[1][key])
    assert np.all(np.abs(single[0]["target_offset"]) < 1.5)
    env.close()


def test_cli_parses_into_a_config(tmp_path):
    import argparse

    from agents import cli

    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(
        [
            "train",
            "--agent",
            "pixels",
            "--builds",
            "distribution",
            "--timesteps",
            "1000",
            "--set",
            "ppo.learning_rate=0.0002",
            "--set",
            "n_envs=4",
            "--out",
            str(tmp_path),
        ]
    )
    config = cli.config_from_args(args)
    assert config.agent == "pixels" and config.total_timesteps == 1000 and config.n_envs == 4
    assert config.ppo.learning_rate == 2e-4 and len(config.build_seeds) == 16
    bad = parser.parse_args(["train", "--set", "ppo.no_such_field=1"])
    with pytest.raises(ValueError, match="no_such_field"):
        cli.config_from_args(bad)
    blind = cli.config_from_args(parser.parse_args(["train", "--no-imu"]))
    assert blind.observe == ("target_offset", "target_visible", "motors")
    with pytest.raises(ValueError, match="the pixels agent sees images and motors"):
        cli.config_from_args(parser.parse_args(["train", "--agent", "pixels", "--no-imu"]))


@pytest.mark.parametrize("agent", ["features", "pixels"])
def test_eval_env_gets_the_training_statistics(agent):
    """EvalCallback syncs VecNormalize by walking both wrapper stacks in step: they must match."""
    from stable_baselines3.common.vec_env import sync_envs_normalization

    from agents.envs import make_eval_env, make_vec_env

    config = AgentConfig(**{**tiny(preset(agent)).__dict__, "eval_trials": (1, 1)})
    train_env, eval_env = make_vec_env(config), make_eval_env(config)
    assert type(train_env) is type(eval_env)
    train_env.reset()
    for _ in range(3):
        train_env.step(np.zeros((config.n_envs, 4), np.float32))
    sync_envs_normalization(train_env, eval_env)
    a, b = train_env, eval_env
    while not hasattr(a, "obs_rms"):
        a, b = a.venv, b.venv
    np.testing.assert_array_equal(a.obs_rms["motors"].mean, b.obs_rms["motors"].mean)
    assert a.obs_rms["motors"].count > 1
    train_env.close()
    eval_env.close()


def test_protocol_resets_place_a_target_its_planned_depth_cannot_hold():
    """Training's evaluation places targets as the harness does: where no direction fits the
    planned depth (0.2 m, 19.5 deg), another depth of the protocol's range is drawn instead of
    failing minutes into training."""
    from agents.wrappers import ProtocolResets

    plan = [{"start": "home", "amplitude_deg": 19.5, "direction_deg": 90.0, "depth_m": 0.2, "bin": 2}]
    env = ProtocolResets(_env(), plan)
    _, info = env.reset()
    assert max(info["amplitude_deg"].values()) > 12.0  # still a target of the planned (top) bin


def test_a_pursuit_agent_trains_from_its_preset_and_acts_with_the_history_it_trained_on(tmp_path):
    """`dijit train --task pursuit`'s preset, tiny: it trains, its config says its task and history,
    the loaded policy stacks observations as the training wrapper did, and a fixation env is refused."""
    from agents.envs import make_env
    from agents.policy import TrainedAgentPolicy
    from agents.train import train

    config = tiny(preset("features", task="pursuit"), timesteps=64)
    assert (config.task, config.history, config.eval_freq, config.env_kwargs) == (
        "pursuit",
        8,
        0,
        {"max_delta_deg": 10.0},
    )
    summary = train(config, tmp_path, progress_bar=False, tensorboard=False)
    assert summary["status"] == "done"
    saved = json.loads((tmp_path / "config.json").read_text())
    assert (saved["task"], saved["history"]) == ("pursuit", 8)
    env = gym.make("Dijit/Pursuit-v3", build_seed=0)
    wrapped = make_env(config, 0)
    try:
        policy = load_policy(tmp_path, env)
        bare = TrainedAgentPolicy(policy.model, policy.config)  # no normaliser: the raw stack
        obs, _ = env.reset(seed=4)
        seen, _ = wrapped.reset(seed=4)
        rng = np.random.default_rng(0)
        for step in range(12):
            stacked = bare.preprocess(obs, episode_start=np.array([step == 0]))
            for key, value in seen.items():
                np.testing.assert_allclose(stacked[key], value, rtol=1e-6, err_msg=f"{key} at step {step}")
            assert stacked["target_offset"].shape == (8, 2, 2)
            action, _ = policy.predict(obs, episode_start=np.array([step == 0]))
            assert env.action_space.contains(action)
            a = rng.uniform(-0.5, 0.5, 4).astype(np.float32)
            obs = env.step(a)[0]
            seen = wrapped.step(a)[0]
        with pytest.raises(AgentFileError, match="task 'pursuit' \\(the env has 'fixation'"):
            load_policy(tmp_path, _env())
    finally:
        env.close()
        wrapped.close()


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: preset("pixels", task="pursuit"), "features agent only"),
        (lambda: preset("features", task="saccade"), "task must be one of"),
        (lambda: preset("pixels", task="search"), "features agent only"),
        (lambda: AgentConfig(task="pursuit", eval_freq=1000, wide_amplitude_prob=0.0), "eval_freq and wide_amplitude"),
        (lambda: AgentConfig(task="nothing"), "task must be one of"),
        (lambda: AgentConfig(agent="pixels", history=4), "history must be >= 1, and above 1 only"),
    ],
)
def test_bad_task_configs_are_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_a_stabilize_agent_trains_from_its_preset_and_acts_on_its_env(tmp_path):
    """`dijit train --task stabilize`'s preset, tiny: it trains on Dijit/Stabilize-v3, its config
    says so, and the loaded policy drives the eyes of a stabilize env (the neck stays the task's)."""
    from agents.train import train

    config = tiny(preset("features", task="stabilize"), timesteps=64)
    assert (config.task, config.history, config.ppo.gamma) == ("stabilize", 8, 0.9)
    summary = train(config, tmp_path, progress_bar=False, tensorboard=False)
    assert summary["status"] == "done"
    assert json.loads((tmp_path / "config.json").read_text())["task"] == "stabilize"
    env = gym.make("Dijit/Stabilize-v3", build_seed=0)
    try:
        policy = load_policy(tmp_path, env)
        obs, _ = env.reset(seed=1)
        for step in range(5):
            action, _ = policy.predict(obs, episode_start=np.array([step == 0]))
            assert env.action_space.contains(action)
            obs, _, _, _, info = env.step(action)
        assert info["neck_command"] == obs["motors"][6:9].tolist()
        with pytest.raises(AgentFileError, match="task 'stabilize' \\(the env has 'fixation'"):
            load_policy(tmp_path, _env())
    finally:
        env.close()


def test_a_search_agent_trains_from_its_preset_and_drives_neck_and_eyes(tmp_path):
    """`dijit train --task search`'s preset, tiny: it trains on Dijit/Search-v3 (7 motors, saccade
    steps) and the loaded policy acts on a search env."""
    from agents.train import train

    config = tiny(preset("features", task="search"), timesteps=32)
    assert (config.task, config.history, config.env_kwargs) == ("search", 4, {"max_delta_deg": 30.0})
    assert train(config, tmp_path, progress_bar=False, tensorboard=False)["status"] == "done"
    env = gym.make("Dijit/Search-v3", build_seed=0)
    try:
        policy = load_policy(tmp_path, env)
        obs, _ = env.reset(seed=1)
        action, _ = policy.predict(obs, episode_start=np.array([True]))
        assert action.shape == (7,) and env.action_space.contains(action)
    finally:
        env.close()


def test_train_refuses_compare_builds_for_pursuit_before_training(tmp_path, capsys):
    from dijit_gym.cli import main

    assert main(["train", "--task", "pursuit", "--compare-builds", "0", "--out", str(tmp_path / "r")]) == 2
    assert "dijit evaluate --task pursuit" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_an_agent_that_does_not_observe_its_imus_trains_and_is_scored_without_them(tmp_path):
    """`observe` drops a feature everywhere the agent sees: the model's inputs, VecNormalize, predict()."""
    from agents.train import train
    from dijit_gym.evaluation.evaluate import evaluate
    from dijit_gym.evaluation.protocol import ProtocolConfig

    config = dataclasses.replace(tiny(preset("features")), observe=("target_offset", "target_visible", "motors"))
    train(config, tmp_path / "agent", progress_bar=False, tensorboard=False)
    policy = load_policy(tmp_path / "agent")
    assert set(policy.model.observation_space.spaces) == {"target_offset", "target_visible", "motors"}
    env = _env()
    try:
        obs = _observations(env, n=1)[0]
        moved = dict(obs, imu=obs["imu"] + 30.0)  # what it does not observe cannot change its action
        np.testing.assert_array_equal(policy.predict(obs)[0], policy.predict(moved)[0])
        assert not np.array_equal(policy.predict(obs)[0], policy.predict(dict(obs, motors=obs["motors"] + 30))[0])
    finally:
        env.close()
    protocol = ProtocolConfig(n_home=2, n_previous=1, repeat_positions=0, repeats=0, detector="projection")
    report, _ = evaluate(f"ppo:{tmp_path / 'agent'}", build=0, out_dir=tmp_path / "r", config=protocol, progress=False)
    assert report["trials"] == 3


@pytest.mark.parametrize("observe", [(), ("imu", "imu"), ("target_px",)])
def test_observe_names_distinct_known_features(observe):
    with pytest.raises(ValueError, match="observe must name distinct features among target_offset"):
        AgentConfig(observe=observe)
    with pytest.raises(ValueError, match="the pixels agent sees images"):
        AgentConfig(agent="pixels", observe=("motors",))
