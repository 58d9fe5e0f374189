"""Shared fixtures: MuJoCo renders offscreen through EGL on these machines."""

import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session", autouse=True)
def _own_calibration_cache(tmp_path_factory):
    """Every test's calibrations in a cache of the session's own, never the user's
    (~/.cache/dijit-gym): a calibration there may come from another checkout whose sweep differed
    (its file name says build, size, twin version and board, not the grid), and tests must not
    leave calibrations behind in it either. Subprocesses inherit it."""
    patch = pytest.MonkeyPatch()
    patch.setenv("DIJIT_GYM_CACHE", str(tmp_path_factory.mktemp("dijit_gym_cache")))
    yield
    patch.undo()


def load_benchmark(name: str):
    """benchmarks/NAME.py as a module (the folder is not a package; its scripts import each other
    by name, which they arrange themselves)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def numpy_cpu_features() -> str:
    """numpy's SIMD levels on this CPU (benchmarks/machine_info.py): which of two kinds of machine
    a rollout's bit-for-bit digest was recorded on (X86_V4, AVX-512, or not; tests/test_env_digests.py)."""
    return " ".join(load_benchmark("machine_info").numpy_simd()) or "unknown"


def machine_kind() -> str:
    """numpy's top x86-64 SIMD level here (X86_V4, X86_V3, ...; 'unknown' elsewhere): the kind of
    machine whose rollout digests a test holds this one to."""
    simd = load_benchmark("machine_info").numpy_simd()
    return simd[-1] if simd else "unknown"


# report.json's per-eye, per-phase fields, as issue 3 lists them.
REPORT_SUMMARY_KEYS = (
    "mean_deg",
    "std_deg",
    "median_deg",
    "mean_h_deg",
    "mean_v_deg",
    "median_h_deg",
    "median_v_deg",
    "frac_lt_1",
    "frac_lt_2",
    "bins",
)


@pytest.fixture(scope="module")
def nominal_head():
    from dijit_gym.sim import SimHead

    head = SimHead("nominal", sensor_noise=False, imu_noise=False, detection_noise_px=0.0)
    yield head
    head.close()


@pytest.fixture(scope="module")
def real_head():
    """A realistic build (seed 1) with every noise source on."""
    from dijit_gym.sim import SimHead

    head = SimHead(1)
    yield head
    head.close()


def motor_vector(**values) -> np.ndarray:
    from dijit_gym.head import MOTOR_HOME, MOTOR_INDEX

    out = MOTOR_HOME.copy()
    for name, v in values.items():
        out[MOTOR_INDEX[name]] = v
    return out


@pytest.fixture(scope="session")
def pursuit_calibration(tmp_path_factory):
    """Build 0's calibration over the pan range pursuit's horizontal test targets need (a narrow
    tilt range: quicker than the default grid), and its file."""
    import gymnasium as gym

    from baselines.homography.calibration import CalibrationConfig, calibrate
    from baselines.homography.calibration_file import save_calibration

    env = gym.make("Dijit/Pursuit-v3")
    try:
        cal = calibrate(
            env.unwrapped.head, CalibrationConfig(pan_range=(-30, 30), tilt_range=(-10, 10)), progress=False
        )
    finally:
        env.close()
    path = tmp_path_factory.mktemp("pursuit_calibration") / "build0.json"
    save_calibration(cal, path)
    return cal, path


REPO = Path(__file__).resolve().parents[1]  # subprocesses run the code under test


def start_emulator(link_dir, seconds: float = 20, build: str = "nominal", size=None) -> subprocess.Popen:
    """`dijit emulator` in its own process, on a real pty, running this tree's code; its first
    stdout line is the port."""
    cmd = [sys.executable, "-m", "hw_bridge.cli", "emulator", "--build", build]
    cmd += ["--seconds", str(seconds), "--link-dir", str(link_dir)]
    cmd += [] if size is None else ["--size", *map(str, size)]
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(REPO))
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def run_dijit(*args, timeout: float = 300, **kwargs) -> subprocess.CompletedProcess:
    """`dijit ARGS` in its own process, running this tree's code."""
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(REPO))
    cmd = [sys.executable, "-m", "dijit_gym.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout, **kwargs)
