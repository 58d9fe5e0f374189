"""`Dijit/Pursuit-v3`: the moving target, the visual latency, the metrics, the docstring's tables,
the clear errors, and the homography-pursuit baseline against holding still."""

from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.envs.dijit_env import DijitEnv
from dijit_gym.head import CAMERAS, TICK_HZ
from dijit_gym.tasks import get_task, pursuit
from dijit_gym.tasks.base import latest_env_id
from dijit_gym.tasks.pursuit import EPISODE_TICKS, SPEC, PursuitTask, pursuit_metrics

ENV_ID = SPEC.env_id
RAMP = {"kind": "step_ramp", "direction_deg": 0.0, "speed_deg_s": 20.0, "onset_s": 0.5, "depth_m": 1.0}
SINE = {"kind": "sinusoid", "direction_deg": 0.0, "frequency_hz": 0.5, "amplitude_deg": 6.0, "depth_m": 1.0}


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV_ID)
    yield e
    e.close()


def _run(env, actions=None, *, seed=0, options=None, steps=EPISODE_TICKS):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, 0.0, info)]
    for i in range(steps):
        action = np.zeros(4, np.float32) if actions is None else actions[i]
        obs, reward, terminated, truncated, info = env.step(action)
        assert not terminated
        out.append((obs, reward, info))
    return out, truncated


def test_the_registered_id_is_the_pursuit_task_at_60_hz_with_a_3_s_limit(env):
    assert ENV_ID == "Dijit/Pursuit-v3" and gym.spec(ENV_ID).max_episode_steps == EPISODE_TICKS == 180
    assert isinstance(env.unwrapped.task_model, PursuitTask) and env.unwrapped.control == "frame"
    assert env.action_space.shape == (4,)
    _, truncated = _run(env, steps=EPISODE_TICKS)
    assert truncated


def test_check_env_passes_in_features_and_both_modes():
    for kwargs in ({}, {"obs_mode": "both", "image_size": (64, 48), "obs_image_size": (16, 16)}):
        e = gym.make(ENV_ID, **kwargs)
        try:
            check_env(e.unwrapped, skip_render_check=True)
        finally:
            e.close()


def test_seeded_episodes_are_identical_and_seeds_differ():
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.3, 0.3, (40, 4)).astype(np.float32)
    runs = []
    for _ in range(2):
        e = gym.make(ENV_ID)
        try:
            runs.append(_run(e, actions, seed=7, steps=40)[0])
            other = e.reset(seed=8)[1]["trajectory"]
        finally:
            e.close()
    for (obs_a, r_a, info_a), (obs_b, r_b, info_b) in zip(*runs):
        assert r_a == r_b and info_a["left_error_deg"] == info_b["left_error_deg"]
        for key in obs_a:
            np.testing.assert_array_equal(obs_a[key], obs_b[key])
    assert other != runs[0][0][2]["trajectory"]


def _angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, float(a @ b) / float(np.linalg.norm(a) * np.linalg.norm(b)))))


def test_the_target_moves_as_its_trajectory_says(env):
    """At its depth from the eyes; the ramp at its speed after a step of half its sweep (against
    it); the sinusoid at its amplitude a quarter period in."""
    for spec in (RAMP, SINE):
        steps, _ = _run(env, options={"target": spec}, steps=120)
        task = env.unwrapped.task_model
        eyes, straight = task._eyes, np.array(task._basis[0])
        seen = {
            round(info["time_s"] * TICK_HZ): info["ground_truth"]["target_position"] - eyes for _, _, info in steps[1:]
        }
        assert all(np.linalg.norm(v) == pytest.approx(1.0, rel=1e-6) for v in seen.values())
        if spec is RAMP:
            assert task.trajectory.sweep_deg == pytest.approx(24.0)  # capped: 20 deg/s for 2.5 s would be 50
            assert _angle_deg(seen[29], straight) == pytest.approx(0.0, abs=1e-4)  # before the onset, 0.5 s
            assert _angle_deg(seen[30], straight) == pytest.approx(12.0, abs=1e-3)  # the step
            assert _angle_deg(seen[50], seen[51]) * TICK_HZ == pytest.approx(20.0, rel=1e-3)  # the ramp
            assert _angle_deg(seen[110], seen[111]) == pytest.approx(0.0, abs=1e-4)  # held at the end
        else:
            assert _angle_deg(seen[30], straight) == pytest.approx(6.0, abs=1e-3)


def test_detections_arrive_visual_latency_late():
    """The same seeded episode with and without latency: the late one sees the prompt one's
    detections `visual_latency_ticks` ticks later; motors and IMU are current in both."""
    seen = {}
    for latency in (0.0, pursuit.HUMAN_LATENCY_S):
        e = gym.make(ENV_ID, visual_latency_s=latency)
        try:
            steps, _ = _run(e, seed=3, options={"target": RAMP}, steps=60)
            seen[latency] = steps
        finally:
            e.close()
    late = seen[pursuit.HUMAN_LATENCY_S]
    assert late[0][2]["visual_latency_ticks"] == 6
    prompt = seen[0.0]
    for n in range(6, 61):
        np.testing.assert_array_equal(late[n][0]["target_px"], prompt[n - 6][0]["target_px"])
        np.testing.assert_array_equal(late[n][0]["imu"], prompt[n][0]["imu"])
    assert not np.array_equal(late[40][0]["target_px"], prompt[40][0]["target_px"])  # the target moved


def test_metrics_of_perfect_still_and_saccadic_tracking():
    t = np.arange(EPISODE_TICKS) / TICK_HZ
    target = np.stack([10 * np.sin(2 * np.pi * 0.5 * t), np.zeros_like(t)], axis=1)

    def infos(gaze, errors):
        return [
            {
                "scored": ti >= 0.5,
                "steady": ti >= 0.5,
                **{f"{cam}_target_deg": tuple(target[k]) for cam in CAMERAS},
                **{f"{cam}_gaze_deg": tuple(gaze[k]) for cam in CAMERAS},
                **{f"{cam}_error_deg": errors[k] for cam in CAMERAS},
            }
            for k, ti in enumerate(t)
        ]

    perfect = pursuit_metrics(infos(target, np.zeros_like(t)))
    assert perfect["left_rms_error_deg"] == 0 and perfect["right_within_1deg"] == 1.0
    assert perfect["left_gain"] == pytest.approx(1.0) and perfect["left_catch_up_saccades"] == 0
    still = pursuit_metrics(infos(np.zeros_like(target), np.abs(target[:, 0])))
    assert still["left_gain"] == pytest.approx(0.0) and still["left_catch_up_saccades"] == 0
    assert still["left_rms_error_deg"] == pytest.approx(np.sqrt(np.mean(target[t >= 0.5, 0] ** 2)))
    # a gaze that leaves the target and comes back twice: once in single-tick jumps of 4 deg, once
    # leaving over two ticks (2.5 deg each: one saccade, not two) and coming back in one
    jumpy = target.copy()
    jumpy[60:90, 0] -= 4.0
    jumpy[120, 0] -= 2.5
    jumpy[121:150, 0] -= 5.0
    lagging = pursuit_metrics(infos(jumpy, np.full_like(t, 1.5)))
    assert lagging["left_catch_up_saccades"] == 4  # down and back up, twice
    assert lagging["left_within_1deg"] == 0.0 and lagging["left_within_2deg"] == 1.0
    assert lagging["left_gain"] == pytest.approx(1.0, abs=0.02)


def test_the_docstring_tables_match_the_task():
    doc = pursuit.__doc__
    args = dict(re.findall(r"^\| `(\w+)` \| ([^|]+) \|", doc.split("## Arguments")[1].split("##")[0], flags=re.M))
    assert {k: v.strip() for k, v in args.items()} == {k: repr(v).replace("'", '"') for k, v in SPEC.kwargs.items()}
    metrics = re.findall(r"^\| `(\w+)` \| (\w+) \|", doc.split("## Metrics")[1].split("##")[0], flags=re.M)
    assert metrics == [(m.name, m.unit) for m in PursuitTask.metrics]
    assert f"{EPISODE_TICKS} ticks ({EPISODE_TICKS / TICK_HZ:g} s)" in " ".join(doc.split())
    assert f"Box(-1, 1, ({len(PursuitTask.motors)},), float32)" in doc
    assert f"The default, {pursuit.DEFAULT_LATENCY_S:g} s ({round(pursuit.DEFAULT_LATENCY_S * TICK_HZ)} ticks)" in doc
    assert f"within (0, {pursuit.LIMITS['ramp_speed_deg_s'][1]:g}]" in doc
    assert f"in [0, {pursuit.MAX_LATENCY_S:g}] s" in doc
    assert get_task("pursuit") is SPEC and PursuitTask.baseline_policy == "homography-pursuit"
    taken = " ".join(doc.split("## Arguments")[1].split("## Visual")[0].split())
    assert all(f"takes `{name}`" in taken for name in PursuitTask.env_kwargs)


def test_reward_terms_are_minus_half_each_eyes_error(env):
    steps, _ = _run(env, options={"target": SINE}, steps=5)
    for _, reward, info in steps[1:]:
        assert info["reward_terms"] == {f"{c}_error": -info[f"{c}_error_deg"] / 2 for c in CAMERAS}
        assert reward == pytest.approx(sum(info["reward_terms"].values()))


@pytest.mark.parametrize(
    "kwargs,error,match",
    [
        ({"control": "saccade"}, ValueError, "control must be 'frame'"),
        ({"trajectory": "zigzag"}, ValueError, "trajectory must be one of"),
        ({"visual_latency_s": 1.0}, ValueError, r"visual_latency_s must be a number in \[0, 0.5\]"),
        ({"visual_latency_s": "fast"}, TypeError, "visual_latency_s must be"),
        ({"ramp_speed_deg_s": (40.0, 5.0)}, ValueError, "ramp_speed_deg_s must be"),
        ({"sine_frequency_hz": 0.5}, ValueError, r"sine_frequency_hz must be \(lo, hi\)"),
        ({"sine_amplitude_deg": (0.0, 30.0)}, ValueError, "sine_amplitude_deg must be"),
        ({"corrective": "never"}, ValueError, "corrective is not a kwarg of task 'pursuit'"),
        ({"neck": True}, ValueError, "neck is not a kwarg of task 'pursuit'"),
        ({"latency": 0.1}, TypeError, r"unexpected keyword arguments \['latency'\]; task 'pursuit' takes its own"),
    ],
)
def test_bad_kwargs_get_one_clear_error(kwargs, error, match):
    kwargs = {"task": "pursuit", "control": "frame", **kwargs}
    with pytest.raises(error, match=match) as info:
        DijitEnv(**kwargs)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "options,error,match",
    [
        ({"start": "previous"}, ValueError, r"'start' for task='pursuit' must be one of \('home',\)"),
        ({"target": {"kind": "circle"}}, ValueError, "target kind must be one of"),
        ({"target": {"amplitude": 3.0}}, ValueError, r"unknown target keys \['amplitude'\] for task 'pursuit'"),
        ({"target": {"speed_deg_s": -1.0}}, ValueError, "target speed_deg_s must be"),
        ({"target": {"depth_m": 50.0}}, ValueError, "target depth_m must be"),
        ({"target": [1, 2, 3]}, TypeError, "reset option 'target' for task 'pursuit' must be a dict"),
        ({"begin": "home"}, ValueError, "unknown reset options"),
    ],
)
def test_bad_reset_options_get_one_clear_error(env, options, error, match):
    with pytest.raises(error, match=match):
        env.reset(options=options)
    env.reset(seed=0)  # the env is fine afterwards


@pytest.fixture(scope="module")
def calibration(pursuit_calibration):
    return pursuit_calibration[0]


def _episode_metrics(env, policy, options, seed=0):
    obs, info = env.reset(seed=seed, options=options)
    infos, state, start = [], None, True
    for _ in range(EPISODE_TICKS):
        action, state = policy.predict(obs, state, np.array([start]))
        start = False
        obs, _, _, _, step_info = env.step(action)
        infos.append(step_info)
    return env.unwrapped.task_model.episode_metrics(infos)


class _Hold:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(4, np.float32), state


@pytest.mark.parametrize("target", [RAMP, SINE], ids=["step_ramp", "sinusoid"])
def test_the_homography_pursuit_baseline_tracks_far_better_than_holding_still(env, calibration, target):
    from baselines.homography.pursuit import HomographyPursuitPolicy

    policy = HomographyPursuitPolicy(calibration, env.unwrapped.action_mapping, latency_ticks=3)
    tracked = _episode_metrics(env, policy, {"target": target})
    held = _episode_metrics(env, _Hold(), {"target": target})
    for cam in CAMERAS:
        assert tracked[f"{cam}_rms_error_deg"] < 0.5 * held[f"{cam}_rms_error_deg"], cam
        assert tracked[f"{cam}_within_2deg"] > held[f"{cam}_within_2deg"] + 0.3, cam
        # One episode's steady-phase gain is noisy: 0.3-0.9 over seeds 0-2 of this sinusoid on build 0.
        assert 0.2 < tracked[f"{cam}_gain"] < 1.5 and abs(held[f"{cam}_gain"]) < 0.05, cam
    if target is RAMP:  # the step against the ramp (12 deg) takes a catch-up saccade
        assert all(tracked[f"{cam}_catch_up_saccades"] >= 1 for cam in CAMERAS)


def test_the_baseline_is_registered_and_refuses_other_tasks(env, pursuit_calibration):
    from dijit_gym.evaluation.policies import make_policy

    path = pursuit_calibration[1]
    policy = make_policy("homography-pursuit", env, calibration_path=path, progress=False)
    assert policy.latency_ticks == env.unwrapped.task_model.latency_ticks == 3
    fixation = gym.make(latest_env_id("Dijit/FixationFrames"))
    try:
        with pytest.raises(ValueError, match="homography-pursuit drives task 'pursuit'"):
            make_policy("homography-pursuit", fixation, calibration_path=path, progress=False)
    finally:
        fixation.close()
