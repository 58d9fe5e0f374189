"""What each benchmark's JSON records about the machine it ran on, and how it is written out.

Figures depend on the machine and its load, so every result carries them.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path


def machine_info(**extra) -> dict:
    """Python, CPUs, platform, MuJoCo and the 1-minute load average now, plus `extra`."""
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
