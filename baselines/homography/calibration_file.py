"""The calibration a user keeps: what was collected for one build, and its file on disk.

A calibration belongs to one physical unit (the paper recalibrates after every reassembly), so the
file records the build id and the image size it was taken at, carries a format version and a
checksum, and is written atomically (a temporary file in the same folder, then a rename). Loading
it for another build, another image size, or from a damaged file is a clear error.

A calibration of the simulated head also records the twin version it was taken on
(`dijit_gym.sim.TWIN_VERSION`): another twin version moves the same build differently, so such a
file is refused on it. A real head has no twin version: its calibrations carry null, and the
twin version is not checked on a real head (a simulated calibration reaching one, as through
`dijit emulator`, which serves a simulated build's id, is tied to its unit by the build id alone).

Per view the file keeps the board-to-image homography fitted to the detected ChArUco corners (from
which any view-to-view homography H_k = G_s G_k^-1 follows), the number of corners, the fit's RMS
residual and the IMU Euler angles the paper records; not the images themselves. Format version 2
also keeps the raw observations (`dijit_gym.calibration_sweep.SweepObservations`: per view the
motor values, per camera the detected corner ids and pixels and the IMU reading; the board pose
where known), from which `dijit identify` fits the build. Version 1 files still load, without them.
Version 3 is version 2 whose views may carry their own approach (`dijit calibrate
--landing-approach`: every view captured a second time after a longer approach).
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import re
from pathlib import Path

import numpy as np

from dijit_gym.atomic import atomic_write_text
from dijit_gym.calibration_sweep import SweepObservations
from dijit_gym.checked_json import checksum, read_checked_json

FORMAT_NAME = "dijit-gym/homography-calibration"
FORMAT_VERSION = 2  # what is written for a sweep with one approach
# 1: without the raw observations; 3: views with their own approach (a sweep with a second one), so
# that a reader that knows only version 2 refuses them rather than take every view for the first
READABLE_VERSIONS = (1, 2, 3)
TWO_APPROACH_VERSION = 3


class CalibrationFileError(ValueError):
    """A calibration file that cannot be used: missing, damaged, or of an unknown format version."""


class CalibrationMismatchError(CalibrationFileError):
    """A calibration that belongs to another build or image size than the head it is used on."""


@dataclasses.dataclass(frozen=True)
class CameraCalibration:
    """One camera's calibration views on the (pan, tilt) motor grid; NaN homography = skipped view."""

    camera: str
    pan_nodes: np.ndarray  # (n,) int motor values
    tilt_nodes: np.ndarray  # (m,) int motor values
    board_to_image: np.ndarray  # (n, m, 3, 3): board plane (metres) -> image pixels
    n_corners: np.ndarray  # (n, m) int
    rms_px: np.ndarray  # (n, m) residual of the homography fit
    imu_euler_deg: np.ndarray  # (n, m, 3) recorded, unused by the method (as in the paper)

    def __post_init__(self):
        n, m = len(self.pan_nodes), len(self.tilt_nodes)
        shapes = {
            "board_to_image": (n, m, 3, 3),
            "n_corners": (n, m),
            "rms_px": (n, m),
            "imu_euler_deg": (n, m, 3),
        }
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"{self.camera}: {name} must have shape {shape}, got {np.shape(getattr(self, name))}")

    @property
    def valid(self) -> np.ndarray:
        """(n, m) bool: views whose homography could be fitted."""
        return np.all(np.isfinite(self.board_to_image), axis=(-2, -1))


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Both cameras' calibrations of one build, at one image size."""

    build_id: str
    image_size: tuple[int, int]  # (width, height) of the images the homographies live in
    cameras: dict[str, CameraCalibration]
    step_deg: float
    fixed_motors: np.ndarray  # (9,) the motor values held during calibration (the others at home)
    skipped: tuple[dict, ...] = ()  # views left out, with why
    created_utc: str = ""
    software: str = ""
    duration_s: float = float("nan")
    board: dict = dataclasses.field(default_factory=dict)
    twin_version: int | None = None  # the twin's behaviour version it was taken on; None: a real head
    observations: SweepObservations | None = None  # the raw observations; None in a version 1 file

    def __post_init__(self):
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))
        tv = self.twin_version
        if tv is not None and (not isinstance(tv, int) or isinstance(tv, bool) or tv < 0):
            raise ValueError(f"twin_version must be a non-negative integer or None, got {tv!r}")

    def check_matches(
        self,
        build_id: str,
        image_size: tuple[int, int] | None = None,
        twin_version: int | None = None,
        *,
        source: str = "calibration",
    ) -> None:
        """Raise CalibrationMismatchError unless this calibration belongs to that build (and size,
        and twin version: the head's, None for a real head, which is not checked)."""
        if build_id != self.build_id:
            raise CalibrationMismatchError(
                f"{source} is of build {self.build_id!r}, not of this head's build {build_id!r}; "
                "recalibrate this head (`dijit calibrate`)"
            )
        if twin_version is not None and self.twin_version is not None and twin_version != self.twin_version:
            raise CalibrationMismatchError(
                f"{source} was taken on twin version {self.twin_version}, this head is twin version "
                f"{twin_version}; recalibrate this head (`dijit calibrate`)"
            )
        if image_size is not None and tuple(image_size) != self.image_size:
            raise CalibrationMismatchError(
                f"calibration was taken at {self.image_size[0]}x{self.image_size[1]} pixels, this head "
                f"captures {image_size[0]}x{image_size[1]}; recalibrate at this image size"
            )


def utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def software_version() -> str:
    try:
        from importlib.metadata import version

        return f"dijit-gym {version('dijit-gym')}"
    except Exception:  # not installed as a distribution (a source checkout)
        return "dijit-gym (source)"


def cache_dir() -> Path:
    """Where calibrations are kept by default: $DIJIT_GYM_CACHE, else the user's cache folder."""
    root = os.environ.get("DIJIT_GYM_CACHE")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "dijit-gym"


def default_calibration_path(
    build_id: str, image_size: tuple[int, int], twin_version: int | None = None, board=None
) -> Path:
    """Where the user cache keeps a build's calibration at one image size, on one twin version (a
    real head, `twin_version=None`, has none), with one board, so that a new twin version or a new
    default board calibrates afresh (`board`: a `markers.BoardSpec`, default the default board)."""
    if board is None:
        from dijit_gym.markers import BOARD as board  # OpenCV, only when a path is asked for
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", build_id).strip("_") or "build"
    twin = "" if twin_version is None else f"_twin{int(twin_version)}"
    return cache_dir() / "calibrations" / f"{safe}_{int(image_size[0])}x{int(image_size[1])}{twin}_{board.tag}.json"


# ---- (de)serialisation -------------------------------------------------------------------------


def _nan_to_none(a: np.ndarray) -> list:
    return np.where(np.isfinite(a), a, None).tolist() if a.dtype.kind == "f" else a.tolist()


def _array(x, dtype) -> np.ndarray:
    arr = np.array(x, dtype=object)
    if dtype is float:
        arr = np.where(arr == None, np.nan, arr)  # noqa: E711 (elementwise comparison with None)
    return arr.astype(dtype)


def _camera_to_dict(c: CameraCalibration) -> dict:
    return {
        "camera": c.camera,
        "pan_nodes": np.asarray(c.pan_nodes).astype(int).tolist(),
        "tilt_nodes": np.asarray(c.tilt_nodes).astype(int).tolist(),
        "board_to_image": _nan_to_none(np.asarray(c.board_to_image, dtype=np.float64)),
        "n_corners": np.asarray(c.n_corners).astype(int).tolist(),
        "rms_px": _nan_to_none(np.asarray(c.rms_px, dtype=np.float64)),
        "imu_euler_deg": _nan_to_none(np.asarray(c.imu_euler_deg, dtype=np.float64)),
    }


def _camera_from_dict(d: dict) -> CameraCalibration:
    return CameraCalibration(
        camera=str(d["camera"]),
        pan_nodes=_array(d["pan_nodes"], int),
        tilt_nodes=_array(d["tilt_nodes"], int),
        board_to_image=_array(d["board_to_image"], float),
        n_corners=_array(d["n_corners"], int),
        rms_px=_array(d["rms_px"], float),
        imu_euler_deg=_array(d["imu_euler_deg"], float),
    )


def calibration_to_dict(cal: Calibration) -> dict:
    return {
        "build_id": cal.build_id,
        "image_size": list(cal.image_size),
        "step_deg": float(cal.step_deg),
        "fixed_motors": np.asarray(cal.fixed_motors).astype(int).tolist(),
        "skipped": list(cal.skipped),
        "created_utc": cal.created_utc,
        "software": cal.software,
        "duration_s": None if not np.isfinite(cal.duration_s) else float(cal.duration_s),
        "board": dict(cal.board),
        "twin_version": cal.twin_version,
        "cameras": {name: _camera_to_dict(c) for name, c in cal.cameras.items()},
        "observations": None if cal.observations is None else cal.observations.to_dict(),
    }


def calibration_from_dict(d: dict) -> Calibration:
    return Calibration(
        build_id=str(d["build_id"]),
        image_size=tuple(d["image_size"]),
        cameras={name: _camera_from_dict(c) for name, c in d["cameras"].items()},
        step_deg=float(d["step_deg"]),
        fixed_motors=np.asarray(d["fixed_motors"], dtype=np.int64),
        skipped=tuple(d.get("skipped", ())),
        created_utc=str(d.get("created_utc", "")),
        software=str(d.get("software", "")),
        duration_s=float("nan") if d.get("duration_s") is None else float(d["duration_s"]),
        board=dict(d.get("board", {})),
        # Files written before twin versions were recorded have no field: all were made by twin
        # version 0 (or on a real head, whose version is never checked).
        twin_version=d.get("twin_version", 0),
        observations=None if d.get("observations") is None else SweepObservations.from_dict(d["observations"]),
    )


def format_version_of(cal: Calibration) -> int:
    """The format version `cal` is written in: 3 when a view carries its own approach, else 2."""
    views = cal.observations.views if cal.observations is not None else ()
    return TWO_APPROACH_VERSION if any(v.approach_deg is not None for v in views) else FORMAT_VERSION


def save_calibration(cal: Calibration, path: str | os.PathLike) -> Path:
    """Write atomically: a reader sees the old file or the new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = calibration_to_dict(cal)
    doc = {
        "format": FORMAT_NAME,
        "format_version": format_version_of(cal),
        "sha256": checksum(payload),
        "calibration": payload,
    }
    return atomic_write_text(path, json.dumps(doc, allow_nan=False))


def load_calibration(
    path: str | os.PathLike,
    *,
    build_id: str | None = None,
    image_size: tuple[int, int] | None = None,
    twin_version: int | None = None,
) -> Calibration:
    """Read a calibration file; with `build_id` (and `image_size`, `twin_version`: the head's, None
    for a real head) also check it belongs to that head."""
    _, payload = read_checked_json(
        path,
        what="homography calibration file",
        format_name=FORMAT_NAME,
        versions=READABLE_VERSIONS,
        payload_key="calibration",
        error=CalibrationFileError,
        missing="run `dijit calibrate` first",
        fix="recalibrate (`dijit calibrate`)",
    )
    try:
        cal = calibration_from_dict(payload)
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationFileError(f"calibration file {path} is damaged ({exc})") from exc
    if build_id is not None:
        cal.check_matches(build_id, image_size, twin_version, source=f"calibration file {path}")
    return cal
