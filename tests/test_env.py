"""DijitEnv: Gymnasium conformity, determinism, rewards, observation modes and bad input."""

import inspect
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.envs.dijit_env import DijitEnv


@pytest.fixture(scope="module")
def env():
    e = gym.make("Dijit/Fixation-v3", build=1)
    yield e
    e.close()


@pytest.mark.parametrize(
    "env_id,kwargs",
    [
        ("Dijit/Fixation-v3", {}),
        ("Dijit/Fixation-v3", {"obs_mode": "both", "action_mode": "absolute", "neck": True}),
        ("Dijit/FixationFrames-v3", {}),
        ("Dijit/Head-v3", {"obs_image_size": (64, 48)}),
    ],
)
def test_gymnasium_check_env(env_id, kwargs):
    e = gym.make(env_id, **kwargs)
    check_env(e.unwrapped, skip_render_check=True)
    e.close()


def test_stable_baselines3_check_env():
    from stable_baselines3.common.env_checker import check_env as sb3_check

    e = gym.make("Dijit/Fixation-v3", obs_mode="both")
    sb3_check(e.unwrapped, warn=True)
    e.close()


def _rollout(env, seed, steps=6):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs["target_px"].copy()]
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        out += [obs["target_px"].copy(), obs["imu"].copy(), reward]
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs["target_px"].copy())
    return out


def test_seeded_resets_reproduce_episodes_exactly(env):
    a, b = _rollout(env, 11), _rollout(env, 11)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    c = _rollout(env, 12)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_reward_is_minus_the_mean_error_and_its_terms_add_up(env):
    env.reset(seed=3)
    _, reward, _, _, info = env.step(np.zeros(4, np.float32))
    assert sum(info["reward_terms"].values()) == pytest.approx(reward)
    assert reward == pytest.approx(-(info["left_error_deg"] + info["right_error_deg"]) / 2)
    # Not moving leaves each eye's error equal to its amplitude.
    assert info["left_error_deg"] == pytest.approx(info["left_amplitude_deg"], abs=0.2)


def test_ground_truth_only_in_info(env):
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"target_px", "target_visible", "motors", "imu"}
    _, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert "joint_deg" in info["ground_truth"]


def test_a_good_saccade_scores_better_than_none(env):
    """Drive the eyes with the ground-truth joint geometry: the error must drop."""
    obs, info = env.reset(
        seed=5, options={"start": "home", "target": {"amplitude_deg": 10, "direction_deg": 0, "depth_m": 1.0}}
    )
    assert info["start"] == "home"
    assert 7 < np.mean(list(info["amplitude_deg"].values())) < 13
    unwrapped = env.unwrapped
    values = unwrapped.head.state.motor_command.copy()
    for i, cam in enumerate(("left", "right")):
        k = unwrapped.head.intrinsics(cam)
        values[3 * i] += int(round(-np.degrees(np.arctan((obs["target_px"][i, 0] - k.cx) / k.fx)) / 0.7))
        values[3 * i + 1] += int(round(-np.degrees(np.arctan((obs["target_px"][i, 1] - k.cy) / k.fy)) / 0.7))
    _, _, _, _, info = env.step(unwrapped.motor_values_to_action(values))
    assert info["left_error_deg"] < 3 and info["right_error_deg"] < 3


def test_corrective_modes_set_the_episode_length():
    lengths = {}
    for mode in ("never", "always"):
        e = gym.make("Dijit/Fixation-v3", corrective=mode)
        e.reset(seed=0)
        n, done = 0, False
        while not done:
            _, _, term, trunc, _ = e.step(np.zeros(4, np.float32))
            n, done = n + 1, term or trunc
        lengths[mode] = n
        e.close()
    assert lengths == {"never": 1, "always": 2}


def test_pixel_observations_show_both_eyes_and_render_works():
    e = gym.make("Dijit/Fixation-v3", obs_mode="pixels", render_mode="rgb_array", image_size=(320, 216))
    obs, _ = e.reset(seed=0)
    assert obs["left"].shape == (84, 84, 3) and obs["left"].dtype == np.uint8
    assert not np.array_equal(obs["left"], obs["right"])
    assert obs["left"].std() > 5
    frame = e.render()
    assert frame.shape[0] == 216 and frame.shape[1] > 2 * 320
    e.close()


@pytest.mark.parametrize(
    "action,error",
    [
        (np.full(4, np.nan, np.float32), "finite"),
        (np.zeros(3, np.float32), "shape"),
        (np.array([np.inf, 0, 0, 0], np.float32), "finite"),
        ("left", "numbers"),
    ],
)
def test_bad_actions_are_rejected_and_leave_the_env_usable(env, action, error):
    env.reset(seed=0)
    state = env.unwrapped.head.state
    with pytest.raises(ValueError, match=error):
        env.step(action)
    assert env.unwrapped.head.state.tick == state.tick
    env.step(np.zeros(4, np.float32))


def test_out_of_range_actions_are_clipped_and_flagged(env):
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.full(4, 5.0, np.float32))
    assert info["action_clipped"]
    assert info["motor_values"][0] == 30  # +max_delta_deg


@pytest.mark.parametrize(
    "kwargs,error",
    [
        ({"obs_mode": "rgb"}, "obs_mode must be one of"),
        ({"backend": "ros"}, "backend must be one of"),
        ({"build": "prototype"}, "nominal"),
        ({"corrective": "sometimes"}, "corrective must be one of"),
        ({"image_size": (10, 10)}, "image_size must be"),
        ({"backend": "hardware"}, "needs port"),
        ({"start_home_prob": 2}, "start_home_prob"),
    ],
)
def test_bad_kwargs_are_rejected_naming_what_is_allowed(kwargs, error):
    with pytest.raises(ValueError, match=error):
        DijitEnv(**kwargs)


def test_unknown_kwargs_are_rejected():
    with pytest.raises(TypeError):
        gym.make("Dijit/Fixation-v3", colour="red")


def test_bad_reset_options_are_rejected(env):
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"begin": "home"})
    with pytest.raises(ValueError, match="start must be one of"):
        env.reset(options={"start": "work"})


def test_docstring_table_matches_the_signature():
    doc = inspect.getdoc(DijitEnv.__module__ and __import__("dijit_gym.envs.dijit_env", fromlist=["x"]))
    rows = dict(re.findall(r"^\| `(\w+)` \| ([^|]+) \|", doc.split("## Arguments")[1], flags=re.M))
    params = inspect.signature(DijitEnv.__init__).parameters
    assert set(rows) == {n for n, p in params.items() if n != "self" and p.kind != p.VAR_KEYWORD}
    for name, documented in rows.items():
        default = params[name].default
        documented = documented.strip()
        if documented == "91/175":
            assert default == pytest.approx(91 / 175)
        else:
            assert documented == repr(default).replace("'", '"'), name


def test_vector_envs_sync_and_async():
    for mode in ("sync", "async"):
        vec = gym.make_vec("Dijit/Fixation-v3", num_envs=2, vectorization_mode=mode)
        obs, _ = vec.reset(seed=0)
        assert obs["target_px"].shape == (2, 2, 2)
        obs, reward, term, trunc, info = vec.step(np.zeros((2, 4), np.float32))
        assert reward.shape == (2,) and np.all(reward <= 0)
        vec.close()


def test_head_env_drives_all_motors_and_optics():
    e = gym.make("Dijit/Head-v3", obs_image_size=(64, 48))
    obs, _ = e.reset(seed=0)
    action = {"motors": np.zeros(9, np.float32), "optics": np.zeros((2, 6), np.float32)}
    action["motors"][6] = 0.2  # neck pan
    action["optics"][0, 1] = 0.8  # longer exposure on the left camera
    for _ in range(20):
        obs, reward, term, trunc, info = e.step(action)
    assert reward == 0.0
    assert info["motor_values"][6] == 27
    assert obs["left"].mean() > obs["right"].mean() + 10
    e.close()


def test_optics_kwarg_reaches_the_cameras():
    from dijit_gym.head import OpticalSettings

    bright = gym.make("Dijit/Fixation-v3", obs_mode="pixels", optics=OpticalSettings(exposure_ms=20.0))
    plain = gym.make("Dijit/Fixation-v3", obs_mode="pixels")
    a, _ = bright.reset(seed=0)
    b, _ = plain.reset(seed=0)
    assert a["left"].mean() > b["left"].mean() + 10
    bright.close()
    plain.close()
