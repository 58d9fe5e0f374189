"""Scaling: env and PPO training steps/s of SB3 (DummyVecEnv, SubprocVecEnv) and RLlib (1 and 2 env
runners) at the same number of envs, in one run. JSON out.

The features agent (agents/presets.py) with `--n-envs` envs in all: SB3's vector envs hold them
all, RLlib's runners split them (1 x N, 2 x N/2). "env" steps the envs with random actions (SB3: the
VecEnv in this process; RLlib: every runner's `sample(random_actions=True)` at once), "env_policy"
(RLlib) samples with the policy, as training does; "train" is PPO learning (SB3: `PPO.learn`,
benchmarks/bench_training.py; RLlib: `Algorithm.train`), after one untimed rollout and update.
RLlib runs with the lean connectors (agents/rllib_connectors.py); unless `--no-ablation`, also at
1 runner with RLlib's default pipelines and with each lean part added in turn
(`rllib_1_runner_default`, `..._default_infos`, `..._default_infos_runner`; all three parts:
`rllib_1_runner`). Derived: RLlib's overhead (SB3 DummyVecEnv env and train steps/s over each RLlib
1-runner row), the 2-runner speed-up and scaling efficiency (speed-up / 2). Ray runs on 127.0.0.1
for the run (agents/ray_session.py). Figures depend on the load: run it on an idle machine.

    python benchmarks/bench_scaling.py [--n-envs 8] [--train-steps 4096] [--env-steps 2048] [--no-ablation] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # before Ray is imported: loopback only
# Ray runs its workers at nice 15; at 0 its env runners compete for the cores as SB3's processes do.
os.environ.setdefault("RAY_worker_niceness", "0")

from bench_training import train_rate  # noqa: E402  (benchmarks/bench_training.py)
from machine_info import emit, machine_info  # noqa: E402

from agents.rllib_train import LEAN_PARTS  # noqa: E402


def sb3_env_rate(config, steps: int) -> dict:
    """Env steps/s of the SB3 VecEnv `config` builds (all its envs), random actions."""
    import numpy as np

    from agents.envs import make_vec_env

    venv = make_vec_env(config)
    try:
        venv.reset()
        rng = np.random.default_rng(0)
        act = lambda: rng.uniform(-1, 1, (config.n_envs, *venv.action_space.shape)).astype(np.float32)  # noqa: E731
        for _ in range(4):
            venv.step(act())
        rounds = max(1, steps // config.n_envs)
        t0 = time.perf_counter()
        for _ in range(rounds):
            venv.step(act())
        wall = time.perf_counter() - t0
    finally:
        venv.close()
    return {"steps_per_s": round(rounds * config.n_envs / wall, 1), "steps": rounds * config.n_envs}


def rllib_rates(config, env_steps: int, train_steps: int, lean: tuple[str, ...] | None = None) -> dict:
    """Env steps/s of all runners sampling at once (random actions, and the policy's), and
    Algorithm.train steps/s, for one config; `lean`: agents.rllib_train.ppo_config's."""
    from agents.rllib_train import ppo_config

    algo = ppo_config(config, lean=lean).build_algo()
    try:
        group, per_runner = algo.env_runner_group, max(1, env_steps // max(1, config.rllib.num_env_runners))
        remote = config.rllib.num_env_runners > 0

        def sample(n, random_actions):
            def run(runner):
                runner.sample(num_timesteps=n, random_actions=random_actions)
                return n

            t0 = time.perf_counter()
            done = sum(group.foreach_env_runner(run, local_env_runner=not remote))
            return {"steps_per_s": round(done / (time.perf_counter() - t0), 1), "steps": int(done)}

        sample(config.n_envs * 4, True)  # warm-up
        env = sample(per_runner, True)
        env_policy = sample(per_runner, False)

        algo.train()  # warm-up: one rollout and update
        start = algo.train()["env_runners"]["num_env_steps_sampled_lifetime"]
        t0, done = time.perf_counter(), 0
        while done < train_steps:
            done = algo.train()["env_runners"]["num_env_steps_sampled_lifetime"] - start
        train_wall = time.perf_counter() - t0
    finally:
        algo.stop()
    return {
        "env": env,
        "env_policy": env_policy,
        "train": {"steps_per_s": round(done / train_wall, 1), "timesteps": int(done), "seconds": round(train_wall, 2)},
        "num_env_runners": config.rllib.num_env_runners,
        "envs_per_runner": config.rllib.envs_per_runner,
        "lean": sorted(LEAN_PARTS if lean is None and config.rllib.connectors == "lean" else lean or ()),
    }


def main(argv=None) -> dict:
    import ray
    import torch

    from agents.config import rllib_config
    from agents.presets import preset
    from agents.ray_session import ray_session

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-envs", type=int, default=8, help="envs in all, even (default 8)")
    p.add_argument("--train-steps", type=int, default=4096)
    p.add_argument("--env-steps", type=int, default=2048)
    p.add_argument(
        "--no-ablation",
        action="store_true",
        help="skip RLlib at 1 runner with its default pipelines and with each lean part added in turn",
    )
    p.add_argument("--out", default=None, help="also write the JSON here")
    args = p.parse_args(argv)
    if args.n_envs < 2 or args.n_envs % 2:
        p.error(f"--n-envs must be an even number >= 2 (two runners split them), got {args.n_envs}")
    base = dataclasses.replace(preset("features"), n_envs=args.n_envs, eval_freq=0, checkpoint_freq=0)
    out = {"machine": machine_info(torch=torch.__version__, ray=ray.__version__), "n_envs": args.n_envs}
    for vec_env in ("dummy", "subproc"):
        config = dataclasses.replace(base, vec_env=vec_env)
        out[f"sb3_{vec_env}"] = {
            "env": sb3_env_rate(config, args.env_steps),
            "train": train_rate(config, args.train_steps),
        }
    with ray_session(num_cpus=os.cpu_count()):
        for runners in (1, 2):
            config = rllib_config(
                base, num_env_runners=runners, envs_per_runner=args.n_envs // runners, num_cpus_per_env_runner=0.5
            )
            out[f"rllib_{runners}_runner"] = rllib_rates(config, args.env_steps, args.train_steps)
        if not args.no_ablation:  # the lean connectors' parts one by one, at 1 runner
            config = rllib_config(base, num_env_runners=1, envs_per_runner=args.n_envs, num_cpus_per_env_runner=0.5)
            for n in range(len(LEAN_PARTS)):
                key = "rllib_1_runner_" + "_".join(("default", *LEAN_PARTS[:n]))
                out[key] = rllib_rates(config, args.env_steps, args.train_steps, lean=LEAN_PARTS[:n])
    rate = lambda key, kind: out[key][kind]["steps_per_s"]  # noqa: E731
    for kind in ("env", "train"):
        speedup = rate("rllib_2_runner", kind) / rate("rllib_1_runner", kind)
        out[f"rllib_2_over_1_runner_{kind}"] = round(speedup, 3)
        out[f"rllib_scaling_efficiency_{kind}"] = round(speedup / 2, 3)
    for kind in ("env", "train"):  # Ray's overhead: how much faster SB3 in-process is at the same envs
        for key in [k for k in out if k.startswith("rllib_1_runner")]:
            out[f"sb3_dummy_over_{key}_{kind}"] = round(rate("sb3_dummy", kind) / rate(key, kind), 3)
    out["machine"]["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    emit(out, args.out)
    return out


if __name__ == "__main__":
    main()
