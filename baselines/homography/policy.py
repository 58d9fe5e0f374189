"""The homography saccade controller as a stable-baselines3-style policy on `Dijit/Fixation-v3`."""

from __future__ import annotations

import os
import warnings

import numpy as np

from baselines.homography.calibration_file import (
    Calibration,
    CalibrationFileError,
    default_calibration_path,
    load_calibration,
    save_calibration,
)
from baselines.homography.mapping import SaccadeMapping, TargetOutOfRangeError
from baselines.saccade_policy import SaccadePolicy
from dijit_gym.camera_model import CameraIntrinsics
from dijit_gym.envs.actions import MotorActionMapping
from dijit_gym.sim import twin_version_of

OUT_OF_RANGE = ("warn", "raise", "ignore")


class HomographySaccadePolicy(SaccadePolicy):
    """The paper's controller: nearest c_k with bilinear interpolation, corrective above 1 deg.

    out_of_range: what to do with a target the calibration does not cover: "warn" (once per
    eye, then go to the nearest calibrated state), "raise" (TargetOutOfRangeError), "ignore".
    The last plan per eye is kept in `last_plans` (its `message` says what was clamped), and
    `out_of_range_plans` counts, per eye, the plans whose target the calibration did not cover.
    """

    def __init__(
        self,
        calibration: Calibration,
        action_mapping: MotorActionMapping,
        *,
        corrective_threshold_deg: float = 1.0,
        out_of_range: str = "warn",
    ):
        if out_of_range not in OUT_OF_RANGE:
            raise ValueError(f"out_of_range must be one of {OUT_OF_RANGE}, got {out_of_range!r}")
        # The error that decides a corrective saccade uses the nominal intrinsics, principal point at
        # the image centre, as the paper does.
        intrinsics = CameraIntrinsics.from_sensor(*calibration.image_size)
        super().__init__(action_mapping, intrinsics, corrective_threshold_deg=corrective_threshold_deg)
        self.calibration = calibration
        self.mapping = SaccadeMapping(calibration)
        self.out_of_range = out_of_range
        self.last_plans: dict = {}
        self.out_of_range_plans = {camera: 0 for camera in self.mapping.cameras}
        self._warned: set[str] = set()

    @classmethod
    def from_env(
        cls,
        env,
        *,
        calibration: Calibration | None = None,
        path: str | os.PathLike | None = None,
        calibrate_if_missing: bool = True,
        progress: bool = False,
        config=None,
        **kwargs,
    ) -> HomographySaccadePolicy:
        """For a `Dijit/Fixation-v3` env: its head's stored calibration (calibrating it if none)."""
        base = env.unwrapped
        calibration = calibration or load_or_calibrate(
            base.head, path=path, calibrate_if_missing=calibrate_if_missing, progress=progress, config=config
        )
        calibration.check_matches(base.head.build_id, tuple(base.head.image_size), twin_version_of(base.head))
        return cls(calibration, base.action_mapping, **kwargs)

    def eye_command(self, camera: str, target_px: np.ndarray, motors: np.ndarray) -> tuple[int, int]:
        plan = self.mapping.plan_eye(camera, target_px, motors)
        self.last_plans[camera] = plan
        self.out_of_range_plans[camera] += not plan.in_range
        if plan.message:
            if self.out_of_range == "raise" and not plan.in_range:
                raise TargetOutOfRangeError(plan.message)
            if self.out_of_range == "warn" and camera not in self._warned:
                self._warned.add(camera)
                warnings.warn(plan.message, RuntimeWarning, stacklevel=3)
        return plan.pan, plan.tilt

    def report_extras(self) -> dict:
        """What an evaluation report records about this policy's run: plans beyond the calibration."""
        return {"out_of_range_plans": dict(self.out_of_range_plans)}


def load_or_calibrate(
    head, *, path=None, calibrate_if_missing: bool = True, progress: bool = True, config=None
) -> Calibration:
    """The stored calibration of this head's build (default: the user cache), else calibrate and store."""
    from pathlib import Path

    path = (
        Path(path)
        if path is not None
        else default_calibration_path(head.build_id, head.image_size, twin_version_of(head))
    )
    if path.is_file() or not calibrate_if_missing:
        return load_calibration(
            path, build_id=head.build_id, image_size=tuple(head.image_size), twin_version=twin_version_of(head)
        )
    from baselines.homography.calibration import calibrate
    from dijit_gym.atomic import check_output_file

    if os.path.lexists(path):
        raise CalibrationFileError(f"calibration path {path} is not a file (a folder?); give a calibration file")
    check_output_file(path, "calibration file")  # before calibrating, not after

    cal = calibrate(head, config, progress=progress)
    save_calibration(cal, path)
    return cal
