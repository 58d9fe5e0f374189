"""`dijit record`: the video holds one frame per tick, both eyes side by side, and its green ring
sits where the target truly is; bad input fails in one line before any env is built."""

from __future__ import annotations

import cv2
import gymnasium as gym
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.cli import main
from dijit_gym.evaluation.episodes import episode_seed
from dijit_gym.evaluation.policies import make_policy
from dijit_gym.head import CAMERAS
from dijit_gym.recording import CODECS, VideoFile, frame_size, ring_radius, target_pixels

SIZE = (240, 162)


def _frames(path):
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames


def _ring_centre(frame_bgr, cam):
    """Centre of the green ring's pixels in one eye's half of a frame (None: no ring there)."""
    width = SIZE[0]
    half = frame_bgr[:, :width] if cam == "left" else frame_bgr[:, width + 4 :]
    b, g, r = (half[..., i].astype(int) for i in range(3))
    ys, xs = np.nonzero((g > 160) & (r < 110) & (b < 110))
    return None if xs.size < 10 else np.array([xs.mean(), ys.mean()])


def test_the_video_shows_both_eyes_each_tick_with_the_ring_on_the_true_target(tmp_path, capsys):
    out = tmp_path / "clips" / "pursuit.mp4"
    argv = ["record", "--task", "pursuit", "--policy", "naive", "--out", str(out), "--no-progress"]
    assert main([*argv, "--image-size", f"{SIZE[0]}x{SIZE[1]}"]) == 0
    assert "211 frames" in capsys.readouterr().out
    frames = _frames(out)  # reset + 180 ticks, the last held for the default 0.5 s
    assert len(frames) == 181 + 30 and frames[0].shape == (SIZE[1], 2 * SIZE[0] + 4, 3)
    assert np.abs(frames[-1].astype(int) - frames[-30].astype(int)).mean() < 1.0  # held (mp4v is lossy)
    assert frame_size(SIZE) == (frames[0].shape[1], frames[0].shape[0])
    assert not list(out.parent.glob(".*partial*"))  # written beside, renamed into place
    # The same seeded episode again (recording changed nothing in it): where the target truly was.
    env = gym.make("Dijit/Pursuit-v3", image_size=SIZE, build_seed=0)
    try:
        policy = make_policy("naive", env, seed=0)
        obs, _ = env.reset(seed=episode_seed(0, 0))
        truth = [target_pixels(env)]
        state, start = None, np.ones(1, bool)
        for _ in range(180):
            action, state = policy.predict(obs, state=state, episode_start=start)
            start = np.zeros(1, bool)
            obs = env.step(action)[0]
            truth.append(target_pixels(env))
    finally:
        env.close()
    margin = ring_radius(SIZE[0]) + 3
    checked, moved = 0, []
    for frame, pixels in zip(frames, truth):
        for cam in CAMERAS:
            p = pixels[cam]
            if p is None or not (margin < p[0] < SIZE[0] - margin and margin < p[1] < SIZE[1] - margin):
                continue
            seen = _ring_centre(frame, cam)
            assert seen is not None and np.linalg.norm(seen - p) < 2.0, (cam, seen, p)
            checked += 1
            moved.append(p)
    assert checked > 50 and np.ptp(np.array(moved)[:, 0]) > 20  # the ring moved with the target


@pytest.mark.parametrize("suffix", sorted(CODECS))
def test_each_container_is_written_by_this_opencv(tmp_path, suffix):
    video = VideoFile(tmp_path / f"v{suffix}", (64, 32))
    for i in range(3):
        video.write(np.full((32, 64, 3), 60 * i, np.uint8))
    path = video.finish()
    frames = _frames(path)
    assert len(frames) == 3 and frames[0].shape == (32, 64, 3)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--out", "run.gif"], "video file run.gif must end in one of .mp4, .avi"),
        (["--out", "{tmp}/folder.mp4"], "is a folder; give a file name"),
        (["--task", "saccade"], "unknown task 'saccade'"),
        (["--task", "pursuit", "--policy", "greedy"], "unknown policy 'greedy'"),
        (["--task", "none", "--policy", "random"], "task 'none' has no target to record"),
        (["--task", "pursuit", "--policy", "random", "--episodes", "0"], "--episodes must be >= 1"),
        (["--task", "pursuit", "--policy", "random", "--hold-s", "-1"], "--hold-s must be in [0, 10] seconds"),
    ],
)
def test_bad_input_fails_in_one_line_before_any_env_is_built(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.setattr(gym, "make", lambda *a, **k: pytest.fail("an env was made"))
    (tmp_path / "folder.mp4").mkdir()
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "run.mp4")]
    monkeypatch.chdir(tmp_path)
    assert main(["record", *argv, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
    assert [p.name for p in tmp_path.iterdir()] == ["folder.mp4"]  # nothing written


def test_saccade_steps_last_as_many_frames_as_their_ticks(tmp_path):
    """Search steps by saccades: each step's settled view lasts as many 60 Hz frames as it took ticks."""
    from dijit_gym.recording import record_episodes

    env = gym.make("Dijit/Search-v3", image_size=(64, 48), build_seed=0)
    try:
        policy = make_policy("random", env, seed=0)
        video = VideoFile(tmp_path / "search.avi", frame_size((64, 48)))
        result = record_episodes(env, policy, video, progress=False)
        replay = make_policy("random", env, seed=0)
        obs, _ = env.reset(seed=episode_seed(0, 0))
        tick0, start, steps = env.unwrapped.head.state.tick, np.ones(1, bool), 0
        while True:
            action, _ = replay.predict(obs, episode_start=start)
            start = np.zeros(1, bool)
            obs, _, terminated, truncated, _ = env.step(action)
            steps += 1
            if terminated or truncated:
                break
        ticks = env.unwrapped.head.state.tick - tick0
    finally:
        env.close()
    assert ticks > 3 * steps  # a saccade settles over several ticks
    assert result["frames"] == 1 + ticks == len(_frames(tmp_path / "search.avi"))


def test_a_recording_that_fails_leaves_no_video(tmp_path):
    from dijit_gym.recording import record_episodes

    class Failing:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            raise RuntimeError("policy broke")

    env = gym.make("Dijit/Stabilize-v3", image_size=(64, 48))
    try:
        video = VideoFile(tmp_path / "run.mp4", frame_size((64, 48)))
        with pytest.raises(RuntimeError, match="policy broke"):
            record_episodes(env, Failing(), video, progress=False)
    finally:
        env.close()
    assert list(tmp_path.iterdir()) == []
