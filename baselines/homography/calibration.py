"""Calibration data collection (paper, "Calibration Data Collection"), through the Head interface only.

With the ChArUco board in front of the head, the pan and tilt motors of both eyes are stepped over
a grid (5 deg steps by default); at each state the images, motor values and IMU angles are
recorded, ChArUco corners are detected with OpenCV's `CharucoDetector`, and a board-to-image
homography is fitted per view. Views with too few corners are skipped and reported. Both eyes
move together, so one capture serves both cameras.

Every view is approached from the same side (from `approach_deg` below in pan and tilt), so that
servo deadband and gear backlash leave each view on the same side of its play. The paper does
not say how its views were approached. A plain serpentine sweep puts alternate rows on opposite
sides of the play, and the c_k then disagree with each other by up to its width. (Figures
measured on an earlier version of the twin were dropped; to compare on this one, score a
calibration made with `CalibrationConfig(approach_deg=0)`, a serpentine sweep, beside the default.)

The same code drives the simulated and the real head: it only moves motors, waits for them to
settle, and captures. Where the head offers simulation access (`dijit_gym.head.SimulationAccess`: the simulated
head, an emulator) it shows the board first; on a head without it (the real head) it waits, at home,
until the person has fixed the board in view of the cameras, and fails after `board_wait_s`.
Detection runs in a worker thread while the head moves to the next view.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import logging
import math
import threading
import time

import cv2
import numpy as np

from baselines.homography import defaults
from baselines.homography.calibration_file import Calibration, CameraCalibration, software_version, utc_now
from dijit_gym.calibration_sweep import BoardPose, CameraView, SweepObservations, SweepView
from dijit_gym.head import CAMERAS, MOTOR_HI, MOTOR_HOME, MOTOR_LO, PAN_TILT, Head, check_camera, simulation_access
from dijit_gym.markers import BOARD, BoardSpec, charuco_board

log = logging.getLogger(__name__)
# How often a head without simulation access looks for the board while waiting for it (head time).
BOARD_CHECK_S = 0.25


class CalibrationError(RuntimeError):
    """Calibration could not produce a usable result (board not in view, too few views)."""


@dataclasses.dataclass(frozen=True)
class CalibrationConfig:
    """The motor grid to sweep and what makes a view usable."""

    step_deg: int = defaults.STEP_DEG
    pan_range: tuple[int, int] = defaults.PAN_RANGE
    tilt_range: tuple[int, int] = defaults.TILT_RANGE
    cameras: tuple[str, ...] = CAMERAS
    min_corners: int = 6  # 4 determine a homography; 2 more against one bad corner (an estimate)
    max_rms_px: float = 3.0  # a fit worse than this is a misdetection, not a view
    # Approach every view from this many degrees below in pan and tilt (0: straight from the last
    # view), so backlash and deadband leave every view on the same side of its play.
    approach_deg: int = 3
    # Capture every view a second time, approached from this many degrees below (0: not): the two
    # landings show how far each servo lands short for a longer move at each stop, which
    # `dijit identify` turns into the unit's own landing tables (the homography uses the first).
    landing_approach_deg: int = 0

    def __post_init__(self):
        if not (isinstance(self.step_deg, int | np.integer) and self.step_deg >= 1):
            raise ValueError(f"step_deg must be a positive integer (motor values are integers), got {self.step_deg!r}")
        for cam in self.cameras:
            check_camera(cam)
        for name, (lo, hi) in (("pan_range", self.pan_range), ("tilt_range", self.tilt_range)):
            if not (int(lo) == lo and int(hi) == hi and lo < hi):
                raise ValueError(f"{name} must be two increasing integers, got {(lo, hi)!r}")
            axis = 0 if name == "pan_range" else 1
            for cam in self.cameras:
                idx = PAN_TILT[cam][axis]
                if lo < MOTOR_LO[idx] or hi > MOTOR_HI[idx]:
                    raise ValueError(
                        f"{name} {(lo, hi)} exceeds the {cam} motor's limits [{MOTOR_LO[idx]}, {MOTOR_HI[idx]}]"
                    )
        if not (isinstance(self.approach_deg, int | np.integer) and 0 <= self.approach_deg <= 10):
            raise ValueError(f"approach_deg must be an integer in [0, 10], got {self.approach_deg!r}")
        second = self.landing_approach_deg
        if not (isinstance(second, int | np.integer) and (second == 0 or self.approach_deg < second <= 10)):
            raise ValueError(
                f"landing_approach_deg must be 0 (off) or an integer above approach_deg ({self.approach_deg}) "
                f"and at most 10, got {second!r}"
            )
        if second and not self.approach_deg:
            raise ValueError("landing_approach_deg needs approach_deg of at least 1 (both approaches from below)")
        if self.min_corners < 4:
            raise ValueError(f"min_corners must be at least 4 (a homography needs 4), got {self.min_corners}")

    def nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """Pan and tilt grid values: every step from the low end, and the high end itself."""
        return _axis_nodes(*self.pan_range, self.step_deg), _axis_nodes(*self.tilt_range, self.step_deg)


def _axis_nodes(lo: int, hi: int, step: int) -> np.ndarray:
    nodes = list(range(int(lo), int(hi) + 1, int(step)))
    if nodes[-1] != hi:
        nodes.append(int(hi))
    return np.asarray(nodes, dtype=np.int64)


def _approach_offset(config: CalibrationConfig, deg: int | None = None) -> np.ndarray:
    offset = np.zeros_like(MOTOR_HOME)
    for cam in config.cameras:
        offset[list(PAN_TILT[cam])] = config.approach_deg if deg is None else deg
    return offset


def sweep_order(n_pan: int, n_tilt: int) -> list[tuple[int, int]]:
    """Grid indices row by row, alternating direction, so each move is one step."""
    order = []
    for j in range(n_tilt):
        cols = range(n_pan) if j % 2 == 0 else range(n_pan - 1, -1, -1)
        order.extend((i, j) for i in cols)
    return order


# ---- detection and fitting ---------------------------------------------------------------------

_local = threading.local()


def _detector(spec: BoardSpec) -> cv2.aruco.CharucoDetector:
    """One detector per thread (OpenCV detectors are not documented as thread-safe)."""
    cache = getattr(_local, "detectors", None)
    if cache is None:
        cache = _local.detectors = {}
    if spec not in cache:
        cache[spec] = cv2.aruco.CharucoDetector(charuco_board(spec))
    return cache[spec]


def detect_corners(image: np.ndarray, spec: BoardSpec = BOARD) -> tuple[np.ndarray, np.ndarray]:
    """ChArUco corner ids (N,) and pixels (N, 2) in an RGB or grey image; empty when none is seen."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    result = _detector(spec).detectBoard(grey)
    corners, ids = (result[0], result[1]) if result is not None else (None, None)
    if corners is None or ids is None or len(ids) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2))
    return ids.reshape(-1).astype(np.int64), corners.reshape(-1, 2).astype(np.float64)


def fit_board_homography(
    ids: np.ndarray, pixels: np.ndarray, spec: BoardSpec = BOARD, *, min_corners: int = 6
) -> tuple[np.ndarray | None, float, str]:
    """Board plane (metres) -> image homography from detected corners: (G, rms_px, why_not).

    G is None when the corners are too few or all on one row or column of the board.
    """
    if ids.size < min_corners:
        return None, float("nan"), f"{ids.size} corners (need {min_corners})"
    per_row = spec.squares_x - 1
    rows, cols = ids // per_row, ids % per_row
    if np.unique(rows).size < 2 or np.unique(cols).size < 2:
        return None, float("nan"), f"{ids.size} corners, all on one line of the board"
    obj = np.asarray(charuco_board(spec).getChessboardCorners(), dtype=np.float64).reshape(-1, 3)[ids, :2]
    g, _ = cv2.findHomography(obj, pixels, 0)
    if g is None or not np.all(np.isfinite(g)) or abs(g[2, 2]) < 1e-12:
        return None, float("nan"), "homography fit failed"
    g = g / g[2, 2]
    proj = np.c_[obj, np.ones(len(obj))] @ g.T
    rms = float(np.sqrt(np.mean(np.sum((proj[:, :2] / proj[:, 2:] - pixels) ** 2, axis=1))))
    return g, rms, ""


def _process_view(
    images: dict, cameras, spec: BoardSpec, min_corners: int, max_rms: float, save_as: str | None = None
) -> dict:
    out = {}
    for cam in cameras:
        if save_as is not None:
            cv2.imwrite(save_as.format(camera=cam), cv2.cvtColor(images[cam], cv2.COLOR_RGB2BGR))
        ids, px = detect_corners(images[cam], spec)
        g, rms, why = fit_board_homography(ids, px, spec, min_corners=min_corners)
        if g is not None and rms > max_rms:
            g, why = None, f"fit residual {rms:.2f} px > {max_rms} px"
        out[cam] = (g, rms, int(ids.size), why, ids, px)
    return out


# ---- the sweep ---------------------------------------------------------------------------------


def _image_name(image_dir, pan: int, tilt: int, approach: int | None = None) -> str | None:
    if image_dir is None:
        return None
    from pathlib import Path

    Path(image_dir).mkdir(parents=True, exist_ok=True)
    second = "" if approach is None else f"_a{int(approach)}"  # the second landing's capture
    return str(Path(image_dir) / f"{{camera}}_p{int(pan):+03d}_t{int(tilt):+03d}{second}.png")


def _wait_for_board(head: Head, config: CalibrationConfig, board: BoardSpec, wait_s: float) -> None:
    """A head without simulation access: wait at home until every camera swept sees the board."""
    every = max(1, round(BOARD_CHECK_S * head.tick_hz))
    checks = max(1, math.ceil(wait_s * head.tick_hz / every))
    missing = config.cameras
    for k in range(checks):
        images = head.capture()
        seen = {cam: detect_corners(images[cam], board)[0].size for cam in config.cameras}
        missing = tuple(cam for cam in config.cameras if seen[cam] < config.min_corners)
        if not missing:
            return
        if k == 0:
            log.warning(
                "waiting up to %g s for the ChArUco board in view of the %s camera(s): fix it about "
                "0.7 m straight in front of the head",
                wait_s,
                " and ".join(missing),
            )
        for _ in range(every):
            head.tick()
    raise CalibrationError(
        f"no ChArUco board seen by the {' and '.join(missing)} camera(s) within {wait_s:g} s at home: "
        "fix the board about 0.7 m straight in front of the head (this head offers no simulation "
        "access to show it), or wait longer (board_wait_s)"
    )


def calibrate(
    head: Head,
    config: CalibrationConfig | None = None,
    *,
    progress: bool = True,
    show_board: bool = True,
    board: BoardSpec = BOARD,
    image_dir=None,
    board_wait_s: float = 60.0,
) -> Calibration:
    """Sweep the grid, detect and fit; returns a `Calibration` of this head's build.

    show_board: show the board through the head's simulation access where it offers one, else
    wait up to `board_wait_s` (head time) for the board to be detected at home; False: do neither
    (the board is already where it should be).

    image_dir: also keep every view's images there as PNG (`{camera}_p{pan}_t{tilt}.png`); the
    calibration file itself keeps what the method needs (one homography per view) and the raw
    observations a build can be identified from (`dijit identify`), not images.
    Raises CalibrationError when a camera ends with fewer than four usable views (board not in view).
    """
    from tqdm.auto import tqdm

    from dijit_gym.sim import twin_version_of

    config = config or CalibrationConfig()
    number = isinstance(board_wait_s, int | float) and not isinstance(board_wait_s, bool)
    if not (number and math.isfinite(board_wait_s) and board_wait_s > 0):
        raise ValueError(f"board_wait_s must be a finite number of seconds > 0, got {board_wait_s!r}")
    pan_nodes, tilt_nodes = config.nodes()
    n, m = pan_nodes.size, tilt_nodes.size
    scene = simulation_access(head) if show_board else None
    t0 = time.perf_counter()
    g = {cam: np.full((n, m, 3, 3), np.nan) for cam in config.cameras}
    n_corners = {cam: np.zeros((n, m), dtype=np.int64) for cam in config.cameras}
    rms = {cam: np.full((n, m), np.nan) for cam in config.cameras}
    imu = {cam: np.full((n, m, 3), np.nan) for cam in config.cameras}
    why = {}
    views = []  # per view in the order taken: (motor values, per camera IMU reading, approach or None)
    approaches = [None] + ([config.landing_approach_deg] if config.landing_approach_deg else [])
    command = MOTOR_HOME.copy()
    if scene is not None:
        scene.show_board(True)
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="charuco")
    try:
        head.home()
        if show_board and scene is None:
            _wait_for_board(head, config, board, board_wait_s)
        pending = []
        total = n * m * len(approaches)
        bar = tqdm(total=total, desc=f"calibrating {head.build_id}", unit="view", disable=not progress)
        with bar:
            for i, j in sweep_order(n, m):
                for cam in config.cameras:
                    ip, it = PAN_TILT[cam]
                    command[ip], command[it] = pan_nodes[i], tilt_nodes[j]
                for approach in approaches:
                    if config.approach_deg:
                        head.move(np.clip(command - _approach_offset(config, approach), MOTOR_LO, MOTOR_HI))
                    state = head.move(command)
                    if approach is None:
                        for e, cam in enumerate(CAMERAS):
                            if cam in config.cameras:
                                imu[cam][i, j] = state.imu_euler_deg[e]
                    views.append((command.copy(), state.imu_euler_deg.copy(), approach))
                    images = head.capture()
                    fut = pool.submit(
                        _process_view,
                        images,
                        config.cameras,
                        board,
                        config.min_corners,
                        config.max_rms_px,
                        _image_name(image_dir, pan_nodes[i], tilt_nodes[j], approach),
                    )
                    fut.add_done_callback(lambda _f: bar.update(1))
                    pending.append(((i, j, approach), fut))
            detected = []
            for (i, j, approach), fut in pending:
                detected.append(fut.result())
                if approach is not None:
                    continue  # the second landing: raw observations only
                for cam, (gk, r, nc, reason, _, _) in detected[-1].items():
                    n_corners[cam][i, j], rms[cam][i, j] = nc, r
                    if gk is not None:
                        g[cam][i, j] = gk
                    else:
                        why[(cam, i, j)] = reason
        head.home()
        board_pose = _board_pose(scene)
    finally:
        pool.shutdown(wait=True)
        if scene is not None:
            scene.show_board(False)
    skipped = tuple(
        {
            "camera": cam,
            "pan": int(pan_nodes[i]),
            "tilt": int(tilt_nodes[j]),
            "corners": int(n_corners[cam][i, j]),
            "reason": reason,
        }
        for (cam, i, j), reason in sorted(why.items())
    )
    for cam in config.cameras:
        usable = int(np.isfinite(g[cam]).all(axis=(-2, -1)).sum())
        if usable < 4:
            hint = " (none at all)" if n_corners[cam].max() == 0 else ""
            raise CalibrationError(
                f"the ChArUco board was found in only {usable} of {n * m} views of the {cam} camera{hint}; "
                "is the board in front of the head? (a head with simulation access shows it "
                "unless show_board=False; "
                "on the real head fix the board about 0.7 m in front, or calibrate a smaller range)"
            )
    observations = SweepObservations(
        views=tuple(
            SweepView(
                motors,
                {cam: CameraView(found[cam][4], found[cam][5], imu_deg[CAMERAS.index(cam)]) for cam in config.cameras},
                approach_deg=approach,
            )
            for (motors, imu_deg, approach), found in zip(views, detected)
        ),
        approach_deg=config.approach_deg,
        board_pose=board_pose,
    )
    cams = {
        cam: CameraCalibration(cam, pan_nodes, tilt_nodes, g[cam], n_corners[cam], rms[cam], imu[cam])
        for cam in config.cameras
    }
    return Calibration(
        build_id=head.build_id,
        image_size=tuple(head.image_size),
        cameras=cams,
        step_deg=float(config.step_deg),
        fixed_motors=MOTOR_HOME.copy(),
        skipped=skipped,
        created_utc=utc_now(),
        software=software_version(),
        duration_s=time.perf_counter() - t0,
        twin_version=twin_version_of(head),
        board={
            "squares_x": board.squares_x,
            "squares_y": board.squares_y,
            "square_m": board.square_m,
            "marker_m": board.marker_m,
            "dictionary": int(board.dictionary),
        },
        observations=observations,
    )


def _board_pose(scene) -> BoardPose | None:
    """The board's pose where the head's simulation access tells it (ground truth), else None."""
    pose = getattr(scene, "board_pose", None) if scene is not None else None
    return None if pose is None else BoardPose(*pose)
