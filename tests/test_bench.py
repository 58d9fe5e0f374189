"""`dijit bench`: bad input refused up front, exit status follows the targets, floors like the env."""

import json
import re

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym import benchmark
from dijit_gym.cli import main


@pytest.mark.parametrize("seconds", ["0", "-1", "-0.0", "nan", "inf", "1e300", "abc"])
def test_bench_refuses_bad_seconds_in_one_line(seconds, capsys):
    assert main(["bench", "--seconds", seconds]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "--seconds" in err and "(0, 3600]" in err


@pytest.mark.parametrize("value", [0, -3.0, float("nan"), float("inf"), "2", True, None])
def test_run_env_benchmark_refuses_bad_seconds(value):
    with pytest.raises(ValueError, match="seconds must be a number"):
        benchmark.run_env_benchmark(seconds=value)


def test_bench_refuses_an_unwritable_out_before_measuring(tmp_path, capsys, monkeypatch):
    def no_measuring(**_):
        raise AssertionError("the benchmark ran before --out was checked")

    monkeypatch.setattr(benchmark, "run_env_benchmark", no_measuring)
    assert main(["bench", "--seconds", "1", "--out", str(tmp_path)]) == 2  # a folder
    assert main(["bench", "--seconds", "1", "--out", "/proc/dijit-bench.json"]) == 2  # the kernel refuses
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "is a folder" in err[0] and "cannot write in /proc" in err[1]


@pytest.fixture
def impossible_pixels_target(monkeypatch):
    """A target no machine meets, so the real measurement must miss it."""
    monkeypatch.setitem(benchmark.TARGETS, "pixels_env_steps_per_s_min", 1e12)


def test_bench_exits_1_when_a_target_is_missed(impossible_pixels_target, tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--seconds", "0.05", "--out", str(out)]) == 1
    assert re.search(r"target missed: .*pixels_rate", capsys.readouterr().err)
    result = json.loads(out.read_text())
    assert result["pass"]["pixels_rate"] is False
    assert result["pixels"]["floor_renderer"]["offsamples"] == 0


def test_bench_no_fail_exits_0_when_a_target_is_missed(impossible_pixels_target, capsys):
    assert main(["bench", "--seconds", "0.05", "--no-fail"]) == 0
    captured = capsys.readouterr()
    assert re.search(r"target missed: .*pixels_rate", captured.err)
    assert json.loads(captured.out)["pass"]["pixels_rate"] is False


def test_missed_targets_names_each_missed_target():
    result = {"pass": {"features_overhead": True, "pixels_rate": False}}
    assert benchmark.missed_targets(result) == ["pixels_rate"]
    assert benchmark.missed_targets({"pass": {"a": True}}) == []


def _pinhole(seed: int):
    """Build `seed` with its lenses made pinholes (the floor draws through MuJoCo's own camera)."""
    import dataclasses

    from dijit_gym.camera_model import NO_DISTORTION
    from dijit_gym.sim import BuildParams

    build = BuildParams.from_seed(seed)
    eyes = {cam: dataclasses.replace(eye, distortion=NO_DISTORTION) for cam, eye in build.eyes.items()}
    return dataclasses.replace(build, eyes=eyes)


def test_the_floor_draws_the_frame_the_env_draws_before_its_lens_remap():
    env = gym.make("Dijit/Fixation-v3", obs_mode="pixels", build=1)  # a distorting lens
    try:
        env.reset(seed=0)
        head, size = env.unwrapped.head, env.unwrapped.obs_image_size
        frame = benchmark.render_frame_size(head, size)
        assert frame != size  # the margin the remap needs
        assert head._renderers[size].render(head.data)["left"][0].shape == (frame[1], frame[0], 3)
    finally:
        env.close()


def test_the_render_floor_has_the_envs_settings_and_draws_the_envs_picture():
    env = gym.make("Dijit/Fixation-v3", obs_mode="pixels", build=_pinhole(1))
    try:
        env.reset(seed=0)
        head = env.unwrapped.head
        size = env.unwrapped.obs_image_size
        env_renderer = head._renderers[size]
        model = head.model
        samples_before = model.vis.quality.offsamples
        floor, option = benchmark.floor_renderer(model, *size)
        try:
            assert model.vis.quality.offsamples == samples_before  # the model is left as it was
            mujoco.mj_camlight(model, head.data)
            floor.update_scene(head.data, camera="left", scene_option=option)
            floor_image = floor.render().copy()
            floor_settings = benchmark.renderer_settings(floor._mjr_context, floor.scene, option)
            env_image = env_renderer.render(head.data)["left"][0]
            env_settings = benchmark.renderer_settings(env_renderer._ctx, env_renderer._scene, env_renderer._option)
        finally:
            floor.close()
    finally:
        env.close()
    # The env draws both eyes side by side in one framebuffer; the floor one image of the same size.
    assert env_settings.pop("framebuffer") == [2 * size[0], size[1]]
    assert floor_settings.pop("framebuffer") == list(size)
    assert floor_settings == env_settings
    assert floor_settings["offsamples"] == 0 and not floor_settings["shadows"]
    assert floor_image.shape == env_image.shape == (size[1], size[0], 3)
    diff = np.abs(floor_image.astype(int) - env_image.astype(int))
    assert diff.mean() < 0.05 and diff.max() <= 2


def test_bench_sets_each_task_env_beside_the_frame_level_fixation_env(monkeypatch, capsys):
    monkeypatch.setitem(benchmark.TARGETS, "task_vs_fixation_frames_min", 1e9)  # no env is that fast
    assert main(["bench", "--seconds", "0.05"]) == 1
    result = json.loads(capsys.readouterr().out)
    tasks = result["tasks"]
    assert tasks["reference"] == tasks["fixation_frames"]["env_id"] and "FixationFrames" in tasks["reference"]
    assert tasks["pursuit"]["env_id"] == "Dijit/Pursuit-v3" and tasks["detector"] == "projection"
    pursuit = tasks["pursuit"]
    assert pursuit["vs_fixation_frames"] == pytest.approx(
        pursuit["env_steps_per_s"] / tasks["fixation_frames"]["env_steps_per_s"]
    )
    assert len(pursuit["vs_fixation_frames_rounds"]) == 7 and result["pass"]["pursuit_vs_fixation_frames"] is False
    assert benchmark.task_env_ids() == {
        "pursuit": "Dijit/Pursuit-v3",
        "search": "Dijit/Search-v3",
        "stabilize": "Dijit/Stabilize-v3",
    }
    assert (pursuit["unit"], tasks["search"]["unit"]) == ("steps", "ticks")  # search: a step is a saccade
    assert tasks["search"]["vs_fixation_frames"] == pytest.approx(
        tasks["search"]["env_ticks_per_s"] / tasks["fixation_frames"]["env_steps_per_s"]
    )
    stabilize = tasks["stabilize"]
    assert stabilize["vs_fixation_frames"] == pytest.approx(
        stabilize["env_steps_per_s"] / tasks["fixation_frames"]["env_steps_per_s"]
    )
    assert result["pass"]["stabilize_vs_fixation_frames"] is False
