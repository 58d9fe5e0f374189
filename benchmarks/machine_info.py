"""What each benchmark's JSON records about the machine it ran on, and how it is written out.

Figures depend on the machine and its load, so every result carries them.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path


def cpu_model() -> str | None:
    """The CPU's model name (Linux), or None."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def numpy_simd() -> list[str]:
    """numpy's x86-64 SIMD levels on this CPU (X86_V4: AVX-512); the kernels it picks by them
    decide the last bits of its results."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__
    except ImportError:
        return []
    return [k for k in ("X86_V2", "X86_V3", "X86_V4") if __cpu_features__.get(k)]


def machine_info(**extra) -> dict:
    """Python, CPUs (count, model, numpy's SIMD level: it decides last bits), platform, MuJoCo and
    the 1-minute load average now, plus `extra`."""
    try:
        load = round(os.getloadavg()[0], 2)
    except OSError:
        load = None
    info = {
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "load_average_1min_at_start": load,
    }
    info["cpu_model"] = cpu_model()
    info["numpy_simd"] = numpy_simd()
    try:
        import mujoco

        info["mujoco"] = mujoco.__version__
    except ImportError:
        pass
    return {**info, **extra}


def emit(result: dict, out: str | os.PathLike | None = None) -> None:
    """Print `result` as JSON, and also write it to `out` when given."""
    text = json.dumps(result, indent=2)
    print(text)
    if out:
        Path(out).write_text(text + "\n")
