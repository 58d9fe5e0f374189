"""The servo tick loop: each 60 Hz tick, the servo electronics set drive targets, MuJoCo steps
the rotors for 1/60 s, the play (backlash) moves the servo outputs, and a settling test may end the run;
after a run, the linkages turn the servo outputs into the head's joint angles.

Two implementations of exactly the same arithmetic: `PythonTickLoop` (the reference, numpy)
and `CTickLoop`, a C kernel (`_tick_loop.c`, loaded with ctypes) that runs a whole settling
saccade in one call: MuJoCo's own `mj_step` and `mj_kinematics` are called from C through their
addresses, on the same model and data. Tests check that both give bit-identical trajectories.
The C kernel is used where it can run: compiled (`pip install` builds it), MuJoCo within
TESTED_MUJOCO, and MjModel/MjData exposing their private `_address`. Elsewhere the reference
runs, after one warning; set `DIJIT_TICK_LOOP=python` to choose it outright.
"""

from __future__ import annotations

import ctypes
import dataclasses
import glob
import importlib.util
import os
import warnings

import mujoco
import numpy as np

from dijit_gym.sim.linkage import HeadLinkage

IMPLEMENTATIONS = ("auto", "c", "python")
# The MuJoCo versions the C kernel is tested with, [low, high) as (major, minor); pyproject.toml
# pins the same range (a test checks that they agree).
TESTED_MUJOCO = ((4, 1), (5, 0))
TESTED_MUJOCO_SPEC = f">={TESTED_MUJOCO[0][0]}.{TESTED_MUJOCO[0][1]},<{TESTED_MUJOCO[1][0]}" + (
    f".{TESTED_MUJOCO[1][1]}" if TESTED_MUJOCO[1][1] else ""
)


@dataclasses.dataclass
class ServoBank:
    """Everything one tick touches. Arrays are float64, contiguous and never reallocated
    (the C kernel holds their addresses): update them in place."""

    model: mujoco.MjModel
    data: mujoco.MjData
    substeps: int
    pulse: np.ndarray  # commanded angle of each servo, as its PWM pulse asks
    pot_error: np.ndarray  # potentiometer error for the current pulse
    half_band: np.ndarray  # half of each servo's deadband
    limit: np.ndarray  # half band plus a hair: outside it the servo drives
    drive_target: np.ndarray  # where each servo drives its shaft (state)
    ctrl: np.ndarray  # view of MjData.ctrl for the servo actuators
    shaft: np.ndarray  # view of MjData.qpos for the servo rotors
    shaft_vel: np.ndarray  # view of MjData.qvel for the servo rotors
    output: np.ndarray  # servo output after backlash (state)
    play_lo: np.ndarray  # edges of each servo's play, relative to its shaft (linkage.ServoPlay)
    play_hi: np.ndarray
    # A command on its way: pulse, potentiometer error and play edges from tick `switch_at` of a run.
    next_pulse: np.ndarray | None = None
    next_pot_error: np.ndarray | None = None
    next_play_lo: np.ndarray | None = None
    next_play_hi: np.ndarray | None = None

    def __post_init__(self):
        if self.next_pulse is None:
            self.next_pulse, self.next_pot_error = self.pulse.copy(), self.pot_error.copy()
        if self.next_play_lo is None:
            self.next_play_lo, self.next_play_hi = self.play_lo.copy(), self.play_hi.copy()
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, np.ndarray) and not (value.dtype == np.float64 and value.flags.c_contiguous):
                raise ValueError(f"ServoBank.{field.name} must be a contiguous float64 array")


@dataclasses.dataclass(frozen=True)
class JointMap:
    """Where the servo outputs go: the linkages, the joints' mechanical stops (deg) and their
    addresses in MjData (qpos and dof, in HeadLinkage's joint order)."""

    linkage: HeadLinkage
    lo_deg: np.ndarray
    hi_deg: np.ndarray
    qpos_adr: np.ndarray
    dof_adr: np.ndarray


def drive_targets(bank: ServoBank) -> np.ndarray:
    """The servo electronics, one tick: outside the deadband a servo drives to the band's near
    edge; inside, it keeps its last target (so it rests short of the pulse, on the side it came
    from, and ignores changes smaller than the band)."""
    err = bank.pulse - (bank.shaft + bank.pot_error)
    edge = bank.pulse - bank.pot_error - np.copysign(bank.half_band, err)
    np.copyto(bank.drive_target, edge, where=np.abs(err) > bank.limit)
    return bank.drive_target


class PythonTickLoop:
    """The reference implementation, in numpy."""

    def __init__(self, bank: ServoBank, joints: JointMap):
        self.bank, self.joints = bank, joints

    def run(self, max_ticks: int, settle: bool, still_ticks: int, tol: float, switch_at: int = -1) -> int:
        """Up to `max_ticks` ticks; with `settle`, stop once every rotor has turned slower than
        `tol` (rad/s) for `still_ticks` ticks in a row, counting only from tick `switch_at`, where
        the bank's next pulse reaches the servos (-1: none pending). Returns the ticks run."""
        bank = self.bank
        still = ticks = 0
        while ticks < max_ticks:
            if ticks == switch_at:
                bank.pulse[:] = bank.next_pulse
                bank.pot_error[:] = bank.next_pot_error
                bank.play_lo[:] = bank.next_play_lo
                bank.play_hi[:] = bank.next_play_hi
            bank.ctrl[:] = drive_targets(bank)
            mujoco.mj_step(bank.model, bank.data, nstep=bank.substeps)
            ticks += 1
            np.clip(bank.output, bank.shaft + bank.play_lo, bank.shaft + bank.play_hi, out=bank.output)
            if settle:
                moving = bool(np.any(np.abs(bank.shaft_vel) > tol))
                still = 0 if (moving or ticks <= switch_at) else still + 1
                if still >= still_ticks:
                    break
        return ticks

    def update_joints(self) -> None:
        """Servo outputs -> joint angles (at rest, within their stops) -> kinematics."""
        bank, j = self.bank, self.joints
        joints = j.linkage.joints_deg(np.degrees(bank.output))
        np.minimum(np.maximum(joints, j.lo_deg, out=joints), j.hi_deg, out=joints)
        bank.data.qpos[j.qpos_adr] = np.radians(joints, out=joints)
        bank.data.qvel[j.dof_adr] = 0.0
        mujoco.mj_kinematics(bank.model, bank.data)


_ARRAYS = ("pulse", "pot_error", "half_band", "limit", "drive_target", "ctrl", "shaft", "shaft_vel", "output")
_ARRAYS += ("play_lo", "play_hi", "next_pulse", "next_pot_error", "next_play_lo", "next_play_hi")


class _BankStruct(ctypes.Structure):
    """dijit_servo_bank in _tick_loop.c, field for field."""

    _fields_ = [
        ("mj_step", ctypes.c_void_p),
        ("mj_kinematics", ctypes.c_void_p),
        ("model", ctypes.c_void_p),
        ("data", ctypes.c_void_p),
        ("substeps", ctypes.c_int),
        ("n", ctypes.c_int),
        *((name, ctypes.c_void_p) for name in _ARRAYS),
    ]


class _LinkageStruct(ctypes.Structure):
    """dijit_linkage in _tick_loop.c, field for field."""

    _fields_ = [
        ("bars", ctypes.c_void_p),
        ("n_grid", ctypes.c_int),
        ("span_deg", ctypes.c_double),
        ("step_deg", ctypes.c_double),
        ("eye_offset", ctypes.c_double * 6),
        ("roll_gain", ctypes.c_double * 2),
        ("pan_from_tilt", ctypes.c_double * 2),
        ("tilt_from_pan", ctypes.c_double * 2),
        ("neck_lever_ratio", ctypes.c_double),
        ("neck_offset", ctypes.c_double * 3),
        ("joint_lo", ctypes.c_double * 9),
        ("joint_hi", ctypes.c_double * 9),
        ("joint_qpos", ctypes.c_int * 9),
        ("joint_dof", ctypes.c_int * 9),
        ("qpos", ctypes.c_void_p),
        ("qvel", ctypes.c_void_p),
    ]


class CTickLoop:
    """The C kernel bound to one ServoBank and JointMap (it keeps both, so their arrays stay
    alive while the kernel holds their addresses)."""

    def __init__(self, bank: ServoBank, joints: JointMap):
        lib, addresses = _kernel()
        self.bank, self.joints = bank, joints
        self._struct = _BankStruct(
            mj_step=addresses["mj_step"],
            mj_kinematics=addresses["mj_kinematics"],
            model=bank.model._address,
            data=bank.data._address,
            substeps=bank.substeps,
            n=len(bank.pulse),
            **{name: getattr(bank, name).ctypes.data for name in _ARRAYS},
        )
        params = joints.linkage.kernel_params()
        self._bars = np.ascontiguousarray(params.pop("bars"), dtype=np.float64)
        self._linkage = _LinkageStruct(
            bars=self._bars.ctypes.data,
            n_grid=self._bars.shape[1],
            **{name: _c_array(ctypes.c_double, value) if np.ndim(value) else value for name, value in params.items()},
            joint_lo=_c_array(ctypes.c_double, joints.lo_deg),
            joint_hi=_c_array(ctypes.c_double, joints.hi_deg),
            joint_qpos=_c_array(ctypes.c_int, joints.qpos_adr),
            joint_dof=_c_array(ctypes.c_int, joints.dof_adr),
            qpos=bank.data.qpos.ctypes.data,
            qvel=bank.data.qvel.ctypes.data,
        )
        self._run, self._update = lib.dijit_run_ticks, lib.dijit_update_joints
        self._bank_ref, self._linkage_ref = ctypes.byref(self._struct), ctypes.byref(self._linkage)

    def run(self, max_ticks: int, settle: bool, still_ticks: int, tol: float, switch_at: int = -1) -> int:
        """As PythonTickLoop.run."""
        return self._run(self._bank_ref, int(max_ticks), int(bool(settle)), int(still_ticks), float(tol), switch_at)

    def update_joints(self) -> None:
        """As PythonTickLoop.update_joints."""
        self._update(self._bank_ref, self._linkage_ref)


def _c_array(ctype, values):
    values = [int(v) if ctype is ctypes.c_int else float(v) for v in np.ravel(values)]
    return (ctype * len(values))(*values)


def make_tick_loop(bank: ServoBank, joints: JointMap, implementation: str | None = None):
    """The tick loop over `bank` and `joints`: an object with `run(...)` and `update_joints()`.

    implementation: "c", "python" or "auto"; default: the DIJIT_TICK_LOOP environment variable,
    else "auto". "auto" takes the C kernel where it can run (see `c_kernel_unavailable_reason`)
    and otherwise the numpy reference, with one warning per process saying why; "c" raises
    RuntimeError where the kernel cannot run.
    """
    choice = implementation or os.environ.get("DIJIT_TICK_LOOP", "auto")
    if choice not in IMPLEMENTATIONS:
        raise ValueError(f"tick loop implementation must be one of {IMPLEMENTATIONS}, got {choice!r}")
    if choice == "python":
        return PythonTickLoop(bank, joints)
    reason = c_kernel_unavailable_reason()
    if reason is not None and choice == "c":
        raise RuntimeError(f"tick_loop='c' cannot run: {reason}")
    if reason is not None:
        _warn_fallback(reason)
        return PythonTickLoop(bank, joints)
    return CTickLoop(bank, joints)


def c_kernel_available() -> bool:
    return c_kernel_unavailable_reason() is None


def c_kernel_unavailable_reason() -> str | None:
    """Why the C kernel cannot run here, or None when it can: it must be built and loadable, the
    installed MuJoCo must be in the tested range, and its bindings must expose the (private)
    `_address` of MjModel and MjData, the pointers the kernel is handed."""
    version = _version_tuple(mujoco.__version__)
    if not TESTED_MUJOCO[0] <= version < TESTED_MUJOCO[1]:
        return f"MuJoCo {mujoco.__version__} is outside the range the C kernel is tested with ({TESTED_MUJOCO_SPEC})"
    missing = [cls.__name__ for cls in (mujoco.MjModel, mujoco.MjData) if not hasattr(cls, "_address")]
    if missing:
        return f"this MuJoCo's {' and '.join(missing)} lack the private `_address` the C kernel needs"
    try:
        _kernel()
    except (OSError, AttributeError) as exc:  # not built, not loadable, or a stale build
        return str(exc)
    return None


def _version_tuple(version: str) -> tuple[int, int]:
    """(major, minor) of a version string such as "3.2.7" or "4.1.0.dev1"; (0, 0) if unreadable."""
    parts = version.split(".")
    try:
        return int(parts[0]), int("".join(c for c in parts[1] if c.isdigit()) or 0)
    except (IndexError, ValueError):
        return (0, 0)


_FALLBACK_WARNED = False


def _warn_fallback(reason: str) -> None:
    global _FALLBACK_WARNED
    if _FALLBACK_WARNED:
        return
    _FALLBACK_WARNED = True
    warnings.warn(
        f"dijit_gym: using the numpy reference tick loop (same results, slower): {reason}. "
        "Set DIJIT_TICK_LOOP=python to choose it without this warning.",
        RuntimeWarning,
        stacklevel=3,
    )


_KERNEL_MODULE = "dijit_gym.sim._tick_loop"
_KERNEL: tuple | None = None


def _kernel() -> tuple[ctypes.CDLL, dict[str, int]]:
    """(the compiled kernel, the addresses of mj_step and mj_kinematics in the MuJoCo library
    Python loaded)."""
    global _KERNEL
    if _KERNEL is None:
        spec = importlib.util.find_spec(_KERNEL_MODULE)
        if spec is None or not spec.origin:
            raise OSError("the C tick loop was not built (reinstall dijit-gym with a C compiler)")
        lib = ctypes.CDLL(spec.origin)
        lib.dijit_run_ticks.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double]
        lib.dijit_run_ticks.argtypes += [ctypes.c_int]
        lib.dijit_run_ticks.restype = ctypes.c_int
        lib.dijit_update_joints.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.dijit_update_joints.restype = None
        here = os.path.dirname(mujoco.__file__)
        names = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")  # Linux, macOS, Windows wheels
        candidates = sorted(path for name in names for path in glob.glob(os.path.join(here, name)))
        if not candidates:
            raise OSError(f"no MuJoCo library ({', '.join(names)}) beside the mujoco package in {here}")
        mujoco_lib = ctypes.CDLL(candidates[-1])
        addresses = {
            name: ctypes.cast(getattr(mujoco_lib, name), ctypes.c_void_p).value for name in ("mj_step", "mj_kinematics")
        }
        _KERNEL = (lib, addresses)
    return _KERNEL
