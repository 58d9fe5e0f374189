"""Identify one unit's build from its calibration sweep: nonlinear least squares on the corner reprojection.

The forward model is the twin's own: the servo outputs each view left the servos at (the design
servos replayed through the sweep's moves on the simulated head, so play and deadband land each view
as the twin would), the build's linkages and joint stops, MuJoCo's kinematics for the camera poses
(`dijit_gym.sim.eye_geometry`), and the build's intrinsics and lens (`CameraIntrinsics.project`).
The board's pose relative to the head is fitted with the build (nuisance parameters), and so is
where each servo lands at each of the sweep's stops beside where the design servos land: one
offset per camera, swept motor and motor value, with a zero-mean prior as wide as drawn units'
servos differ from the design's there (a potentiometer's track error, the overshoot's share along
the travel: per unit, per stop, so the design servos cannot follow them, and fitted geometry would
absorb them as a bias). From a one-sided sweep the build keeps the design servos: an offset is known
at the sweep's stops for the sweep's approach moves only. A sweep that reaches every stop twice,
after a short and a long approach (`CalibrationConfig.landing_approach_deg`), has offsets for both
move sizes (one landing group per approach), and two move sizes tell the servo's overshoot share at
each stop from its track error there (`landing_tables`): the build then carries them as the unit's
own landing tables (`BuildParams.landing_tables`).

Steps (`scipy.optimize.least_squares`, trust-region reflective; forward-difference Jacobian
that follows the model's structure; each parameter in units of its manufacturing spread): the
board alone on the design build (the start, and its RMS); every parameter, plain least squares
(fastest from afar); then a parameter whose standard error exceeds its spread is not observed by
this sweep: it goes back to its design value, one at a time, worst first, until every one left is
observed; a last fit of those with a robust loss (soft L1, scale three robust sigmas). The landing
prior weighs each offset by the corners' noise (2 px of a 640-wide image in the first fit, the
residuals' robust sigma after it).

Standard errors come from the Jacobian at the solution, cluster-robust (the corners of one view
share that view's servo landing error, the views of one motor value its potentiometer track
error, so they are not independent: `_Covariance`), plus what the
parameters kept at design could be (their spread, carried through the fit), and, for the pan and
tilt horn offsets, how far a drawn unit's servos land from the design servos (RMS over draws of
`BuildParams.from_seed`), which a one-sided sweep cannot tell from a horn offset.
"""

from __future__ import annotations

import dataclasses
import time
from typing import NamedTuple

import cv2
import numpy as np

from dijit_gym.calibration_sweep import BoardPose, SweepObservations, SweepView
from dijit_gym.head import CAMERAS, MOTOR_HI, MOTOR_LO, PAN_TILT
from dijit_gym.identify.parameters import PARAMETERS, SERVO_FIELDS, camera_of, design_build, from_vector, to_vector
from dijit_gym.markers import BOARD, BoardSpec, board_corners_local
from dijit_gym.sim.build import LANDING_FACTOR_RANGE, LANDING_TRACK_MAX_DEG, BuildParams
from dijit_gym.sim.eye_geometry import CameraPoses, eye_intrinsics

MIN_VIEWS = 12  # per camera, with at least MIN_VIEW_CORNERS corners: a fifteenth of a default sweep (187)
MIN_VIEW_CORNERS = 6  # as the homography calibration's min_corners
BOARD_SCALE = (0.02,) * 3 + (0.01,) * 3  # rad, m: the board pose's fit units
# The landing prior's weight in the first fit (pixels of a 640-wide image a spread): stiff, so that
# the landing offsets do not trade against the linkages' phases along a nearly flat valley (at 2 px,
# build 3's default sweep at 320x216 with the 20 x 14 board started the last fit from a right pan
# phase 29 deg off, its landing offsets 3 deg RMS, and ended there); the last fit weighs it by the
# corners' own noise.
PRIOR_PX = 10.0
OBSERVED_MAX_SE = 1.0  # in units of a parameter's spread: above it the sweep does not pin it down
LANDING_SAMPLES = 8  # builds drawn to estimate the spread of the servos' landing offsets
LANDING_VIEWS = 16  # sweep views (evenly spread) they are replayed on
LANDING_MIN_SD_DEG = 0.02  # a landing offset's prior spread at least (deg)


class IdentificationError(ValueError):
    """Observations a build cannot be identified from (too few views, no raw observations)."""


@dataclasses.dataclass(frozen=True)
class ParameterEstimate:
    name: str
    unit: str
    design: float
    value: float
    se: float  # standard error; for a parameter not observed, its manufacturing spread
    observed: bool


@dataclasses.dataclass(frozen=True)
class Identification:
    build: BuildParams
    parameters: tuple[ParameterEstimate, ...]
    rms_px: dict  # camera -> reprojection RMS of the identified build (pixels)
    design_rms_px: dict  # camera -> the same for the design build (board pose fitted alone)
    board_pose: BoardPose  # fitted, world (head base) frame
    n_views: dict  # camera -> views used
    n_corners: dict  # camera -> corners used
    landing_rms_deg: dict  # camera -> {"pan", "tilt"}: RMS of the fitted landing offsets over the sweep's stops
    duration_s: float


def check_observations(observations: SweepObservations | None) -> dict[str, int]:
    """Views usable per camera; IdentificationError when a camera has too few (before any work)."""
    if observations is None:
        raise IdentificationError(
            "the calibration has no raw observations (a format version 1 file): recalibrate with this "
            "version of dijit-gym (`dijit calibrate`), which keeps them"
        )
    views = {cam: 0 for cam in CAMERAS}
    for view in observations.views:
        for cam, c in view.cameras.items():
            views[cam] += int(c.corner_ids.size >= MIN_VIEW_CORNERS)
    few = [f"{cam} {n}" for cam, n in views.items() if n < MIN_VIEWS]
    if few:
        raise IdentificationError(
            f"too few views to identify a build: {', '.join(few)} views with at least {MIN_VIEW_CORNERS} "
            f"corners (need {MIN_VIEWS} per camera); calibrate a larger sweep with the board in view"
        )
    return views


def sweep_servo_outputs(observations: SweepObservations, servos: BuildParams) -> np.ndarray:
    """(views, 9) servo outputs (deg) where the sweep's moves leave servos of `servos`' kind: the
    sweep replayed on the simulated head, approach moves included, without potentiometer noise."""
    from dijit_gym.sim import SimHead

    quiet = dataclasses.replace(
        servos, repeatability_deg=(0.0,) * len(servos.repeatability_deg), track_sd_deg=(0.0,) * len(servos.track_sd_deg)
    )
    swept = [i for cam in observations.cameras for i in PAN_TILT[cam]]
    out = np.empty((len(observations.views), len(MOTOR_LO)))
    with SimHead(quiet, image_size=(16, 16), imu_noise=False, sensor_noise=False) as head:
        for k, view in enumerate(observations.views):
            if observations.approach_of(view):
                head.move(approach_position(view, observations.approach_of(view), swept))
            head.move(view.motors)
            out[k] = head.ground_truth(cameras=False)["servo_output_deg"]
    return out


def approach_position(view: SweepView, approach_deg: int, swept: list[int]) -> np.ndarray:
    """Where the sweep moved the motors before `view`: `approach_deg` below in the swept motors."""
    at = view.motors.copy()
    at[swept] -= approach_deg
    return np.clip(at, MOTOR_LO, MOTOR_HI)


class LandingGroup(NamedTuple):
    """The landing offsets of one camera's swept motor for the views of one approach."""

    cam: str
    motor: int
    approach: int
    index: np.ndarray  # per view, the index of its motor value in `values`, or -1 (another group's)
    values: np.ndarray  # the motor values (stops) this group has an offset at


class _Problem:
    """The observations as flat arrays; residuals and their Jacobian for a parameter vector.

    z: the build's parameters (PARAMETERS order), the board pose's six, then the landing offsets
    (one per camera, swept motor and motor value the sweep stops at: where that unit's servo lands
    at that stop beside where the design servos do, in units of its prior spread), each as an
    offset from the start (`start(base, pose0, landing_sd)`). The landing offsets are nuisance
    parameters with a zero-mean prior (one residual each, `prior_px` times the offset): they take
    up the servo's own landing at each stop (its potentiometer's track error, its overshoot along
    the travel), which would otherwise bias the geometry.
    """

    JOINT_STEP_DEG = 1e-4
    STEP = 1e-4  # in units of a parameter's scale

    def __init__(self, observations: SweepObservations, image_size, board: BoardSpec, servo_out_deg: np.ndarray):
        self.size = tuple(image_size)
        self.servo_out = servo_out_deg
        self.poses = CameraPoses()
        self.corners = board_corners_local(board)
        self.view, self.ids, self.px, self.rows = {}, {}, {}, {}
        at = 0
        for cam in CAMERAS:
            used = [
                (k, v.cameras[cam])
                for k, v in enumerate(observations.views)
                if cam in v.cameras and v.cameras[cam].corner_ids.size >= MIN_VIEW_CORNERS
            ]
            self.view[cam] = np.concatenate([np.full(c.corner_ids.size, k) for k, c in used]).astype(np.int64)
            self.ids[cam] = np.concatenate([c.corner_ids for _, c in used])
            self.px[cam] = np.concatenate([c.corner_px for _, c in used])
            self.rows[cam] = slice(at, at + 2 * self.ids[cam].size)  # u and v of each of its corners
            at += 2 * self.ids[cam].size
        # Residuals that share an error: the corners of one (camera, view) share that view's servo
        # landing error; the views of one pan (tilt) motor value share its potentiometer track error.
        views = len(observations.views)
        motors = np.array([v.motors for v in observations.views])
        self.clusters = {
            name: np.repeat(np.concatenate([key(e, cam) + e * (views + 1000) for e, cam in enumerate(CAMERAS)]), 2)
            for name, key in (
                ("view", lambda e, cam: self.view[cam]),
                ("pan", lambda e, cam: motors[self.view[cam], PAN_TILT[cam][0]] + 500),
                ("tilt", lambda e, cam: motors[self.view[cam], PAN_TILT[cam][1]] + 500),
            )
        }
        # Landing groups: per camera, approach and swept motor, one offset per motor value.
        approach = np.array([observations.approach_of(v) for v in observations.views])
        self.first_approach = observations.approach_deg
        self.landing = []
        for cam in CAMERAS:
            seen = np.unique(self.view[cam])
            for a in np.unique(approach[seen]):
                group = seen[approach[seen] == a]
                for m in PAN_TILT[cam]:
                    values, inverse = np.unique(motors[group, m], return_inverse=True)
                    index = np.full(views, -1, dtype=np.int64)
                    index[group] = inverse
                    self.landing.append(LandingGroup(cam, int(m), int(a), index, values))
        self.n_landing = sum(len(g.values) for g in self.landing)
        n_proj = self.clusters["view"].size
        for name, labels in self.clusters.items():  # each prior residual is its own cluster
            self.clusters[name] = np.concatenate([labels, labels.max() + 1 + np.arange(self.n_landing)])
        self.prior_rows = slice(n_proj, n_proj + self.n_landing)
        self.n_build = len(PARAMETERS)
        self.landing0 = self.n_build + len(BOARD_SCALE)  # z's first landing offset
        self.n_z = self.landing0 + self.n_landing
        self.scale = np.array([p.scale for p in PARAMETERS])
        self.kind = [p.kind for p in PARAMETERS]
        self.prior_px = 1.0

    def start(self, base: BuildParams, pose0, landing_sd=None) -> None:
        """Fit from `base` with the board at `pose0`; `landing_sd` (deg, one per landing group) is
        the landing offsets' prior spread (None: no landing offsets, they stay 0)."""
        self.base, self.x0, self.pose0 = base, to_vector(base), pose0
        self.landing_sd = np.zeros(len(self.landing)) if landing_sd is None else np.asarray(landing_sd, dtype=float)

    def landing_prior(self, per_stop_deg: dict) -> np.ndarray:
        """Per landing group, its offsets' prior spread (deg) from the per-motor spread of its
        approach (approach -> (9,))."""
        return np.array([max(per_stop_deg[g.approach][g.motor], LANDING_MIN_SD_DEG) for g in self.landing])

    def mask(self, build: bool = False, board: bool = False, landing: bool = False) -> np.ndarray:
        """A boolean mask over z: the build's parameters, the board's, the landing offsets'."""
        n, b = self.n_build, len(BOARD_SCALE)
        return np.r_[np.full(n, build), np.full(b, board), np.full(self.n_landing, landing)]

    def build(self, z: np.ndarray, name: str | None = None) -> BuildParams:
        return from_vector(self.base, self.x0 + np.asarray(z)[: self.n_build] * self.scale, name=name)

    def board(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rot0, origin0 = self.pose0
        dz = np.asarray(z)[self.n_build : self.landing0] * BOARD_SCALE
        return cv2.Rodrigues(dz[:3].reshape(3, 1))[0] @ rot0, origin0 + dz[3:]

    def landing_deg(self, z: np.ndarray) -> list[np.ndarray]:
        """Per landing group, the offset (deg) at each of its motor values."""
        zl, out, at = np.asarray(z)[self.landing0 :], [], 0
        for g, sd in zip(self.landing, self.landing_sd):
            out.append(zl[at : at + len(g.values)] * sd)
            at += len(g.values)
        return out

    def landing_rms_deg(self, z: np.ndarray) -> dict:
        """camera -> {"pan", "tilt"}: the RMS (deg) of that servo's landing offsets over its stops
        (after the sweep's own approach; a second, longer one lands further from the design's)."""
        out = {cam: {} for cam in CAMERAS}
        for g, offsets in zip(self.landing, self.landing_deg(z)):
            if g.approach == self.first_approach:
                axis = ("pan", "tilt")[PAN_TILT[g.cam].index(g.motor)]
                out[g.cam][axis] = round(float(np.sqrt(np.mean(offsets**2))), 4)
        return out

    def servo(self, z: np.ndarray) -> np.ndarray:
        """(V, 9) servo outputs: the design servos' replay plus the landing offsets."""
        out = self.servo_out.copy()
        for g, offsets in zip(self.landing, self.landing_deg(z)):
            seen = g.index >= 0
            out[seen, g.motor] += offsets[g.index[seen]]
        return out

    def _project(self, build: BuildParams, poses: dict, board_pose) -> np.ndarray:
        rot_b, origin = board_pose
        out = []
        for cam in CAMERAS:
            rot, centre = poses[cam]
            v = self.view[cam]
            world = self.corners[self.ids[cam]] @ rot_b.T + origin
            in_cam = np.einsum("ni,nij->nj", world - centre[v], rot[v])
            out.append((eye_intrinsics(build, cam, self.size).project(in_cam) - self.px[cam]).ravel())
        return np.concatenate(out)

    def residuals(self, z: np.ndarray) -> np.ndarray:
        build = self.build(z)
        projected = self._project(build, self.poses.poses(build, self.servo(z)), self.board(z))
        return np.concatenate([projected, self.prior_px * np.asarray(z)[self.landing0 :]])

    def rms(self, z: np.ndarray) -> dict[str, float]:
        r = self.residuals(z)
        return {cam: float(np.sqrt(2 * np.mean(r[self.rows[cam]] ** 2))) for cam in CAMERAS}

    def jacobian(self, z: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """d residuals / d z[columns], by forward differences that use the model's structure: a
        lens or board parameter moves no camera; the two eyes' parameters move different residuals
        (so each pair is perturbed at once); a linkage parameter moves the cameras only through the
        joint angles (chain rule through d residual / d joint angle), and so does a landing offset,
        which moves one motor at the views of one motor value."""
        n, h = self.n_build, self.STEP
        landing0 = self.landing0
        per_eye = n // len(CAMERAS)
        build, board = self.build(z), self.board(z)
        servo = self.servo(z)
        joints = self.poses.joints_deg(build, servo)
        poses = self.poses.poses_at_joints(build, joints)
        r0 = self._project(build, poses, board)
        jac = np.zeros((r0.size + self.n_landing, len(columns)))
        col_of = {int(c): k for k, c in enumerate(columns)}

        def bumped(indices):
            dz = np.array(z, dtype=np.float64)
            dz[indices] += h
            return dz

        d_joint = []  # d residual / d (pan, tilt, roll joint) of the residual's own eye
        if any(c >= landing0 or (c < n and self.kind[c] == "linkage") for c in map(int, columns)):
            for j in range(3):
                q = joints.copy()
                q[:, [j, 3 + j]] += self.JOINT_STEP_DEG
                moved = self._project(build, self.poses.poses_at_joints(build, q), board)
                d_joint.append((moved - r0) / self.JOINT_STEP_DEG)
        done = set()
        self._landing_columns(jac, col_of, build, servo, joints, d_joint)
        for c in (int(c) for c in columns):
            if c in done or c >= landing0:
                continue
            if c >= n:  # the board
                jac[: r0.size, col_of[c]] = (self._project(build, poses, self.board(bumped([c]))) - r0) / h
                done.add(c)
                continue
            pair = [e * per_eye + c % per_eye for e in range(len(CAMERAS))]
            pair = [i for i in pair if i in col_of]
            moved = self.build(bumped(pair))
            if self.kind[c] == "optics":
                diff = (self._project(moved, poses, board) - r0) / h
            elif self.kind[c] == "geometry":
                diff = (self._project(moved, self.poses.poses_at_joints(moved, joints), board) - r0) / h
            else:
                dq = (self.poses.joints_deg(moved, servo) - joints) / h  # (V, 9)
                diff = np.zeros_like(r0)
                for e, cam in enumerate(CAMERAS):
                    rows, views = self.rows[cam], np.repeat(self.view[cam], 2)
                    for j in range(3):
                        diff[rows] += d_joint[j][rows] * dq[views, 3 * e + j]
            for i in pair:
                rows = self.rows[camera_of(i)]
                jac[rows, col_of[i]] = diff[rows]
                done.add(i)
        return jac

    def _landing_columns(self, jac, col_of, build, servo, joints, d_joint) -> None:
        """Fill the landing offsets' columns of `jac`: d residual / d servo output of the group's
        motor (one perturbation for all its views), split by motor value; and its prior row."""
        at = self.landing0
        for (cam, m, _, index, values), sd in zip(self.landing, self.landing_sd):
            cols = [at + k for k in range(len(values)) if at + k in col_of]
            if cols:
                moved = servo.copy()
                moved[:, m] += self.JOINT_STEP_DEG
                dq = (self.poses.joints_deg(build, moved) - joints) / self.JOINT_STEP_DEG
                e = CAMERAS.index(cam)
                rows, views = self.rows[cam], np.repeat(self.view[cam], 2)
                diff = sum(d_joint[j][rows] * dq[views, 3 * e + j] for j in range(3)) * sd
                value_of_row = index[views]
                for c in cols:
                    column = col_of[c]
                    jac[rows, column] = np.where(value_of_row == c - at, diff, 0.0)
                    jac[self.prior_rows.start + c - self.landing0, column] = self.prior_px
            at += len(values)

    def initial_board_pose(self, build: BuildParams) -> tuple[np.ndarray, np.ndarray]:
        """The board from the view with the most corners (OpenCV's solvePnP), on `build`'s poses."""
        cam = max(CAMERAS, key=lambda c: np.bincount(self.view[c]).max())
        best = int(np.argmax(np.bincount(self.view[cam])))
        sel = self.view[cam] == best
        k = eye_intrinsics(build, cam, self.size)
        ok, rvec, tvec = cv2.solvePnP(self.corners[self.ids[cam][sel]], self.px[cam][sel], k.matrix, k.dist_coeffs)
        if not ok:
            raise IdentificationError("cannot place the board from the sweep's views (solvePnP failed)")
        rot, centre = self.poses.poses(build, self.servo_out[best : best + 1])[cam]
        return rot[0] @ cv2.Rodrigues(rvec)[0], centre[0] + rot[0] @ tvec.ravel()

    def fit(
        self,
        z: np.ndarray,
        free: np.ndarray,
        f_scale: float | None,
        max_nfev: int | None = None,
        progress=None,
        ftol: float = 1e-8,
    ) -> np.ndarray:
        """Least squares over z[free], the rest held: soft-L1 loss of scale f_scale pixels (None:
        plain least squares, which converges fastest from far away). `progress(evaluations, rms_px)`
        is called after every evaluation."""
        evaluations = [0]
        from scipy.optimize import least_squares

        columns = np.flatnonzero(free)

        def full(zf):
            out = np.array(z, dtype=np.float64)
            out[columns] = zf
            return out

        def residuals(zf):
            try:
                r = self.residuals(full(zf))
            except ValueError:  # a step to parameters no build has (a four-bar that cannot close)
                r = np.full(self.clusters["view"].size, 1e3)
            evaluations[0] += 1
            if progress is not None:
                progress(evaluations[0], float(np.sqrt(2 * np.mean(r**2))))
            return r

        fit = least_squares(
            residuals,
            z[columns],
            jac=lambda zf: self.jacobian(full(zf), columns),
            tr_solver="lsmr",  # the exact solver's SVD of the tall Jacobian costs more than the fit
            loss="linear" if f_scale is None else "soft_l1",
            f_scale=1.0 if f_scale is None else f_scale,
            max_nfev=max_nfev,
            ftol=ftol,
        )
        return full(fit.x)


class _Covariance:
    """Covariances of subsets of the parameters at one solution (Jacobian `jac`, residuals `res`).

    Per parameter the largest of: the plain estimate from the residual variance; the cluster-robust
    (sandwich) one with a cluster per (camera, view); the two-way one over pan and tilt motor values
    (Cameron, Gelbach and Miller: pan + tilt - their intersection, the view), for errors that repeat
    wherever a motor value does (a potentiometer track's)."""

    def __init__(self, jac: np.ndarray, res: np.ndarray, clusters: dict):
        self.info = jac.T @ jac
        self.res_var = float(res @ res)
        self.n_res = res.size
        self.scores = {}
        for name, labels in clusters.items():
            groups = np.unique(labels, return_inverse=True)[1]
            scores = np.zeros((groups.max() + 1, jac.shape[1]))
            np.add.at(scores, groups, jac * res[:, None])
            self.scores[name] = scores

    def of(self, free: np.ndarray, consider: bool = True) -> np.ndarray:
        """Covariance of the parameters `free`; with `consider`, the others contribute their spread
        (variance 1 in the fit's units) through the fit."""
        info = self.info[np.ix_(free, free)]
        ridge = 1e-12 * np.trace(info) / max(1, len(info))
        a = np.linalg.inv(info + ridge * np.eye(len(info)))

        def sandwich(name):
            u = self.scores[name][:, free]
            return a @ (u.T @ u) @ a * len(u) / max(1, len(u) - 1)

        plain = a * self.res_var / max(1, self.n_res - int(free.sum()))
        by_view = sandwich("view")
        two_way = sandwich("pan") + sandwich("tilt") - by_view
        cov = max((plain, by_view, two_way), key=np.trace).copy()
        np.fill_diagonal(cov, np.max([np.diag(plain), np.diag(by_view), np.diag(two_way)], axis=0))
        if consider and not free.all():
            sens = a @ self.info[np.ix_(free, ~free)]
            cov = cov + sens @ sens.T
        return cov


def _landing_spread_deg(observations: SweepObservations, base: BuildParams) -> tuple[np.ndarray, dict]:
    """Over the servos `BuildParams.from_seed` draws, how far they land from the design servos
    (`base`'s) on a spread of the sweep's views: per motor (9,) the RMS of a unit's mean offset (what
    the horn offsets absorb), and per approach (approach -> (9,)) the RMS of the offset at one stop
    beside that mean, the potentiometer's track error included (the landing offsets' prior spread)."""
    fields = [f for f in SERVO_FIELDS if f not in ("repeatability_deg", "track_sd_deg")]  # (replayed quiet)
    approaches = sorted({observations.approach_of(v) for v in observations.views})
    views = []
    for a in approaches:  # LANDING_VIEWS of each approach, evenly spread
        of_a = [v for v in observations.views if observations.approach_of(v) == a]
        views.extend(of_a[:: max(1, len(of_a) // LANDING_VIEWS)])
    approach = np.array([observations.approach_of(v) for v in views])
    some = dataclasses.replace(observations, views=views)
    design = sweep_servo_outputs(some, base)
    means, per_stop, track = [], {a: [] for a in approaches}, []
    for seed in range(1, LANDING_SAMPLES + 1):
        drawn = BuildParams.from_seed(10_000 + seed)
        servos = dataclasses.replace(base, **{f: getattr(drawn, f) for f in fields})
        offsets = sweep_servo_outputs(some, servos) - design
        first = approach == observations.approach_deg
        means.append(offsets[first if first.any() else slice(None)].mean(axis=0))
        for a in approaches:
            per_stop[a].append(offsets[approach == a] - means[-1])
        track.append(drawn.track_sd_deg)
    common = np.sqrt(np.mean(np.square(means), axis=0))
    tracks = np.mean(np.square(track), axis=0)
    stop = {a: np.sqrt(np.mean(np.square(np.concatenate(d)), axis=0) + tracks) for a, d in per_stop.items()}
    return common, stop


def _status(bar, stage: str):
    """A progress callback that shows the fit's stage, evaluation count and RMS on the bar."""
    return lambda k, rms: bar.set_postfix_str(f"{stage}: evaluation {k}, RMS {rms:.2f} px", refresh=k % 5 == 0)


def identify(
    observations: SweepObservations | None,
    image_size: tuple[int, int],
    board: BoardSpec = BOARD,
    *,
    base: BuildParams | None = None,
    name: str = "identified",
    progress: bool = True,
    max_nfev: int = 30,
) -> Identification:
    """Fit the build that saw `observations`, starting from `base` (the design build by default)."""
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    n_views = check_observations(observations)
    base = base or design_build()
    n = len(PARAMETERS)
    width_scale = image_size[0] / 640  # robust-loss scales are given in pixels of a 640-wide image
    bar = tqdm(total=5, desc="identifying", unit="step", disable=not progress)
    with bar:
        bar.set_postfix_str("replaying the sweep")
        servo_out = sweep_servo_outputs(observations, base)
        problem = _Problem(observations, image_size, board, servo_out)
        common, per_stop = _landing_spread_deg(observations, base)
        problem.start(base, problem.initial_board_pose(base), problem.landing_prior(per_stop))
        bar.update(1)

        bar.set_postfix_str("the board on the design build")
        free = problem.mask(board=True)
        z = problem.fit(np.zeros(problem.n_z), free, f_scale=5.0 * width_scale)
        design_rms = problem.rms(z)
        bar.update(1)

        problem.prior_px = PRIOR_PX * width_scale
        free = problem.mask(build=True, board=True, landing=True)
        # (a start for the next steps: stop once the cost changes by less than 1e-4 a step)
        z = problem.fit(z, free, f_scale=None, max_nfev=max_nfev, progress=_status(bar, "every parameter"), ftol=1e-4)
        bar.update(1)

        bar.set_postfix_str("which are observed")
        every = np.arange(problem.n_z)
        problem.prior_px = _noise_px(problem, z, width_scale)
        covariance = _Covariance(problem.jacobian(z, every), problem.residuals(z), problem.clusters)
        while True:
            se = np.zeros(problem.n_z)
            se[free] = np.sqrt(np.diag(covariance.of(free, consider=False)))
            candidates = np.where(free[:n], se[:n], -1.0)  # the board and the landing are always fitted
            worst = int(np.argmax(candidates))
            if candidates[worst] <= OBSERVED_MAX_SE:
                break
            free[worst] = False
        bar.update(1)

        z = np.where(free, z, 0.0)
        status = _status(bar, f"the {int(free[:n].sum())} observed parameters")
        z = problem.fit(z, free, f_scale=max(3 * problem.prior_px, 0.05), max_nfev=max_nfev, progress=status)
        cov = _Covariance(problem.jacobian(z, every), problem.residuals(z), problem.clusters).of(free)
        bar.update(1)

    se = np.ones(problem.n_z)  # a parameter not observed: its spread
    se[np.flatnonzero(free)] = np.sqrt(np.diag(cov))
    se = se[:n] * problem.scale
    for i, p in enumerate(PARAMETERS):
        motor = p.name.rsplit(".", 1)[-1]
        if ".horn_offset." in p.name and motor in ("pan", "tilt") and free[i]:
            se[i] = float(np.hypot(se[i], common[PAN_TILT[camera_of(i)][("pan", "tilt").index(motor)]]))
    build = problem.build(z, name=name)
    x = to_vector(build)
    tables = landing_tables(problem.landing, problem.landing_deg(z), observations.approach_deg, base)
    if tables:
        build = dataclasses.replace(build, landing_tables=tables)
    estimates = tuple(
        ParameterEstimate(p.name, p.unit, float(problem.x0[i]), float(x[i]), float(se[i]), bool(free[i]))
        for i, p in enumerate(PARAMETERS)
    )
    return Identification(
        build=build,
        parameters=estimates,
        rms_px=problem.rms(z),
        design_rms_px=design_rms,
        board_pose=BoardPose(*problem.board(z)),
        n_views=n_views,
        n_corners={cam: int(problem.ids[cam].size) for cam in CAMERAS},
        landing_rms_deg=problem.landing_rms_deg(z),
        duration_s=time.perf_counter() - t0,
    )


def landing_tables(groups, offsets_deg, first_approach: int, base: BuildParams) -> tuple:
    """The unit's landing tables (`BuildParams.landing_tables`) from the landing offsets of a sweep
    that reached each stop twice, after a short and a long approach (`first_approach` and another).

    A servo's offset from the design servo (`base`'s) after a move of `d` degrees to stop `t` is
    (s(t) - s0) d - e(t): its overshoot share s(t) against the design's s0, less its track error
    e(t). Two move sizes give both: s(t) - s0 from the offsets' difference, e(t) from the first.
    Motors reached from one approach only get no table (their landing stays the design's)."""
    by_motor: dict = {}
    for g, offsets in zip(groups, offsets_deg):
        by_motor.setdefault(g.motor, {})[g.approach] = dict(zip(g.values.tolist(), offsets.tolist()))
    out = []
    for m, per in sorted(by_motor.items()):
        longer = [a for a in per if a != first_approach]
        share0 = base.overshoot[m]
        if first_approach not in per or not longer or share0 == 0.0:
            continue
        near, far = per[first_approach], per[max(longer)]
        stops, factors, tracks = [], [], []
        for t in sorted(set(near) & set(far)):
            d1 = t - max(t - first_approach, MOTOR_LO[m])  # the moves' sizes (clipped at the motor's end)
            d2 = t - max(t - max(longer), MOTOR_LO[m])
            if d2 == d1:
                continue
            dshare = (far[t] - near[t]) / (d2 - d1)
            stops.append(int(t))
            factors.append(float(np.clip((share0 + dshare) / share0, *LANDING_FACTOR_RANGE)))
            tracks.append(float(np.clip(dshare * d1 - near[t], -LANDING_TRACK_MAX_DEG, LANDING_TRACK_MAX_DEG)))
        if stops:
            out.append((m, tuple(stops), tuple(factors), tuple(tracks)))
    return tuple(out)


def reprojection_rms(
    observations: SweepObservations, image_size, build: BuildParams, board: BoardSpec = BOARD
) -> dict[str, float]:
    """Per camera, the corners' reprojection RMS (pixels) of `build` with the board pose and the
    landing offsets fitted as `identify` fits them: for the true build of a simulated unit, the
    floor that detection and the servos' scatter from view to view set."""
    check_observations(observations)
    problem = _Problem(observations, image_size, board, sweep_servo_outputs(observations, build))
    _, per_stop = _landing_spread_deg(observations, build)
    problem.start(build, problem.initial_board_pose(build), problem.landing_prior(per_stop))
    width_scale = image_size[0] / 640
    z = problem.fit(np.zeros(problem.n_z), problem.mask(board=True), f_scale=5.0 * width_scale)
    free = problem.mask(board=True, landing=True)
    problem.prior_px = PRIOR_PX * width_scale
    z = problem.fit(z, free, f_scale=None, ftol=1e-4)
    problem.prior_px = _noise_px(problem, z, width_scale)
    return problem.rms(problem.fit(z, free, f_scale=max(3 * problem.prior_px, 0.05)))


def _noise_px(problem: _Problem, z: np.ndarray, width_scale: float) -> float:
    """A robust estimate of the corners' noise (pixels) at `z`: 1.4826 median absolute residual."""
    res = problem.residuals(z)[: problem.prior_rows.start]
    return max(1.4826 * float(np.median(np.abs(res))), 0.05 * width_scale)
