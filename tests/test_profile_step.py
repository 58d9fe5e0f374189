"""benchmarks/profile_step.py: exclusive times that add up to the step, timers removed afterwards."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from dijit_gym.sim import tick_loop

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def profile_step():
    sys.path.insert(0, str(BENCHMARKS))  # its `machine_info` import
    try:
        spec = importlib.util.spec_from_file_location("profile_step", BENCHMARKS / "profile_step.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.path.remove(str(BENCHMARKS))


@pytest.mark.parametrize("mode", ["features", "pixels"])
def test_exclusive_times_add_up_to_the_step(profile_step, mode):
    result = profile_step.profile(mode, steps=12)
    rows = {row["component"]: row for row in result["components"]}
    assert rows["tick loop (servo physics, mj_step)"]["us_per_step"] > 0
    if mode == "pixels":
        assert rows["render (GL pass and read-back)"]["us_per_step"] > 0
    else:
        assert "render (GL pass and read-back)" not in rows
    # Inclusive times (a component counting the components it calls) would overshoot the step
    # and leave "other" negative.
    other = result["components"][-1]
    assert other["component"].startswith("other") and other["us_per_step"] >= 0
    assert sum(row["us_per_step"] for row in result["components"]) == pytest.approx(result["us_per_step"])
    assert sum(row["share"] for row in result["components"]) == pytest.approx(1.0)


def test_the_timers_are_removed_afterwards(profile_step):
    loop = tick_loop.CTickLoop if tick_loop.c_kernel_available() else tick_loop.PythonTickLoop
    original = loop.run
    with profile_step.StepProfile():
        assert loop.run is not original
    assert loop.run is original


def test_bad_steps_are_refused_in_one_line():
    run = subprocess.run(
        [sys.executable, str(BENCHMARKS / "profile_step.py"), "--steps", "0"], capture_output=True, text=True
    )
    assert run.returncode == 2 and "--steps must be a positive integer" in run.stderr
