"""Identify one unit's build from its calibration sweep: nonlinear least squares on the corner reprojection.

The forward model is the twin's own: the servo outputs each view left the servos at (the design
servos replayed through the sweep's moves on the simulated head, so play and deadband land each view
as the twin would), the build's linkages and joint stops, MuJoCo's kinematics for the camera poses
(`dijit_gym.sim.eye_geometry`), and the build's intrinsics and lens (`CameraIntrinsics.project`).
The board's pose relative to the head is fitted with the build (nuisance parameters).

Steps (`scipy.optimize.least_squares`, trust-region reflective; forward-difference Jacobian
that follows the model's structure; each parameter in units of its manufacturing spread): the
board alone on the design build (the start, and its RMS); every parameter, plain least squares
(fastest from afar); then a parameter whose standard error exceeds its spread is not observed by
this sweep: it goes back to its design value, one at a time, worst first, until every one left is
observed; a last fit of those with a robust loss (soft L1, scale three robust sigmas).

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

import cv2
import numpy as np

from dijit_gym.calibration_sweep import BoardPose, SweepObservations
from dijit_gym.head import CAMERAS, MOTOR_HI, MOTOR_LO, PAN_TILT
from dijit_gym.identify.parameters import PARAMETERS, camera_of, design_build, from_vector, to_vector
from dijit_gym.markers import BOARD, BoardSpec, board_corners_local
from dijit_gym.sim.build import BuildParams
from dijit_gym.sim.eye_geometry import CameraPoses, eye_intrinsics

MIN_VIEWS = 12  # per camera, with at least MIN_VIEW_CORNERS corners: a tenth of the 130 of a default sweep
MIN_VIEW_CORNERS = 6  # as the homography calibration's min_corners
BOARD_SCALE = (0.02,) * 3 + (0.01,) * 3  # rad, m: the board pose's fit units
OBSERVED_MAX_SE = 1.0  # in units of a parameter's spread: above it the sweep does not pin it down
LANDING_SAMPLES = 8  # builds drawn to estimate the spread of the servos' landing offsets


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
            if observations.approach_deg:
                approach = view.motors.copy()
                approach[swept] -= observations.approach_deg
                head.move(np.clip(approach, MOTOR_LO, MOTOR_HI))
            head.move(view.motors)
            out[k] = head.ground_truth(cameras=False)["servo_output_deg"]
    return out


class _Problem:
    """The observations as flat arrays; residuals and their Jacobian for a parameter vector.

    z: the build's parameters (PARAMETERS order) then the board pose's six, each in units of its
    scale, as offsets from the start (`start(base, pose0)`).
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
        self.scale = np.array([p.scale for p in PARAMETERS])
        self.kind = [p.kind for p in PARAMETERS]

    def start(self, base: BuildParams, pose0) -> None:
        self.base, self.x0, self.pose0 = base, to_vector(base), pose0

    def build(self, z: np.ndarray, name: str | None = None) -> BuildParams:
        return from_vector(self.base, self.x0 + np.asarray(z)[: self.x0.size] * self.scale, name=name)

    def board(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rot0, origin0 = self.pose0
        dz = np.asarray(z)[self.x0.size :] * BOARD_SCALE
        return cv2.Rodrigues(dz[:3].reshape(3, 1))[0] @ rot0, origin0 + dz[3:]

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
        return self._project(build, self.poses.poses(build, self.servo_out), self.board(z))

    def rms(self, z: np.ndarray) -> dict[str, float]:
        r = self.residuals(z)
        return {cam: float(np.sqrt(2 * np.mean(r[self.rows[cam]] ** 2))) for cam in CAMERAS}

    def jacobian(self, z: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """d residuals / d z[columns], by forward differences that use the model's structure: a
        lens or board parameter moves no camera; the two eyes' parameters move different residuals
        (so each pair is perturbed at once); a linkage parameter moves the cameras only through the
        joint angles (chain rule through d residual / d joint angle)."""
        n, h = self.x0.size, self.STEP
        per_eye = n // len(CAMERAS)
        build, board = self.build(z), self.board(z)
        joints = self.poses.joints_deg(build, self.servo_out)
        poses = self.poses.poses_at_joints(build, joints)
        r0 = self._project(build, poses, board)
        jac = np.zeros((r0.size, len(columns)))
        col_of = {int(c): k for k, c in enumerate(columns)}

        def bumped(indices):
            dz = np.array(z, dtype=np.float64)
            dz[indices] += h
            return dz

        d_joint = []  # d residual / d (pan, tilt, roll joint) of the residual's own eye
        if any(self.kind[int(c)] == "linkage" for c in columns if c < n):
            for j in range(3):
                q = joints.copy()
                q[:, [j, 3 + j]] += self.JOINT_STEP_DEG
                moved = self._project(build, self.poses.poses_at_joints(build, q), board)
                d_joint.append((moved - r0) / self.JOINT_STEP_DEG)
        done = set()
        for c in (int(c) for c in columns):
            if c in done:
                continue
            if c >= n:  # the board
                jac[:, col_of[c]] = (self._project(build, poses, self.board(bumped([c]))) - r0) / h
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
                dq = (self.poses.joints_deg(moved, self.servo_out) - joints) / h  # (V, 9)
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


def _landing_spread_deg(observations: SweepObservations, base: BuildParams, design_out: np.ndarray) -> np.ndarray:
    """(9,) RMS over the servos `BuildParams.from_seed` draws of their mean landing offset from the
    design servos' over the sweep's first views: what the horn offsets absorb from servos that are not
    the design's."""
    fields = ("deadband_deg", "backlash_deg", "preload", "overtravel", "overshoot", "overshoot_cv", "breakaway_deg")
    head = dataclasses.replace(observations, views=observations.views[: min(10, len(observations.views))])
    offsets = []
    for seed in range(1, LANDING_SAMPLES + 1):
        drawn = BuildParams.from_seed(10_000 + seed)
        servos = dataclasses.replace(base, **{f: getattr(drawn, f) for f in fields})
        offsets.append((sweep_servo_outputs(head, servos) - design_out[: len(head.views)]).mean(axis=0))
    return np.sqrt(np.mean(np.square(offsets), axis=0))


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
    bar = tqdm(total=6, desc="identifying", unit="step", disable=not progress)
    with bar:
        bar.set_postfix_str("replaying the sweep")
        servo_out = sweep_servo_outputs(observations, base)
        problem = _Problem(observations, image_size, board, servo_out)
        problem.start(base, problem.initial_board_pose(base))
        bar.update(1)

        bar.set_postfix_str("the board on the design build")
        free = np.r_[np.zeros(n, bool), np.ones(6, bool)]
        z = problem.fit(np.zeros(n + 6), free, f_scale=5.0 * width_scale)
        design_rms = problem.rms(z)
        bar.update(1)

        free[:] = True
        # (a start for the next steps: stop once the cost changes by less than 1e-4 a step)
        z = problem.fit(z, free, f_scale=None, max_nfev=max_nfev, progress=_status(bar, "every parameter"), ftol=1e-4)
        bar.update(1)

        bar.set_postfix_str("which are observed")
        covariance = _Covariance(problem.jacobian(z, np.arange(n + 6)), problem.residuals(z), problem.clusters)
        res = problem.residuals(z)
        while True:
            se = np.zeros(n + 6)
            se[free] = np.sqrt(np.diag(covariance.of(free, consider=False)))
            candidates = np.where(free[:n], se[:n], -1.0)  # the board is always fitted
            worst = int(np.argmax(candidates))
            if candidates[worst] <= OBSERVED_MAX_SE:
                break
            free[worst] = False
        bar.update(1)

        z = np.where(free, z, 0.0)
        mad = 1.4826 * float(np.median(np.abs(res)))
        status = _status(bar, f"the {int(free[:n].sum())} observed parameters")
        z = problem.fit(z, free, f_scale=max(3 * mad, 0.05), max_nfev=max_nfev, progress=status)
        cov = _Covariance(problem.jacobian(z, np.arange(n + 6)), problem.residuals(z), problem.clusters).of(free)
        bar.update(1)

        bar.set_postfix_str("the servos' spread")
        landing = _landing_spread_deg(observations, base, servo_out)
        bar.update(1)

    se = np.ones(n + 6)  # a parameter not observed: its spread
    se[np.flatnonzero(free)] = np.sqrt(np.diag(cov))
    se = se[:n] * problem.scale
    for i, p in enumerate(PARAMETERS):
        motor = p.name.rsplit(".", 1)[-1]
        if ".horn_offset." in p.name and motor in ("pan", "tilt") and free[i]:
            se[i] = float(np.hypot(se[i], landing[PAN_TILT[camera_of(i)][("pan", "tilt").index(motor)]]))
    build = problem.build(z, name=name)
    x = to_vector(build)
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
        duration_s=time.perf_counter() - t0,
    )


def reprojection_rms(
    observations: SweepObservations, image_size, build: BuildParams, board: BoardSpec = BOARD
) -> dict[str, float]:
    """Per camera, the corners' reprojection RMS (pixels) of `build` with the board pose fitted
    alone: for the true build of a simulated unit, the floor that detection and servo noise set."""
    check_observations(observations)
    problem = _Problem(observations, image_size, board, sweep_servo_outputs(observations, build))
    problem.start(build, problem.initial_board_pose(build))
    n = len(PARAMETERS)
    free = np.r_[np.zeros(n, bool), np.ones(6, bool)]
    return problem.rms(problem.fit(np.zeros(n + 6), free, f_scale=5.0 * image_size[0] / 640))
