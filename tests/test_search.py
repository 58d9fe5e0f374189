"""`Dijit/Search-v3`: the marker starts out of both views, success ends the episode, the metrics,
the docstring's tables, the clear errors, and the homography-search baseline against random."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.envs.dijit_env import DijitEnv
from dijit_gym.head import CAMERAS
from dijit_gym.tasks import get_task, search
from dijit_gym.tasks.base import latest_env_id
from dijit_gym.tasks.search import EPISODE_STEPS, SPEC, SearchTask, search_metrics

ENV_ID = SPEC.env_id
NECK = slice(6, 9)


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV_ID)
    yield e
    e.close()


def test_the_marker_starts_outside_both_views_within_the_search_range(env):
    assert ENV_ID == "Dijit/Search-v3" and gym.spec(ENV_ID).max_episode_steps == EPISODE_STEPS == 24
    assert env.action_space.shape == (7,) and env.unwrapped.control == "saccade"
    for seed in range(8):
        obs, info = env.reset(seed=seed)
        assert np.all(obs["target_visible"] == 0), seed
        sim, target = env.unwrapped.head, env.unwrapped.head.simulation().target_position
        for cam in CAMERAS:
            pixel = sim.project(cam, target)
            assert pixel is None or not sim.intrinsics(cam).in_image(pixel), (seed, cam)
        assert abs(info["target"]["yaw_deg"]) <= search.SEARCH_YAW_DEG
        assert abs(info["target"]["elevation_deg"]) <= search.SEARCH_ELEVATION_DEG


def test_check_env_passes():
    e = gym.make(ENV_ID)
    try:
        check_env(e.unwrapped, skip_render_check=True)
    finally:
        e.close()


def test_seeded_episodes_are_identical():
    actions = np.random.default_rng(2).uniform(-1, 1, (4, 7)).astype(np.float32)
    runs = []
    for _ in range(2):
        e = gym.make(ENV_ID)
        try:
            out = [e.reset(seed=5)]
            out += [e.step(a) for a in actions]
            runs.append(out)
        finally:
            e.close()
    (reset_a, *steps_a), (reset_b, *steps_b) = runs
    assert reset_a[1] == reset_b[1]  # the same target drawn
    for a, b in zip([reset_a, *steps_a], [reset_b, *steps_b]):
        for key in a[0]:
            np.testing.assert_array_equal(a[0][key], b[0][key])
    for a, b in zip(steps_a, steps_b):
        assert a[1:4] == b[1:4] and a[4]["left_error_deg"] == b[4]["left_error_deg"]  # reward, ends, error


def test_turning_to_the_marker_finds_it_and_fixating_it_ends_the_episode(env, pursuit_calibration):
    """A marker 50 deg to the left: the neck turns to it, it comes into view, the baseline's
    saccades fixate it, the episode terminates with success; time and neck travel add up."""
    from baselines.homography.search import HomographySearchPolicy

    policy = HomographySearchPolicy(pursuit_calibration[0], env.unwrapped.action_mapping, env.unwrapped.head.image_size)
    obs, info = env.reset(seed=0, options={"target": {"yaw_deg": 50.0, "elevation_deg": 0.0, "depth_m": 1.0}})
    necks, infos, start = [obs["motors"][NECK]], [], True
    for _ in range(EPISODE_STEPS):
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        obs, reward, terminated, truncated, step_info = env.step(action)
        necks.append(obs["motors"][NECK])
        infos.append(step_info)
        assert reward == pytest.approx(sum(step_info["reward_terms"].values()))
        if terminated or truncated:
            break
    assert terminated and infos[-1]["success"] and not any(i["success"] for i in infos[:-1])
    assert all(infos[-1][f"{cam}_error_deg"] <= 1.0 for cam in CAMERAS)
    assert necks[-1][0] > 20  # the neck turned left
    metrics = search_metrics(infos)
    assert metrics["success"] == 1.0 and metrics["time_to_fixate_s"] == infos[-1]["time_s"] > 0.1
    assert metrics["neck_travel_deg"] == pytest.approx(np.abs(np.diff(np.array(necks), axis=0)).sum())
    with pytest.raises(RuntimeError, match="terminated=True"):
        env.step(np.zeros(7, np.float32))


def test_metrics_of_a_failed_episode():
    infos = [{"success": False, "time_s": 0.2 * k, "neck_travel_deg": 30.0 * k} for k in range(1, 4)]
    m = search_metrics(infos)
    assert m["success"] == 0.0 and np.isnan(m["time_to_fixate_s"]) and m["neck_travel_deg"] == 90.0


def test_the_docstring_tables_match_the_task():
    doc = search.__doc__
    flat = " ".join(doc.split())
    metrics = re.findall(r"^\| `(\w+)` \| ([\w/]+) \|", doc.split("## Metrics")[1].split("##")[0], flags=re.M)
    assert metrics == [(m.name, m.unit) for m in SearchTask.metrics]
    assert SearchTask.metrics[0].name == SearchTask.main_metric == "success"
    assert f"Box(-1, 1, ({len(SearchTask.motors)},), float32)" in doc and SPEC.kwargs == {}
    assert f"truncates after {EPISODE_STEPS} saccades" in flat
    assert f"+/-`SEARCH_YAW_DEG` ({search.SEARCH_YAW_DEG:g})" in flat
    assert f"+/-`SEARCH_ELEVATION_DEG` ({search.SEARCH_ELEVATION_DEG:g})" in flat
    assert f"errors are <= {search.SUCCESS_DEG:g} deg" in flat and SearchTask.env_kwargs == ()
    assert get_task("search") is SPEC and SearchTask.baseline_policy == "homography-search"


@pytest.mark.parametrize(
    "kwargs,error,match",
    [
        ({"control": "frame"}, ValueError, "control must be 'saccade'"),
        ({"neck": True}, ValueError, "neck is not a kwarg of task 'search'"),
        ({"lost_target_error_deg": 5.0}, ValueError, "lost_target_error_deg is not a kwarg of task 'search'"),
        ({"speed": 1}, TypeError, r"unexpected keyword arguments \['speed'\]; task 'search' takes none of its own"),
    ],
)
def test_bad_kwargs_get_one_clear_error(kwargs, error, match):
    with pytest.raises(error, match=match) as info:
        DijitEnv(**{"task": "search", "control": "saccade", **kwargs})
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "options,error,match",
    [
        ({"start": "previous"}, ValueError, r"'start' for task='search' must be one of \('home',\)"),
        ({"target": {"yaw_deg": 200.0}}, ValueError, "target yaw_deg must be"),
        ({"target": {"azimuth": 3.0}}, ValueError, r"unknown target keys \['azimuth'\] for task 'search'"),
        ({"target": {"yaw_deg": 0.0, "elevation_deg": 0.0}}, ValueError, "is in view at home"),
        ({"target": "left"}, TypeError, "reset option 'target' for task 'search' must be a dict"),
    ],
)
def test_bad_reset_options_get_one_clear_error(env, options, error, match):
    with pytest.raises(error, match=match):
        env.reset(options=options)
    env.reset(seed=0)


def test_the_baseline_finds_most_markers_and_random_none(env, pursuit_calibration):
    from dijit_gym.evaluation.episodes import run_episodes
    from dijit_gym.evaluation.policies import make_policy

    base = make_policy("homography-search", env, calibration_path=pursuit_calibration[1], progress=False)
    found = [r["metrics"]["success"] for r in run_episodes(env, base, 6, seed=3)[0]]
    flailing = make_policy("random", env, seed=0)
    lucky = [r["metrics"]["success"] for r in run_episodes(env, flailing, 6, seed=3)[0]]
    assert np.mean(found) >= 0.8 and np.mean(lucky) <= 0.2
    other = gym.make(latest_env_id("Dijit/Stabilize"))
    try:
        with pytest.raises(ValueError, match="homography-search drives task 'search'"):
            make_policy("homography-search", other, calibration_path=pursuit_calibration[1], progress=False)
    finally:
        other.close()
