"""Env steps per second (features and pixels) beside bare mj_step / Renderer floors. JSON out.

The same measurement as `dijit bench`: python benchmarks/bench_env.py [SECONDS] (default 3).
"""

import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

from dijit_gym.benchmark import check_seconds, run_env_benchmark  # noqa: E402

if __name__ == "__main__":
    try:
        seconds = check_seconds(float(sys.argv[1])) if len(sys.argv) > 1 else 3.0
    except ValueError as exc:
        print(f"bench_env.py: SECONDS: {exc}", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(run_env_benchmark(seconds=seconds), indent=2))
