"""The paper's saccade mapping: target pixel in the start view -> integer pan and tilt values.

For a start view I_s and each calibration view I_k, H_k = G_s G_k^-1 maps I_k to I_s (G is a
view's board-to-image homography, so the two views need not share corners), and
c_k = H_k(centre of I_k) is where view k looks, seen from s. The saccade goes to the motor state
whose c_k is nearest the target pixel (paper, "Fixation Point to Motor State Correspondence").
States that were not collected are handled by bilinear interpolation over the four nearest
collected views: of the candidate (c_k interpolated in I_s), of the start (c_k interpolated over
the start's four neighbours), or both (paper, "Interpolation of Unseen Motor States").

One extension: the paper assumes the board is seen in every view; where the board left the image
at the edge of the grid, the missing c_k (as candidate, and as start view) are extrapolated
linearly from the two collected nodes next to them, one node deep (`extrapolate=False` turns
this off; such cells then count as outside the calibrated range).

Speed: everything that does not depend on the target is computed once. For every collected start
view the c_k of every integer candidate state is precomputed (bilinear in the candidate), so one
saccade is a weighted sum of at most four such grids (bilinear in the start) and an argmin.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from baselines.homography.calibration_file import Calibration, CameraCalibration
from baselines.homography.interpolation import corner_weights, extrapolate_missing, in_grid, interpolate_grid
from dijit_gym.head import CAMERAS, PAN_TILT

_FAR_PX = 1e9  # stands in for an unknown c_k, so an argmin never picks it


class TargetOutOfRangeError(ValueError):
    """A target that no calibrated motor state brings to the image centre."""


@dataclasses.dataclass(frozen=True)
class EyePlan:
    """One eye's saccade: the chosen motor values and how well they fit the target."""

    camera: str
    pan: int
    tilt: int
    predicted_px: np.ndarray  # c_k of the chosen state, in the start view
    distance_px: float  # |c_k - target|
    in_range: bool  # False: the target lies outside what the calibration covers
    start_in_grid: bool  # False: the start state was outside the grid and was clamped into it
    message: str = ""


class CameraMapping:
    """One camera's precomputed c_k grids, and the nearest-c_k search."""

    def __init__(
        self,
        cal: CameraCalibration,
        image_size: tuple[int, int],
        *,
        range_tol_steps: float = 1.0,
        extrapolate: bool = True,
    ):
        self.camera = cal.camera
        self.pan_nodes = np.asarray(cal.pan_nodes, dtype=np.float64)
        self.tilt_nodes = np.asarray(cal.tilt_nodes, dtype=np.float64)
        self.valid = np.asarray(cal.valid, dtype=bool)
        if self.valid.sum() < 4:
            raise ValueError(
                f"{cal.camera} camera: only {int(self.valid.sum())} calibration views are usable; need at least 4"
            )
        w, h = image_size
        self.centre = np.array([(w - 1) / 2, (h - 1) / 2])
        # Integer candidate states: every motor value the grid spans (the servos' 1 deg resolution).
        self.cand_pan = np.arange(int(np.ceil(self.pan_nodes[0])), int(np.floor(self.pan_nodes[-1])) + 1)
        self.cand_tilt = np.arange(int(np.ceil(self.tilt_nodes[0])), int(np.floor(self.tilt_nodes[-1])) + 1)
        grids, self.usable = self._candidate_grids(np.asarray(cal.board_to_image, dtype=np.float64), extrapolate)
        n, m = self.valid.shape
        self._spacing_px = _median_spacing(grids[self.valid])
        self.range_tol_px = range_tol_steps * self._spacing_px
        # (n*m, Np*Nt, 2), unknown entries far away; rows of uncollected start views are never used.
        flat = grids.reshape(n * m, -1, 2)
        self._grids = np.where(np.isfinite(flat), flat, _FAR_PX)
        self._pan_list, self._tilt_list = self.pan_nodes.tolist(), self.tilt_nodes.tolist()
        self._usable_list = self.usable.tolist()
        self._cand_pan_flat = np.repeat(self.cand_pan, self.cand_tilt.size)
        self._cand_tilt_flat = np.tile(self.cand_tilt, self.cand_pan.size)

    def _candidate_grids(self, g: np.ndarray, extrapolate: bool) -> tuple[np.ndarray, np.ndarray]:
        """(n, m, Np, Nt, 2): c of each integer candidate state in each start view, and which
        start views are usable (collected, or extrapolated next to collected ones)."""
        g = np.where(self.valid[..., None, None], g, np.nan)
        g_inv = np.full_like(g, np.nan)
        g_inv[self.valid] = np.linalg.inv(g[self.valid])
        centre_board = g_inv @ np.array([*self.centre, 1.0])  # (n, m, 3): each view's centre on the board
        c = np.einsum("ijxy,kly->ijklx", g, centre_board)  # (start i, j, candidate k, l, 3)
        c = c[..., :2] / c[..., 2:]
        start_known = self.valid.copy()
        if extrapolate and not self.valid.all():
            for i, j in zip(*np.nonzero(self.valid), strict=True):
                c[i, j], _ = extrapolate_missing(c[i, j], self.valid, self.pan_nodes, self.tilt_nodes)
            c, start_known = extrapolate_missing(c, self.valid, self.pan_nodes, self.tilt_nodes)
        # Bilinear in the candidate: resample the candidate axes at every integer motor state.
        by_candidate = c.transpose(2, 3, 0, 1, 4)  # (k, l, i, j, 2)
        fine = interpolate_grid(by_candidate, self.pan_nodes, self.tilt_nodes, self.cand_pan, self.cand_tilt)
        return fine.transpose(2, 3, 0, 1, 4), start_known  # (i, j, Np, Nt, 2)

    @property
    def spacing_px(self) -> float:
        """Typical image distance between the c of neighbouring integer states (one motor step)."""
        return self._spacing_px

    def centres(self, start_pan: float, start_tilt: float) -> np.ndarray:
        """c of every integer candidate in the start view (Np*Nt, 2); unknown ones are far away.

        Bilinear over the start's (up to four) nearest collected views; uncollected neighbours are
        left out and the weights renormalised.
        """
        n_tilt = len(self._tilt_list)
        corners = [
            (i * n_tilt + j, w)
            for i, j, w in corner_weights(self._pan_list, self._tilt_list, start_pan, start_tilt)
            if self._usable_list[i][j]
        ]
        if not corners:
            corners = [(self._nearest_valid_node(start_pan, start_tilt), 1.0)]
        if len(corners) == 1:
            return self._grids[corners[0][0]]
        total = sum(w for _, w in corners)
        out = self._grids[corners[0][0]] * (corners[0][1] / total)
        for idx, w in corners[1:]:
            out = out + self._grids[idx] * (w / total)
        return out

    def _nearest_valid_node(self, pan: float, tilt: float) -> int:
        pp, tt = np.meshgrid(self.pan_nodes, self.tilt_nodes, indexing="ij")
        d = np.where(self.usable, (pp - pan) ** 2 + (tt - tilt) ** 2, np.inf)
        return int(np.argmin(d))

    def plan(self, target_px, start_pan: float, start_tilt: float) -> EyePlan:
        """The integer state whose c_k is nearest the target pixel (given in the start view)."""
        target = np.asarray(target_px, dtype=np.float64).reshape(2)
        if not np.all(np.isfinite(target)):
            raise ValueError(f"{self.camera} camera: target pixel must be finite, got {target.tolist()}")
        start_ok = in_grid(self.pan_nodes, self.tilt_nodes, start_pan, start_tilt)
        c = self.centres(start_pan, start_tilt)
        d2 = (c[:, 0] - target[0]) ** 2 + (c[:, 1] - target[1]) ** 2
        best = int(np.argmin(d2))
        dist = float(np.sqrt(d2[best]))
        in_range = dist <= self.range_tol_px
        msg = []
        if not start_ok:
            msg.append(
                f"start state (pan {start_pan:g}, tilt {start_tilt:g}) is outside the calibrated grid "
                f"(pan {self.pan_nodes[0]:g}..{self.pan_nodes[-1]:g}, tilt {self.tilt_nodes[0]:g}.."
                f"{self.tilt_nodes[-1]:g}); used the nearest calibrated states"
            )
        if not in_range:
            msg.append(
                f"target pixel ({target[0]:.1f}, {target[1]:.1f}) is outside the calibrated range of the "
                f"{self.camera} camera: the nearest calibrated state brings it to within {dist:.1f} px of "
                f"the centre (one motor step is about {self._spacing_px:.1f} px); calibrate a wider range"
            )
        return EyePlan(
            self.camera,
            int(self._cand_pan_flat[best]),
            int(self._cand_tilt_flat[best]),
            c[best].copy(),
            dist,
            bool(in_range),
            bool(start_ok),
            "; ".join(msg),
        )

    def locate(self, target_px, start_pan: float, start_tilt: float) -> tuple[np.ndarray, np.ndarray]:
        """The (pan, tilt), not rounded, whose c is the target pixel, and the map's local Jacobian
        there (d c / d (pan, tilt), px per motor deg: central differences of the neighbouring
        integer states' c): the nearest integer state, refined by one linear step."""
        target = np.asarray(target_px, dtype=np.float64).reshape(2)
        c = self.centres(start_pan, start_tilt)
        best = int(np.argmin((c[:, 0] - target[0]) ** 2 + (c[:, 1] - target[1]) ** 2))
        n_pan, n_tilt = self.cand_pan.size, self.cand_tilt.size
        i, j = divmod(best, n_tilt)
        jacobian = np.empty((2, 2))
        for axis, (k, n, step) in enumerate(((i, n_pan, n_tilt), (j, n_tilt, 1))):
            lo, hi = max(k - 1, 0), min(k + 1, n - 1)
            jacobian[:, axis] = (c[best + (hi - k) * step] - c[best + (lo - k) * step]) / max(hi - lo, 1)
        state = np.array([self.cand_pan[i], self.cand_tilt[j]], dtype=np.float64)
        if (
            np.all(np.abs(c[best]) < _FAR_PX / 2)
            and np.all(np.isfinite(jacobian))
            and abs(np.linalg.det(jacobian)) > 1e-9
        ):
            state = state + np.clip(np.linalg.solve(jacobian, target - c[best]), -1.0, 1.0)
        return state, jacobian


def _median_spacing(grids: np.ndarray) -> float:
    """Median distance between the c of neighbouring candidates, over both axes, the larger one."""
    dp = np.linalg.norm(np.diff(grids, axis=1), axis=-1)
    dt = np.linalg.norm(np.diff(grids, axis=2), axis=-1)
    med = [float(np.nanmedian(d)) for d in (dp, dt) if np.isfinite(d).any()]
    if not med:
        raise ValueError("calibration grid too small to measure the motor step in pixels")
    return max(med)


class SaccadeMapping:
    """Both eyes, independently; a binocular command out."""

    def __init__(self, calibration: Calibration, *, range_tol_steps: float = 1.0):
        self.calibration = calibration
        self.cameras = {
            cam: CameraMapping(calibration.cameras[cam], calibration.image_size, range_tol_steps=range_tol_steps)
            for cam in CAMERAS
            if cam in calibration.cameras
        }

    def plan_eye(self, camera: str, target_px, motors) -> EyePlan:
        if camera not in self.cameras:
            raise ValueError(f"the calibration has no {camera} camera (it has {sorted(self.cameras)})")
        ip, it = PAN_TILT[camera]
        return self.cameras[camera].plan(target_px, float(motors[ip]), float(motors[it]))

    def command(self, targets: dict, motors, *, strict: bool = False) -> tuple[np.ndarray, dict[str, EyePlan]]:
        """New 9-motor command: each eye with a target (pixel, or None to hold) saccades to it.

        strict: raise TargetOutOfRangeError instead of going to the nearest calibrated state.
        """
        out = np.asarray(motors).astype(np.int64).copy()
        plans = {}
        for cam, target in targets.items():
            if target is None:
                continue
            plan = self.plan_eye(cam, target, motors)
            if strict and not plan.in_range:
                raise TargetOutOfRangeError(plan.message)
            ip, it = PAN_TILT[cam]
            out[ip], out[it] = plan.pan, plan.tilt
            plans[cam] = plan
        return out, plans
