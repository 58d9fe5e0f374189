"""Train a Dijit agent with Ray RLlib's PPO (new API stack: RLModule, Learner, EnvRunner).

The same `AgentConfig` as the SB3 path (engine "rllib", its `RLlibParams`), the same envs
(`agents.envs.make_env`, one build per env as `build_seeds` cycles) and the same run-folder
conventions (`agents.train`): the folder is built in `DIR.partial` and renamed when done,
`config.json` is written first with status "training" and last with "done". A run folder holds:

| file | what |
|---|---|
| `policy.pt` | the trained `agents.nets.ActorCritic` weights and the shapes to rebuild it (`agents.rllib_policy`) |
| `config.json` | the `AgentConfig` (engine "rllib") and a training summary, with the env runners' nodes |
| `progress.csv` | one row per RLlib iteration: steps, episode return, losses, throughput |
| `checkpoints/` | `policy_STEPS.pt` every `checkpoint_freq` steps |
| `learning_curve.json` | the in-training evaluations, every `eval_freq` steps (as SB3's runs: `agents.callbacks`) |
| `tb/` | TensorBoard logs of the same rows |

PPOParams map onto RLlib's names one to one (`ppo_config`); the rollout is `n_steps` per env, so a
train batch is `n_steps * n_envs` steps as in SB3. Observations are not running-normalised (that
is SB3's VecNormalize): the features agent's are scaled to order one by `ScaledFeatures`, the
pixels agent's in its network.
"""

from __future__ import annotations

import collections
import csv
import dataclasses
import io
import json
import math
import os
import time
from pathlib import Path

from agents.config import AgentConfig, save_config
from agents.io import atomic_write_bytes, atomic_write_text
from agents.train import CONFIG_NAME, CURVE_NAME, build_summary, check_build_files, check_run_folder
from dijit_gym.atomic import folder_written_whole

ENV_NAME = "dijit_gym_agent"
POLICY_NAME, PROGRESS_NAME = "policy.pt", "progress.csv"
POLICY_FORMAT, POLICY_FORMAT_VERSION = "dijit-gym/rllib-policy", 1
MODULE_ID = "default_policy"
NO_VF_CLIP = 1e9  # SB3 does not clip the value loss
PROGRESS_FIELDS = (
    "iteration",
    "timesteps",
    "episode_return_mean",
    "policy_loss",
    "vf_loss",
    "entropy",
    "env_steps_per_s",
    "wall_s",
)

_envs_made: collections.Counter = collections.Counter()  # per env runner: which of its envs is next


def make_rllib_env(context):
    """RLlib's env creator: the `agents.envs.make_env` env of this runner's next slot.

    Env runner w (1..R; 0 is the driver) makes envs (w - 1) * E .. w * E - 1 of the run, so env k
    gets build `build_seeds[k % len(build_seeds)]` (`agents.envs.env_build`), as env k of the SB3 vector env does.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    from agents.envs import env_build, make_env
    from agents.wrappers import DropInfos

    config = AgentConfig.from_dict(context["agent_config"])
    per_runner, worker = config.rllib.envs_per_runner, int(getattr(context, "worker_index", 0))
    slot = _envs_made[worker] % per_runner
    _envs_made[worker] += 1
    rank = max(worker - 1, 0) * per_runner + slot
    env = make_env(config, env_build(config, rank), training=True)
    return DropInfos(env) if context.get("drop_infos", False) else env


def lr_schedule(config: AgentConfig):
    """RLlib's learning rate: a constant, or [[timestep, lr], ...] points it interpolates linearly."""
    p, total = config.ppo, config.total_timesteps
    if p.lr_schedule == "constant":
        return p.learning_rate
    if p.lr_schedule == "linear":
        return [[0, p.learning_rate], [total, p.learning_rate * p.lr_final_fraction]]
    points = []
    for i in range(17):
        done = i / 16
        frac = p.lr_final_fraction + (1 - p.lr_final_fraction) * 0.5 * (1 + math.cos(math.pi * done))
        points.append([int(round(done * total)), p.learning_rate * frac])
    return points


LEAN_PARTS = ("infos", "runner", "learner")  # what connectors="lean" changes (agents/rllib_connectors.py)


def ppo_config(config: AgentConfig, lean: tuple[str, ...] | None = None):
    """The RLlib `PPOConfig` of `config` (its env registered under ENV_NAME).

    `lean`: which of LEAN_PARTS to use (infos dropped before the vector env, the env runner's
    lean connectors, the lean learner connector); default all of them for connectors "lean",
    none for "rllib" (benchmarks/bench_scaling.py measures each).
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    from agents.rllib_connectors import ActionsToEnv, ObsToModule, PPOTrainBatch
    from agents.rllib_module import DijitRLModule

    register_env(ENV_NAME, make_rllib_env)
    p, r = config.ppo, config.rllib
    lean = set(LEAN_PARTS if r.connectors == "lean" else ()) if lean is None else set(lean)
    if lean - set(LEAN_PARTS):
        raise ValueError(f"lean parts must be among {LEAN_PARTS}, got {sorted(lean)}")
    per_learner = max(1, config.rollout_size // max(1, r.num_learners))
    runner_connectors = {}
    if "runner" in lean:
        runner_connectors = {
            "env_to_module_connector": lambda env, spaces=None, device=None: ObsToModule(),
            "module_to_env_connector": lambda env, spaces=None: ActionsToEnv(),
            "add_default_connectors_to_env_to_module_pipeline": False,
            "add_default_connectors_to_module_to_env_pipeline": False,
        }
    learner_connectors = {}
    if "learner" in lean:
        learner_connectors = {
            "learner_connector": lambda obs_space, act_space: PPOTrainBatch(gamma=p.gamma, lambda_=p.gae_lambda),
            "add_default_connectors_to_learner_pipeline": False,
        }
    env_config = {"agent_config": config.to_dict(), "drop_infos": "infos" in lean}
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config, normalize_actions=True)
        .env_runners(
            num_env_runners=r.num_env_runners,
            num_envs_per_env_runner=r.envs_per_runner,
            num_cpus_per_env_runner=r.num_cpus_per_env_runner,
            rollout_fragment_length=p.n_steps,
            batch_mode="truncate_episodes",
            gym_env_vectorize_mode="sync",
            # RLlib's default (60 s) drops a rollout that takes longer: on a loaded machine a
            # 16-env rollout can, and the iteration then trains on nothing. Wait for it instead.
            sample_timeout_s=None,
            **runner_connectors,
        )
        .learners(num_learners=r.num_learners, num_gpus_per_learner=r.num_gpus_per_learner)
        .training(
            lr=lr_schedule(config),
            gamma=p.gamma,
            lambda_=p.gae_lambda,
            clip_param=p.clip_range,
            entropy_coeff=p.ent_coef,
            vf_loss_coeff=p.vf_coef,
            vf_clip_param=NO_VF_CLIP,
            grad_clip=p.max_grad_norm,
            grad_clip_by="global_norm",
            use_kl_loss=False,
            kl_coeff=0.0,
            train_batch_size_per_learner=per_learner,
            minibatch_size=min(p.batch_size, per_learner),
            num_epochs=p.n_epochs,
            **learner_connectors,
        )
        .rl_module(
            rl_module_spec=RLModuleSpec(
                module_class=DijitRLModule,
                model_config={"agent": config.agent, "ppo": dataclasses.asdict(p)},
            )
        )
        .debugging(seed=config.seed)
    )


def env_runner_nodes(algo) -> list[str]:
    """The Ray node id of each remote env runner (the driver's own runner excluded)."""

    def node_id(_runner):
        import ray

        return ray.get_runtime_context().get_node_id()

    return list(algo.env_runner_group.foreach_env_runner(node_id, local_env_runner=False))


def _learner_state(algo) -> tuple[dict, dict, int]:
    """The learner's current `agents.nets.ActorCritic` weights, observation shapes and action size."""
    weights = algo.learner_group.get_weights([MODULE_ID])[MODULE_ID]
    module = algo.get_module(MODULE_ID)
    state = {k.removeprefix("net."): v for k, v in weights.items()}
    shapes = {k: tuple(s.shape) for k, s in module.observation_space.spaces.items()}
    return state, shapes, int(module.action_space.shape[0])


def policy_bytes(algo, config: AgentConfig) -> bytes:
    """policy.pt of the learner's current weights."""
    state, shapes, action_dim = _learner_state(algo)
    return policy_file_bytes(config.agent, shapes, action_dim, state)


def current_policy(algo, config: AgentConfig):
    """The learner's current weights as a `predict()` policy on the agent's view (evaluation)."""
    import torch

    from agents.nets import ActorCritic
    from agents.rllib_policy import RLlibAgentPolicy

    state, _, action_dim = _learner_state(algo)
    net = ActorCritic(config.agent, algo.get_module(MODULE_ID).observation_space, action_dim, config.ppo)
    net.load_state_dict({k: torch.as_tensor(v) for k, v in state.items()})
    return RLlibAgentPolicy(net, config, observes_view=True)


def policy_file_bytes(agent: str, observation_shapes: dict, action_dim: int, state_dict: dict) -> bytes:
    """policy.pt: an `agents.nets.ActorCritic`'s weights and what rebuilds it (`agents.rllib_policy`)."""
    import torch

    payload = {
        "format": POLICY_FORMAT,
        "format_version": POLICY_FORMAT_VERSION,
        "agent": agent,
        "observation_shapes": {k: [int(n) for n in shape] for k, shape in observation_shapes.items()},
        "action_dim": int(action_dim),
        "state_dict": {k: torch.as_tensor(v) for k, v in state_dict.items()},
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    return buf.getvalue()


def _row(iteration: int, result: dict, t0: float) -> dict:
    runners, learner = result.get("env_runners", {}), result.get("learners", {}).get(MODULE_ID, {})
    wall = time.perf_counter() - t0
    steps = int(runners.get("num_env_steps_sampled_lifetime", 0))
    return {
        "iteration": iteration,
        "timesteps": steps,
        "episode_return_mean": float(runners.get("episode_return_mean", math.nan)),
        "policy_loss": float(learner.get("policy_loss", math.nan)),
        "vf_loss": float(learner.get("vf_loss", math.nan)),
        "entropy": float(learner.get("entropy", math.nan)),
        "env_steps_per_s": round(steps / wall, 1) if wall > 0 else math.nan,
        "wall_s": round(wall, 2),
    }


def train_rllib(
    config: AgentConfig,
    out_dir: str | Path,
    *,
    address: str | None = None,
    dashboard: bool = False,
    overwrite: bool = False,
    progress_bar: bool = True,
    tensorboard: bool = True,
) -> dict:
    """Train `config` (engine "rllib") into `out_dir`; returns the training summary.

    The folder and this machine's resources (or, with `address`, the cluster's) are checked
    before anything is made; Ray is started on loopback for the run and stopped after it, unless
    `address` names a cluster to join or this process already runs Ray.
    """
    from agents.ray_session import check_cluster_resources, check_local_resources, ray_session

    if config.engine != "rllib":
        raise ValueError(f"train_rllib needs a config with engine 'rllib', got {config.engine!r}")
    check_build_files(config)
    out_dir = check_run_folder(out_dir, overwrite)
    if address is None:
        check_local_resources(config.rllib)
    with ray_session(address, dashboard=dashboard):
        check_cluster_resources(config.rllib)
        with folder_written_whole(out_dir, keep_on_error=True) as work:
            return _train_in(config, work, progress_bar=progress_bar, tensorboard=tensorboard)


def _train_in(config: AgentConfig, out_dir: Path, *, progress_bar: bool, tensorboard: bool) -> dict:
    import torch
    from tqdm.auto import tqdm

    torch.set_num_threads(config.torch_threads)
    save_config(config, out_dir / CONFIG_NAME, summary={"status": "training", "engine": "rllib"})
    writer = None
    if tensorboard:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(out_dir / "tb" / f"{config.agent}_rllib"))
    eval_env, curve = None, []
    if config.eval_freq > 0:
        from agents.envs import make_eval_env

        eval_build = config.build_seeds[0] if config.eval_build is None else config.eval_build
        eval_env = make_eval_env(config, eval_build, channels_first=False)
    algo = ppo_config(config).build_algo()
    try:
        nodes = env_runner_nodes(algo)
        t0, steps, iteration, next_checkpoint = time.perf_counter(), 0, 0, config.checkpoint_freq
        next_eval = config.eval_freq
        row: dict = {}
        with (
            open(out_dir / PROGRESS_NAME, "w", newline="", encoding="utf-8") as f,
            tqdm(total=config.total_timesteps, unit="step", desc="rllib ppo", disable=not progress_bar) as bar,
        ):
            table = csv.DictWriter(f, PROGRESS_FIELDS)
            table.writeheader()
            while steps < config.total_timesteps:
                iteration += 1
                row = _row(iteration, algo.train(), t0)
                bar.update(max(0, min(row["timesteps"], config.total_timesteps) - steps))
                steps = row["timesteps"]
                table.writerow(row)
                f.flush()
                if writer is not None:
                    for key, value in row.items():
                        if key not in ("iteration", "timesteps"):
                            writer.add_scalar(f"rllib/{key}", value, steps)
                if eval_env is not None and steps >= next_eval:
                    curve.append(_evaluate(algo, config, eval_env, steps, writer))
                    next_eval += config.eval_freq * ((steps - next_eval) // config.eval_freq + 1)
                if config.checkpoint_freq and steps >= next_checkpoint:
                    atomic_write_bytes(out_dir / "checkpoints" / f"policy_{steps}.pt", policy_bytes(algo, config))
                    next_checkpoint = steps + config.checkpoint_freq
        wall_s = time.perf_counter() - t0
        summary = {
            "status": "done",
            "engine": "rllib",
            "timesteps": steps,
            "iterations": iteration,
            "train_wall_s": round(wall_s, 2),
            "steps_per_s": round(steps / wall_s, 1),
            "final_episode_return_mean": row.get("episode_return_mean"),
            **build_summary(config),
            "env_runner_nodes": nodes,
            "torch_threads": torch.get_num_threads(),
            "final_eval": curve[-1] if curve else None,
        }
        atomic_write_bytes(out_dir / POLICY_NAME, policy_bytes(algo, config))
        if curve:
            atomic_write_text(out_dir / CURVE_NAME, json.dumps(curve, indent=1) + "\n")
        save_config(config, out_dir / CONFIG_NAME, summary=summary)
        return summary
    finally:
        algo.stop()
        if writer is not None:
            writer.close()
        if eval_env is not None:
            eval_env.close()


def _evaluate(algo, config: AgentConfig, eval_env, steps: int, writer) -> dict:
    """The in-training evaluation SB3's runs make (`agents.callbacks.evaluate_on_protocol`: the
    same protocol slice, build and deterministic actions), of the learner's current weights."""
    from agents.callbacks import evaluate_on_protocol

    t0 = time.perf_counter()
    row = {"timesteps": steps, **evaluate_on_protocol(current_policy(algo, config), eval_env, sum(config.eval_trials))}
    row["eval_s"] = round(time.perf_counter() - t0, 2)
    if writer is not None:
        for key, value in row.items():
            if key != "timesteps":
                writer.add_scalar(f"eval/{key}", value, steps)
    return row
