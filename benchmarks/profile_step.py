"""Where an env step's time goes: exclusive time per component, in microseconds per step. JSON out.

Each component is a function of the twin wrapped in a timer; a component's time excludes the
time of the components it calls (so the shares add up), and "other" is what no wrapper covers:
the Gymnasium wrappers, the env's own glue, Python calls. Random actions, build 1, resets
included (as `dijit bench`); the timers add about a microsecond per wrapped call.

    python benchmarks/profile_step.py [--mode features|pixels] [--steps 2000] [--markdown]
"""

from __future__ import annotations

import argparse
import collections
import functools
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

from machine_info import emit, machine_info  # noqa: E402  (benchmarks/machine_info.py)

MODES = ("features", "pixels")


def components() -> list[tuple[str, object, str]]:
    """(label, owner, attribute) of every timed function."""
    from dijit_gym.envs import actions, dijit_env, observations
    from dijit_gym.sim import imu, lens, optics, render, servo, sim_head, tick_loop
    from dijit_gym.tasks import fixation

    loop = tick_loop.CTickLoop if tick_loop.c_kernel_available() else tick_loop.PythonTickLoop
    return [
        ("tick loop (servo physics, mj_step)", loop, "run"),
        ("linkages and kinematics", loop, "update_joints"),
        ("servo commands (pulse, potentiometer, play)", servo.ServoElectronics, "plan_pulse"),
        ("IMU readings", imu.ImuModel, "read"),
        ("detection (projection)", sim_head.SimHead, "locate_target"),
        ("target sampling", fixation.FixationTask, "_sample_target"),
        ("target placement", sim_head.SimScene, "place_target"),
        ("scoring and info", fixation.FixationTask, "score"),
        ("ground truth", dijit_env.DijitEnv, "_ground_truth"),
        ("observation dict", observations, "build"),
        ("head state (time, commands)", sim_head.SimHead, "_read_state"),
        ("motor command (validate, queue)", sim_head.SimHead, "send_motor_command"),
        ("due commands (pulses)", sim_head.SimHead, "_apply_due_commands"),
        ("settle (tick loop calls)", sim_head.SimHead, "settle"),
        ("action (check, map to motors)", actions.MotorActionMapping, "to_motor_values"),
        ("env step (glue)", dijit_env.DijitEnv, "step"),
        ("env reset (glue)", dijit_env.DijitEnv, "reset"),
        ("render (GL pass and read-back)", render.BinocularRenderer, "render"),
        ("lens remap", lens.LensMaps, "apply"),
        ("sensor model", optics.SensorModel, "apply"),
    ]


class StepProfile:
    """Exclusive-time timers around `components()`, installed on entry, removed on exit."""

    def __init__(self):
        self.seconds = collections.Counter()
        self.calls = collections.Counter()
        self._stack: list[float] = []
        self._saved = []

    def __enter__(self):
        for label, owner, name in components():
            original = getattr(owner, name)
            self._saved.append((owner, name, original))
            setattr(owner, name, self._timed(label, original))
        return self

    def __exit__(self, *exc):
        for owner, name, original in reversed(self._saved):
            setattr(owner, name, original)
        return False

    def _timed(self, label, fn):
        stack = self._stack

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            stack.append(0.0)
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                inner = stack.pop()
                self.seconds[label] += elapsed - inner
                self.calls[label] += 1
                if stack:
                    stack[-1] += elapsed

        return timed


def profile(mode: str, steps: int, seed: int = 0) -> dict:
    """Run `steps` random steps of the fixation env in `mode`; the table of where the time went."""
    import gymnasium as gym
    import numpy as np

    from dijit_gym import FIXATION_ID

    env = gym.make(FIXATION_ID, obs_mode=mode, build=1)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, *env.action_space.shape)).astype(np.float32)

    def run(n):
        for action in actions[:n]:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()

    run(min(steps, 200))  # warm-up: renderer, caches
    with StepProfile() as timers:
        start = time.perf_counter()
        run(steps)
        total = time.perf_counter() - start
    env.close()
    rows = [
        {"component": label, "us_per_step": 1e6 * s / steps, "share": s / total, "calls": timers.calls[label] / steps}
        for label, s in timers.seconds.most_common()
    ]
    other = total - sum(timers.seconds.values())
    label = "other (Gymnasium wrappers, task glue, the loop)"
    rows.append({"component": label, "us_per_step": 1e6 * other / steps, "share": other / total})
    return {"mode": mode, "steps": steps, "us_per_step": 1e6 * total / steps, "components": rows}


def markdown(result: dict) -> str:
    lines = [f"{result['mode']}: {result['us_per_step']:.0f} us per step", "", "| component | us per step | share |"]
    lines.append("|---|---|---|")
    lines += [f"| {r['component']} | {r['us_per_step']:.0f} | {100 * r['share']:.0f} % |" for r in result["components"]]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=MODES, action="append", help="default: both")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--markdown", action="store_true", help="print tables instead of JSON")
    args = parser.parse_args()
    if args.steps < 1:
        parser.error(f"--steps must be a positive integer, got {args.steps}")
    results = [profile(mode, args.steps) for mode in args.mode or MODES]
    if args.markdown:
        print("\n\n".join(markdown(r) for r in results))
    else:
        emit({"machine": machine_info(), "profiles": results})


if __name__ == "__main__":
    main()
