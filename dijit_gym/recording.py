"""Videos of a policy at work: both eye views side by side, the target and the gaze marked.

Each frame is `dijit_gym.envs.observations.side_by_side` of the cameras' full-resolution images
(its crosshair at each image centre is the gaze: the paper takes the image centre for the
optical axis), with a green ring where the target truly is in each image (ground truth, where
the head offers simulation access; the detection otherwise) and a line of text: the episode,
the time and each eye's error. Frames are written at 60 fps by OpenCV's `VideoWriter`, so a
60 Hz task plays in real time; a saccade-level step (fixation) shows its settled view for as
many frames as the step took ticks; each episode's last frame is held a while (`hold_s`) so
that a fixation's half second shows. Recording changes nothing in the episode (`capture_aside`).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from dijit_gym.atomic import check_output_file
from dijit_gym.envs.observations import side_by_side
from dijit_gym.head import CAMERAS, TICK_HZ, simulation_access

#: container -> the FourCC that opencv-python-headless writes it with (both checked in tests)
CODECS = {".mp4": "mp4v", ".avi": "MJPG"}
TARGET_BGR = (0, 255, 0)
TARGET_RGB = TARGET_BGR[::-1]


def check_video_path(path) -> Path:
    """`path` if a video can be written there (.mp4 or .avi); OutputPathError otherwise."""
    return check_output_file(path, "video file", suffixes=tuple(CODECS))


def target_pixels(env, detections: dict | None = None) -> dict:
    """{camera: (u, v) or None}: where the target is in each full-resolution image."""
    head = env.unwrapped.head
    access = simulation_access(head)
    if access is None or not access.target_visible:
        return dict(detections or {cam: None for cam in CAMERAS})
    return {cam: access.head.project(cam, access.target_position) for cam in CAMERAS}


def capture_aside(head) -> dict:
    """Both images, leaving the simulated head's noise stream where it was (its sensor noise draws
    from the generator its servos use), so a recorded episode is the very one `dijit evaluate`
    scores with the same seed."""
    bits = getattr(getattr(head, "rng", None), "bit_generator", None)
    saved = None if bits is None else bits.state
    try:
        return head.capture()
    finally:
        if saved is not None:
            bits.state = saved


def ring_radius(width: int) -> int:
    return max(5, width // 40)


def annotated_frame(images: dict, targets: dict, caption: str) -> np.ndarray:
    """One RGB video frame: both eyes, the target rings, the gaze crosshairs and the caption."""
    marked = {}
    for cam in CAMERAS:
        img = np.ascontiguousarray(images[cam]).copy()
        pixel = targets.get(cam)
        h, w = img.shape[:2]
        near = pixel is not None and np.all(np.isfinite(pixel)) and -w <= pixel[0] <= 2 * w and -h <= pixel[1] <= 2 * h
        if near:  # (far outside the image there is nothing to draw, and OpenCV takes no huge coordinates)
            centre = (int(round(float(pixel[0]))), int(round(float(pixel[1]))))
            cv2.circle(img, centre, ring_radius(img.shape[1]), TARGET_RGB, 2, lineType=cv2.LINE_AA)
        marked[cam] = img
    frame = side_by_side(marked)
    scale = max(0.35, frame.shape[0] / 900)
    cv2.putText(frame, caption, (6, frame.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 0), 1, cv2.LINE_AA)
    return frame


class VideoFile:
    """A video written beside `path` and renamed onto it when closed whole (`finish`)."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float = TICK_HZ):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = path.with_name(f".{path.stem}.partial{path.suffix}")
        self.writer = cv2.VideoWriter(
            str(self.partial), cv2.VideoWriter_fourcc(*CODECS[path.suffix.lower()]), fps, size
        )
        if not self.writer.isOpened():
            self.partial.unlink(missing_ok=True)
            raise RuntimeError(f"OpenCV cannot write {path.suffix} video here (codec {CODECS[path.suffix.lower()]})")
        self.size = size
        self.frames = 0

    def write(self, frame_rgb: np.ndarray, repeat: int = 1) -> None:
        bgr = cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2BGR)
        for _ in range(repeat):
            self.writer.write(bgr)
        self.frames += repeat

    def finish(self) -> Path:
        self.writer.release()
        os.replace(self.partial, self.path)
        return self.path

    def abandon(self) -> None:
        self.writer.release()
        self.partial.unlink(missing_ok=True)


def frame_size(image_size: tuple[int, int]) -> tuple[int, int]:
    """The video's (width, height) for cameras of `image_size`: both side by side, 4 px apart."""
    return 2 * int(image_size[0]) + 4, int(image_size[1])


def record_episodes(
    env, policy, video: VideoFile, *, episodes: int = 1, seed: int = 0, hold_s: float = 0.0, progress: bool = True
) -> dict:
    """Run `episodes` seeded episodes (the seeds `dijit evaluate` gives them) into `video`, each
    episode's last frame held `hold_s` longer, and finish it (abandon it on failure).
    Returns {path, frames, size, episodes}."""
    from tqdm.auto import tqdm

    from dijit_gym.evaluation.episodes import episode_seed

    head = env.unwrapped.head
    if frame_size(head.image_size) != video.size:
        video.abandon()
        raise ValueError(f"the video is {video.size}, the env's frames {frame_size(head.image_size)}")
    out = video.path
    limit = env.spec.max_episode_steps if env.spec is not None else None
    bar = tqdm(total=episodes * (limit or 1), desc=f"recording {out.name}", unit="step", disable=not progress)
    try:
        for index in range(episodes):
            obs, _ = env.reset(seed=episode_seed(seed, index))
            tick0 = head.state.tick
            caption = f"episode {index}  t 0.00 s"
            video.write(annotated_frame(capture_aside(head), target_pixels(env), caption))
            state, start, steps = None, np.ones(1, dtype=bool), 0
            while True:
                action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
                start = np.zeros(1, dtype=bool)
                before = head.state.tick
                obs, _, terminated, truncated, info = env.step(action)
                steps += 1
                bar.update(1)
                errors = "  ".join(
                    f"{cam} {info[f'{cam}_error_deg']:.2f} deg" for cam in CAMERAS if f"{cam}_error_deg" in info
                )
                caption = f"episode {index}  t {(head.state.tick - tick0) / TICK_HZ:.2f} s  {errors}"
                frame = annotated_frame(capture_aside(head), target_pixels(env), caption)
                video.write(frame, repeat=max(1, head.state.tick - before))
                if terminated or truncated:
                    video.write(frame, repeat=round(hold_s * TICK_HZ))
                    break
            if limit:
                bar.update(limit - steps)
    except BaseException:
        video.abandon()
        raise
    finally:
        bar.close()
    video.finish()
    return {"path": str(out), "frames": video.frames, "size": list(video.size), "episodes": episodes}
