"""The servo tick loop: each 60 Hz tick, the servo electronics set drive targets, MuJoCo steps
the rotors for 1/60 s, backlash moves the servo outputs, and a settling test may end the run.

Two implementations of exactly the same arithmetic: `run_ticks_python` (the reference, numpy)
and a C kernel (`_tick_loop.c`, loaded with ctypes) that runs the same loop without a Python
call per tick: MuJoCo's own `mj_step` is called from C through its address, on the same model
and data. Tests check that both give bit-identical trajectories. The C kernel is used when it
was compiled (`pip install` builds it); set `DIJIT_TICK_LOOP=python` to force the reference.
"""

from __future__ import annotations

import ctypes
import dataclasses
import glob
import importlib.util
import os

import mujoco
import numpy as np

from dijit_gym.sim.linkage import play

IMPLEMENTATIONS = ("auto", "c", "python")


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
    backlash: np.ndarray  # width of each servo's backlash gap

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, np.ndarray) and not (value.dtype == np.float64 and value.flags.c_contiguous):
                raise ValueError(f"ServoBank.{field.name} must be a contiguous float64 array")


def drive_targets(bank: ServoBank) -> np.ndarray:
    """The servo electronics, one tick: outside the deadband a servo drives to the band's near
    edge; inside, it keeps its last target (so it rests short of the pulse, on the side it came
    from, and ignores changes smaller than the band)."""
    err = bank.pulse - (bank.shaft + bank.pot_error)
    edge = bank.pulse - bank.pot_error - np.copysign(bank.half_band, err)
    np.copyto(bank.drive_target, edge, where=np.abs(err) > bank.limit)
    return bank.drive_target


def run_ticks_python(bank: ServoBank, max_ticks: int, settle: bool, still_ticks: int, tol: float) -> int:
    """Reference loop: up to `max_ticks` ticks; with `settle`, stop once every rotor has turned
    slower than `tol` (rad/s) for `still_ticks` ticks in a row. Returns the ticks run."""
    still = ticks = 0
    while ticks < max_ticks:
        bank.ctrl[:] = drive_targets(bank)
        mujoco.mj_step(bank.model, bank.data, nstep=bank.substeps)
        ticks += 1
        play(bank.output, bank.shaft, bank.backlash, out=bank.output)
        if settle:
            moving = bool(np.any(np.abs(bank.shaft_vel) > tol))
            still = 0 if moving else still + 1
            if still >= still_ticks:
                break
    return ticks


class _BankStruct(ctypes.Structure):
    """dijit_servo_bank in _tick_loop.c, field for field."""

    _fields_ = [
        ("mj_step", ctypes.c_void_p),
        ("model", ctypes.c_void_p),
        ("data", ctypes.c_void_p),
        ("substeps", ctypes.c_int),
        ("n", ctypes.c_int),
        *((name, ctypes.c_void_p) for name in ("pulse", "pot_error", "half_band", "limit", "drive_target")),
        *((name, ctypes.c_void_p) for name in ("ctrl", "shaft", "shaft_vel", "output", "backlash")),
    ]


class CTickLoop:
    """The C kernel bound to one ServoBank (keeps the bank, so its arrays stay alive)."""

    def __init__(self, bank: ServoBank):
        lib, mj_step = _kernel()
        self.bank = bank
        arrays = {f.name: getattr(bank, f.name) for f in dataclasses.fields(bank)}
        self._struct = _BankStruct(
            mj_step=mj_step,
            model=bank.model._address,
            data=bank.data._address,
            substeps=bank.substeps,
            n=len(bank.pulse),
            **{name: a.ctypes.data for name, a in arrays.items() if isinstance(a, np.ndarray)},
        )
        self._run = lib.dijit_run_ticks
        self._ref = ctypes.byref(self._struct)

    def __call__(self, max_ticks: int, settle: bool, still_ticks: int, tol: float) -> int:
        return self._run(self._ref, int(max_ticks), int(bool(settle)), int(still_ticks), float(tol))


def make_tick_loop(bank: ServoBank, implementation: str | None = None):
    """A callable (max_ticks, settle, still_ticks, tol) -> ticks run, over `bank`.

    implementation: "c", "python" or "auto" (the C kernel where it was built); default: the
    DIJIT_TICK_LOOP environment variable, else "auto".
    """
    choice = implementation or os.environ.get("DIJIT_TICK_LOOP", "auto")
    if choice not in IMPLEMENTATIONS:
        raise ValueError(f"tick loop implementation must be one of {IMPLEMENTATIONS}, got {choice!r}")
    if choice == "python" or (choice == "auto" and not c_kernel_available()):
        return lambda max_ticks, settle, still_ticks, tol: run_ticks_python(bank, max_ticks, settle, still_ticks, tol)
    return CTickLoop(bank)


def c_kernel_available() -> bool:
    try:
        _kernel()
    except OSError:
        return False
    return True


_KERNEL: tuple | None = None


def _kernel() -> tuple[ctypes.CDLL, int]:
    """(the compiled kernel, mj_step's address in the MuJoCo library Python loaded)."""
    global _KERNEL
    if _KERNEL is None:
        spec = importlib.util.find_spec("dijit_gym.sim._tick_loop")
        if spec is None or not spec.origin:
            raise OSError("the C tick loop was not built (reinstall dijit-gym with a C compiler)")
        lib = ctypes.CDLL(spec.origin)
        lib.dijit_run_ticks.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double]
        lib.dijit_run_ticks.restype = ctypes.c_int
        candidates = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
        if not candidates:
            raise OSError("libmujoco.so not found beside the mujoco package")
        mj_step = ctypes.cast(ctypes.CDLL(candidates[-1]).mj_step, ctypes.c_void_p).value
        _KERNEL = (lib, mj_step)
    return _KERNEL
