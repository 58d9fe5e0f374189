"""`Dijit/Stabilize-v3`: the neck perturbation and its speeds, the late detections, the metrics,
the docstring's tables, the clear errors, and the homography-stabilize baseline against holding still."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.envs.dijit_env import DijitEnv
from dijit_gym.head import CAMERAS, MOTOR_INDEX, TICK_HZ
from dijit_gym.tasks import get_task, perturbations, stabilize
from dijit_gym.tasks.base import latest_env_id
from dijit_gym.tasks.stabilize import EPISODE_TICKS, SPEC, StabilizeTask, stabilize_metrics

ENV_ID = SPEC.env_id
NECK = [MOTOR_INDEX[n] for n in ("neck_pan", "neck_left", "neck_right")]
SINE = {"kind": "sinusoid", "frequency_hz": 0.5, "yaw_amplitude_deg": 8.0, "pitch_amplitude_deg": 3.0, "depth_m": 1.0}


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV_ID)
    yield e
    e.close()


def _run(env, actions=None, *, seed=0, options=None, steps=EPISODE_TICKS):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, 0.0, info)]
    truncated = False
    for i in range(steps):
        action = np.zeros(4, np.float32) if actions is None else actions[i]
        obs, reward, terminated, truncated, info = env.step(action)
        assert not terminated
        out.append((obs, reward, info))
    return out, truncated


def test_the_registered_id_drives_the_neck_by_the_perturbation_whatever_the_action(env):
    assert ENV_ID == "Dijit/Stabilize-v3" and gym.spec(ENV_ID).max_episode_steps == EPISODE_TICKS == 180
    assert isinstance(env.unwrapped.task_model, StabilizeTask) and env.action_space.shape == (4,)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (EPISODE_TICKS, 4)).astype(np.float32)
    steps, truncated = _run(env, actions, options={"target": SINE})
    assert truncated
    perturbation = env.unwrapped.task_model.perturbation
    necks = np.array([obs["motors"][NECK] for obs, _, _ in steps[1:]])
    np.testing.assert_array_equal(necks, [perturbation.command(k + 1) for k in range(EPISODE_TICKS)])
    still = round(perturbations.ONSET_S * TICK_HZ)
    assert np.all(necks[:still] == 0) and np.ptp(necks[:, 0]) >= 14  # still, then +/-8 deg of pan
    assert np.all(necks[:, 1] == necks[:, 2]) and np.ptp(necks[:, 1]) >= 5  # pitch: both side servos


def test_check_env_passes_in_features_and_both_modes():
    for kwargs in ({}, {"obs_mode": "both", "image_size": (64, 48), "obs_image_size": (16, 16)}):
        e = gym.make(ENV_ID, **kwargs)
        try:
            check_env(e.unwrapped, skip_render_check=True)
        finally:
            e.close()


def test_seeded_episodes_are_identical_and_seeds_differ():
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, (40, 4)).astype(np.float32)
    runs = []
    for _ in range(2):
        e = gym.make(ENV_ID)
        try:
            runs.append(_run(e, actions, seed=7, steps=40)[0])
            other = e.reset(seed=8)[1]["perturbation"]
        finally:
            e.close()
    for (obs_a, r_a, info_a), (obs_b, r_b, info_b) in zip(*runs):
        assert r_a == r_b and info_a["left_slip_deg_s"] == info_b["left_slip_deg_s"]
        for key in obs_a:
            np.testing.assert_array_equal(obs_a[key], obs_b[key])
    assert other != runs[0][0][2]["perturbation"]


def test_the_neck_speeds_are_the_servo_tables_and_fast_draws_are_slowed_to_half_of_them():
    from dijit_gym.sim.servo import SERVOS

    assert perturbations.NECK_PAN_SPEED_DEG_S == SERVOS["20kg"].no_load_speed_dps
    assert perturbations.NECK_SIDE_SPEED_DEG_S == SERVOS["HS-422"].no_load_speed_dps
    ranges = perturbations.PerturbationRanges(frequency_hz=(3.0, 3.0), yaw_amplitude_deg=(30.0, 30.0))
    for seed in range(6):
        p = ranges.draw(np.random.default_rng(seed), EPISODE_TICKS, TICK_HZ)
        speed = np.abs(np.diff(p.commands[:, :2].astype(float), axis=0)) * TICK_HZ
        # whole-degree commands: at most a degree per tick above the cap
        assert np.all(speed.max(axis=0) <= np.array(perturbations.MAX_SPEED_DEG_S) + TICK_HZ)
        assert p.speed_scale < 0.6 if p.kind == "sinusoid" else p.speed_scale <= 1.0
    slow = perturbations.PerturbationRanges().draw(np.random.default_rng(0), EPISODE_TICKS, TICK_HZ)
    assert slow.speed_scale == 1.0


def test_detections_arrive_visual_latency_late_and_the_imu_is_current():
    seen = {}
    for latency in (0.0, 0.1):
        e = gym.make(ENV_ID, visual_latency_s=latency)
        try:
            seen[latency] = _run(e, seed=3, options={"target": SINE}, steps=60)[0]
        finally:
            e.close()
    late, prompt = seen[0.1], seen[0.0]
    assert late[0][2]["visual_latency_ticks"] == 6
    for n in range(6, 61):
        np.testing.assert_array_equal(late[n][0]["target_px"], prompt[n - 6][0]["target_px"])
        np.testing.assert_array_equal(late[n][0]["imu"], prompt[n][0]["imu"])
    assert not np.array_equal(late[50][0]["target_px"], prompt[50][0]["target_px"])  # the head turned


def test_still_eyes_slip_at_the_heads_speed_and_lose_the_target(env):
    """Eyes held still on a turning head: the target's image moves about as fast as the neck turns
    the head, and the error grows to about the neck's amplitude."""
    steps, _ = _run(env, options={"target": {**SINE, "pitch_amplitude_deg": 0.0}})
    infos = [info for _, _, info in steps[1:]]
    metrics = stabilize_metrics(infos)
    head_speed = 2 * np.pi * SINE["frequency_hz"] * SINE["yaw_amplitude_deg"] / np.sqrt(2)  # the sine's RMS speed
    for cam in CAMERAS:
        assert 0.6 * head_speed < metrics[f"{cam}_rms_slip_deg_s"] < 1.5 * head_speed, cam
        assert metrics[f"{cam}_rms_error_deg"] > 3.0 and metrics[f"{cam}_within_1deg"] < 0.3, cam
    still = [i for i in infos if not i["scored"]][-10:]  # before the neck moves: no slip but noise
    assert all(i["left_slip_deg_s"] < 3.0 for i in still)


def test_metrics_of_synthetic_episodes():
    def infos(slip, err):
        return [
            {
                "scored": k >= 30,
                **{f"{c}_slip_deg_s": slip[k] for c in CAMERAS},
                **{f"{c}_error_deg": err[k] for c in CAMERAS},
            }
            for k in range(len(slip))
        ]

    n = EPISODE_TICKS
    m = stabilize_metrics(
        infos(np.r_[np.full(30, 99.0), np.full(n - 30, 3.0)], np.r_[np.full(30, 9.0), np.linspace(0, 2, n - 30)])
    )
    assert m["left_rms_slip_deg_s"] == pytest.approx(3.0) and m["right_within_1deg"] == pytest.approx(0.5, abs=0.01)
    assert m["left_rms_error_deg"] == pytest.approx(np.sqrt(np.mean(np.linspace(0, 2, n - 30) ** 2)))


def test_the_docstring_tables_match_the_task():
    doc = stabilize.__doc__
    args = dict(re.findall(r"^\| `(\w+)` \| ([^|]+) \|", doc.split("## Arguments")[1].split("##")[0], flags=re.M))
    assert {k: v.strip() for k, v in args.items()} == {k: repr(v).replace("'", '"') for k, v in SPEC.kwargs.items()}
    metrics = re.findall(r"^\| `(\w+)` \| ([\w/]+) \|", doc.split("## Metrics")[1].split("##")[0], flags=re.M)
    assert metrics == [(m.name, m.unit) for m in StabilizeTask.metrics]
    assert StabilizeTask.metrics[0].name == StabilizeTask.main_metric
    flat = " ".join(doc.split())
    assert f"{EPISODE_TICKS} ticks ({EPISODE_TICKS / TICK_HZ:g} s)" in flat
    assert f"Box(-1, 1, ({len(StabilizeTask.motors)},), float32)" in doc
    assert f"`slip_weight` being {stabilize.SLIP_WEIGHT:g} deg per deg/s by default (`SLIP_WEIGHT`" in flat
    assert f"first {perturbations.ONSET_S:g} s" in flat
    for key, (lo, hi) in stabilize.LIMITS.items():
        assert f"within {'(' if key == 'frequency_hz' else '['}{lo:g}, {hi:g}]" in args[key] or key in flat
    for speed in (perturbations.NECK_PAN_SPEED_DEG_S, perturbations.NECK_SIDE_SPEED_DEG_S):
        assert f"{speed:.0f} deg/s" in flat
    assert "half each neck servo's" in flat and perturbations.SPEED_SHARE == 0.5
    assert get_task("stabilize") is SPEC and StabilizeTask.baseline_policy == "homography-stabilize"
    assert all(f"takes `{name}`" in flat for name in StabilizeTask.env_kwargs)


def test_reward_terms_are_minus_half_each_eyes_error_and_weighted_slip(env):
    steps, _ = _run(env, options={"target": SINE}, steps=50)
    for _, reward, info in steps[1:]:
        expected = {}
        for c in CAMERAS:
            expected[f"{c}_error"] = -info[f"{c}_error_deg"] / 2
            expected[f"{c}_slip"] = -stabilize.SLIP_WEIGHT * info[f"{c}_slip_deg_s"] / 2
        assert info["reward_terms"] == expected and reward == pytest.approx(sum(expected.values()))


@pytest.mark.parametrize(
    "kwargs,error,match",
    [
        ({"control": "saccade"}, ValueError, "control must be 'frame'"),
        ({"perturbation": "walk"}, ValueError, "perturbation must be one of"),
        ({"visual_latency_s": 1.0}, ValueError, r"visual_latency_s must be a number in \[0, 0.5\]"),
        ({"frequency_hz": (0.0, 1.0)}, ValueError, "frequency_hz must be"),
        ({"yaw_amplitude_deg": 5.0}, ValueError, r"yaw_amplitude_deg must be \(lo, hi\)"),
        ({"pitch_amplitude_deg": (0.0, 40.0)}, ValueError, "pitch_amplitude_deg must be"),
        ({"neck": True}, ValueError, "neck is not a kwarg of task 'stabilize'"),
        ({"amplitude": 1}, TypeError, r"unexpected keyword arguments \['amplitude'\]; task 'stabilize' takes its own"),
    ],
)
def test_bad_kwargs_get_one_clear_error(kwargs, error, match):
    with pytest.raises(error, match=match) as info:
        DijitEnv(**{"task": "stabilize", "control": "frame", **kwargs})
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "options,error,match",
    [
        ({"start": "previous"}, ValueError, r"'start' for task='stabilize' must be one of \('home',\)"),
        ({"target": {"kind": "step"}}, ValueError, "target kind must be one of"),
        ({"target": {"speed": 3.0}}, ValueError, r"unknown target keys \['speed'\] for task 'stabilize'"),
        ({"target": {"frequency_hz": 0.0}}, ValueError, "target frequency_hz must be"),
        ({"target": {"yaw_amplitude_deg": 45.0}}, ValueError, "target yaw_amplitude_deg must be"),
        ({"target": (1, 2)}, TypeError, "reset option 'target' for task 'stabilize' must be a dict"),
    ],
)
def test_bad_reset_options_get_one_clear_error(env, options, error, match):
    with pytest.raises(error, match=match):
        env.reset(options=options)
    env.reset(seed=0)


class _Hold:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(4, np.float32), state


def _episode_metrics(env, policy, options, seed=0):
    obs, _ = env.reset(seed=seed, options=options)
    infos, state, start = [], None, True
    for _ in range(EPISODE_TICKS):
        action, state = policy.predict(obs, state, np.array([start]))
        start = False
        obs, _, _, _, info = env.step(action)
        infos.append(info)
    return stabilize_metrics(infos)


@pytest.mark.parametrize("kind", ["sinusoid", "random"])
def test_the_homography_stabilize_baseline_holds_the_target_far_better_than_still_eyes(env, pursuit_calibration, kind):
    from baselines.homography.stabilize import HomographyStabilizePolicy

    base = env.unwrapped
    policy = HomographyStabilizePolicy(
        pursuit_calibration[0], base.action_mapping, base.head.image_size, latency_ticks=3
    )
    options = {"target": {**SINE, "kind": kind}}
    held = _episode_metrics(env, _Hold(), options)
    stabilised = _episode_metrics(env, policy, options)
    for cam in CAMERAS:
        assert stabilised[f"{cam}_rms_error_deg"] < 0.4 * held[f"{cam}_rms_error_deg"], cam
        assert stabilised[f"{cam}_within_1deg"] > held[f"{cam}_within_1deg"] + 0.3, cam


def test_the_baseline_is_registered_and_refuses_other_tasks(env, pursuit_calibration):
    from dijit_gym.evaluation.policies import make_policy

    path = pursuit_calibration[1]
    policy = make_policy("homography-stabilize", env, calibration_path=path, progress=False)
    assert policy.latency_ticks == env.unwrapped.task_model.latency_ticks == 3
    other = gym.make(latest_env_id("Dijit/Pursuit"))
    try:
        with pytest.raises(ValueError, match="homography-stabilize drives task 'stabilize'"):
            make_policy("homography-stabilize", other, calibration_path=path, progress=False)
    finally:
        other.close()


def test_the_slip_weight_sets_the_rewards_slip_charge():
    import gymnasium as gym

    rewards = {}
    for weight in (0.0, 0.02):
        env = gym.make("Dijit/Stabilize-v3", build_seed=0, slip_weight=weight)
        try:
            env.reset(seed=3)
            total, slips = 0.0, []
            for _ in range(90):  # the neck starts at 0.5 s (30 ticks)
                _, reward, _, _, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
                terms = info["reward_terms"]
                assert reward == pytest.approx(sum(terms.values()))
                slips.append(sum(info[f"{cam}_slip_deg_s"] for cam in ("left", "right")) / 2)
                assert terms["left_slip"] + terms["right_slip"] == pytest.approx(-weight * slips[-1])
                total += reward
            assert max(slips) > 1.0  # the eyes held still slip as the neck turns
            rewards[weight] = total
        finally:
            env.close()
    assert rewards[0.0] > rewards[0.02]  # the same tick, charged its slip or not
    with pytest.raises(ValueError, match="slip_weight"):
        gym.make("Dijit/Stabilize-v3", build_seed=0, slip_weight=-1.0)
