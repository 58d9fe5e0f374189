"""Calibration and saccade-computation speed, each beside its floor, as JSON.

- Calibration: `calibrate()` on a realistic simulated build (both cameras, 5 deg steps, the
  default grid), wall time, beside a floor measured in the same run: capturing and detecting
  the same views (`head.capture()` + ChArUco detection of both images) with calibrate()'s own
  threading (captures in this thread, detection in one worker thread), with no motion between
  views. Targets (issue 3): at most 5 s wall, at most 1.5x the floor; the paper needed under 3
  minutes per camera on the real head.
- Saccade: one binocular saccade computed by the homography mapping, from a start between
  calibration nodes (bilinear over four start views); target at most 1 ms (paper: 12 ms on a
  Ryzen 7 7700X). `predict()` around it, observation in, action out, is timed too. (This is
  the timing the fast test suite no longer asserts: wall-clock checks live here.)

Run: `MUJOCO_GL=egl .venv/bin/python benchmarks/bench_calibration.py [--build-seed N]`.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from machine_info import machine_info  # noqa: E402  (benchmarks/machine_info.py)

TARGET_WALL_S = 5.0
TARGET_RATIO = 1.5
TARGET_SACCADE_MS = 1.0


def _floor(head, config) -> dict:
    """Capture + detect the same views with calibrate()'s threading; moving there is not timed.

    As in calibrate(), each view is captured in this thread and its detection runs in one worker
    thread while the next view is captured. The joint state of each view is recorded on an
    untimed sweep (the same moves as calibrate()'s), then the timed pass restores each recorded
    state (kinematics only) and captures, so the floor has no motion to hide detection behind.
    """
    import concurrent.futures

    import mujoco

    from baselines.homography.calibration import _approach_offset, detect_corners, sweep_order
    from dijit_gym.head import MOTOR_HI, MOTOR_HOME, MOTOR_LO, PAN_TILT

    pan_nodes, tilt_nodes = config.nodes()
    head.simulation().show_board(True)
    command = MOTOR_HOME.copy()
    poses = []
    for i, j in sweep_order(pan_nodes.size, tilt_nodes.size):
        for cam in config.cameras:
            ip, it = PAN_TILT[cam]
            command[ip], command[it] = pan_nodes[i], tilt_nodes[j]
        head.move(np.clip(command - _approach_offset(config), MOTOR_LO, MOTOR_HI))
        head.move(command)
        poses.append(head.data.qpos.copy())

    def detect(images) -> float:
        t = time.perf_counter()
        for cam in config.cameras:
            detect_corners(images[cam])
        return time.perf_counter() - t

    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="charuco")
    capture_s, futures = 0.0, []
    try:
        start = time.perf_counter()
        for qpos in poses:  # ends on the last view's state, where the untimed sweep left the head
            head.data.qpos[:] = qpos
            mujoco.mj_kinematics(head.model, head.data)
            t = time.perf_counter()
            images = head.capture()
            capture_s += time.perf_counter() - t
            futures.append(pool.submit(detect, images))
        detect_s = sum(f.result() for f in futures)
        floor_s = time.perf_counter() - start
    finally:
        pool.shutdown(wait=True)
        head.simulation().show_board(False)
    return {"floor_s": floor_s, "floor_capture_s": capture_s, "floor_detect_s": detect_s}


def _saccade_timing(calibration, n: int = 2000) -> dict:
    from baselines.homography.mapping import SaccadeMapping
    from baselines.homography.policy import HomographySaccadePolicy
    from dijit_gym.envs.actions import MotorActionMapping
    from dijit_gym.head import MOTOR_HOME, MOTOR_INDEX

    t0 = time.perf_counter()
    mapping = SaccadeMapping(calibration)
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    w, h = calibration.image_size
    starts, targets = [], []
    for _ in range(n):
        m = MOTOR_HOME.copy()
        m[[0, 1, 3, 4]] = rng.integers(-12, 13, 4)  # mostly between nodes
        starts.append(m)
        targets.append({"left": rng.uniform([0, 0], [w, h]), "right": rng.uniform([0, 0], [w, h])})
    for k in range(50):
        mapping.command(targets[k], starts[k])
    times = []
    for k in range(n):
        t = time.perf_counter()
        mapping.command(targets[k], starts[k])
        times.append(time.perf_counter() - t)
    motors = tuple(MOTOR_INDEX[x] for x in ("left_pan", "left_tilt", "right_pan", "right_tilt"))
    policy = HomographySaccadePolicy(calibration, MotorActionMapping(motors, "relative", 30.0), out_of_range="ignore")
    ptimes = []
    for k in range(n // 4):
        obs = {
            "target_px": np.stack([targets[k]["left"], targets[k]["right"]]).astype(np.float32),
            "target_visible": np.ones(2, np.float32),
            "motors": starts[k].astype(np.float32),
            "imu": np.zeros((2, 3), np.float32),
        }
        t = time.perf_counter()
        policy.predict(obs, episode_start=np.array([True]))
        ptimes.append(time.perf_counter() - t)
    ms = np.array(times) * 1e3
    return {
        "saccade_ms_median": float(np.median(ms)),
        "saccade_ms_p99": float(np.percentile(ms, 99)),
        "predict_ms_median": float(np.median(ptimes) * 1e3),
        "mapping_precompute_s": build_s,
    }


def run(build_seed: int = 0, image_size=(640, 432), repeats: int = 3) -> dict:
    from baselines.homography.calibration import CalibrationConfig, calibrate
    from dijit_gym.sim.sim_head import SimHead

    config = CalibrationConfig()
    head = SimHead(build_seed, image_size=image_size)
    head.capture()  # renderer creation is a one-off, not part of either figure
    walls, captures, floors, cal = [], [], [], None
    capture = head.capture

    def timed_capture():  # how long calibrate()'s own captures take, beside the detection thread
        t = time.perf_counter()
        images = capture()
        captures[-1] += time.perf_counter() - t
        return images

    for _ in range(repeats):  # interleaved, so load on the shared machine hits both alike
        captures.append(0.0)
        head.capture = timed_capture
        t0 = time.perf_counter()
        cal = calibrate(head, config, progress=False)
        walls.append(time.perf_counter() - t0)
        head.capture = capture
        floors.append(_floor(head, config))
    head.close()
    wall = float(np.median(walls))
    views = int(sum(c.valid.size for c in cal.cameras.values()) // len(cal.cameras))
    out = {
        "benchmark": "calibration",
        "build_id": cal.build_id,
        "image_size": list(image_size),
        "grid": {"pan": list(config.pan_range), "tilt": list(config.tilt_range), "step_deg": config.step_deg},
        "views_per_camera": views,
        "skipped_views": len(cal.skipped),
        "calibration_s": wall,
        "calibration_s_all": walls,
        "calibration_capture_s": float(np.median(captures)),
        **{k: float(np.median([f[k] for f in floors])) for k in floors[0]},
        # Paired per repeat (each calibration beside the floor run right after it), then the median.
        "ratio_to_floor": float(np.median([w / f["floor_s"] for w, f in zip(walls, floors, strict=True)])),
        **_saccade_timing(cal),
        "targets": {
            "calibration_s": TARGET_WALL_S,
            "ratio_to_floor": TARGET_RATIO,
            "saccade_ms": TARGET_SACCADE_MS,
        },
        "machine": machine_info(),
    }
    out["pass"] = {
        "calibration_s": out["calibration_s"] <= TARGET_WALL_S,
        "ratio_to_floor": out["ratio_to_floor"] <= TARGET_RATIO,
        "saccade_ms": out["saccade_ms_median"] <= TARGET_SACCADE_MS,
    }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build-seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(json.dumps(run(args.build_seed, repeats=args.repeats), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
