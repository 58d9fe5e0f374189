"""Train a PPO fixation agent: SB3's PPO, vector envs, EvalCallback, CheckpointCallback, TensorBoard.

A run folder holds what a user keeps and what they look at:
| file | what |
|---|---|
| `model.zip` | the SB3 PPO model (written atomically) |
| `vecnormalize.pkl` | the observation statistics it was trained with (SB3's VecNormalize) |
| `config.json` | the `AgentConfig`, format and version, and a training summary |
| `learning_curve.json` | the evaluations during training: timesteps, error per eye |
| `eval/` | EvalCallback's evaluations.npz and best_model.zip |
| `checkpoints/` | CheckpointCallback's models and VecNormalize statistics |
| `tb/` | TensorBoard logs |
| `monitor/` | Monitor's per-env episode CSVs |

A run folder is written whole: training fills the sibling `DIR.partial` (TensorBoard logs and
checkpoints appear there while it runs), which is renamed to `DIR` only once the agent is saved
with status "done". An interrupted run leaves `DIR` as it was and keeps `DIR.partial` for
inspection (its status stays "training"; `load_policy` refuses it). Training into a folder that
holds an earlier run needs `overwrite=True` (`dijit train --overwrite`); the old run stays intact
until the new one is complete.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import pickle
import time
from pathlib import Path

from agents.config import FORMAT, AgentConfig, PPOParams, save_config
from agents.io import atomic_write_bytes, atomic_write_text
from dijit_gym.atomic import OutputPathError, check_output_dir, folder_written_whole

MODEL_NAME, VECNORM_NAME, CONFIG_NAME, CURVE_NAME = (
    "model.zip",
    "vecnormalize.pkl",
    "config.json",
    "learning_curve.json",
)


class LearningRateSchedule:
    """SB3 schedule of progress_remaining (1 -> 0); a class so that it pickles with the model."""

    def __init__(self, start: float, kind: str = "constant", final_fraction: float = 0.05):
        self.start, self.kind, self.final = float(start), kind, float(final_fraction)

    def __call__(self, progress_remaining: float) -> float:
        done = 1.0 - float(progress_remaining)
        if self.kind == "linear":
            frac = 1.0 - (1.0 - self.final) * done
        elif self.kind == "cosine":
            frac = self.final + (1.0 - self.final) * 0.5 * (1.0 + math.cos(math.pi * done))
        else:
            frac = 1.0
        return self.start * frac

    def __repr__(self) -> str:
        return f"LearningRateSchedule({self.start}, {self.kind!r}, {self.final})"


def policy_kwargs(p: PPOParams, agent: str) -> dict:
    from torch import nn

    activation = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}[p.activation]
    out = {
        "net_arch": {"pi": list(p.net_arch_pi), "vf": list(p.net_arch_vf)},
        "activation_fn": activation,
        "log_std_init": p.log_std_init,
    }
    if agent == "pixels":
        from agents.extractors import EyesExtractor

        out["features_extractor_class"] = EyesExtractor
        out["features_extractor_kwargs"] = {"channels": p.cnn_channels, "features_dim": p.cnn_features_dim}
    return out


def make_model(config: AgentConfig, venv, tensorboard_log: str | None = None, verbose: int = 0):
    from stable_baselines3 import PPO

    p = config.ppo
    rollout = config.rollout_size
    return PPO(
        "MultiInputPolicy",
        venv,
        learning_rate=LearningRateSchedule(p.learning_rate, p.lr_schedule, p.lr_final_fraction),
        n_steps=p.n_steps,
        batch_size=min(p.batch_size, rollout),
        n_epochs=p.n_epochs,
        gamma=p.gamma,
        gae_lambda=p.gae_lambda,
        clip_range=p.clip_range,
        ent_coef=p.ent_coef,
        vf_coef=p.vf_coef,
        max_grad_norm=p.max_grad_norm,
        target_kl=p.target_kl,
        policy_kwargs=policy_kwargs(p, config.agent),
        tensorboard_log=tensorboard_log,
        seed=config.seed,
        device=config.device,
        verbose=verbose,
    )


def _every(freq_timesteps: int, n_envs: int) -> int:
    """Callbacks count vector steps: a timestep frequency over n_envs (at least one step)."""
    return max(1, freq_timesteps // n_envs) if freq_timesteps > 0 else 0


def check_torch_device(device: str) -> None:
    """ValueError unless torch understands `device` ("auto", "cpu", "cuda", "cuda:0", ...)."""
    if device == "auto":
        return
    import torch

    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"device {device!r} is not a torch device: use auto, cpu, cuda or cuda:N ({exc})") from None
    if parsed.type == "cuda" and parsed.index is not None and torch.cuda.is_available():
        if parsed.index >= torch.cuda.device_count():
            raise ValueError(f"device {device!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")


def is_run_folder(path: Path) -> bool:
    """A folder that holds a `dijit train` run (its config.json names the agent format)."""
    try:
        return json.loads((Path(path) / CONFIG_NAME).read_text(encoding="utf-8")).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def check_run_folder(out_dir, overwrite: bool = False) -> Path:
    """OutputPathError unless a run can be written to `out_dir`: a new or empty folder, or an
    earlier run with `overwrite`."""
    out_dir = Path(out_dir)
    if not overwrite and out_dir.is_dir() and is_run_folder(out_dir):
        raise OutputPathError(
            f"run folder {out_dir} holds an earlier run: pass --overwrite (overwrite=True) to replace it "
            "(it stays intact until the new run is complete), or give another folder"
        )
    return check_output_dir(out_dir, "run folder", replaceable=is_run_folder if overwrite else None)


def train(
    config: AgentConfig,
    out_dir: str | Path,
    *,
    overwrite: bool = False,
    progress_bar: bool = True,
    tensorboard: bool = True,
    verbose: int = 0,
) -> dict:
    """Train `config` into `out_dir` (see the module docstring); returns the training summary.
    The device and the folder are checked before anything is created."""
    check_torch_device(config.device)
    check_build_files(config)
    out_dir = check_run_folder(out_dir, overwrite)
    with folder_written_whole(out_dir, keep_on_error=True) as work:
        return _train_in(config, work, progress_bar=progress_bar, tensorboard=tensorboard, verbose=verbose)


def _train_in(config: AgentConfig, out_dir: Path, *, progress_bar: bool, tensorboard: bool, verbose: int) -> dict:
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    from agents.callbacks import ProtocolEvalCallback
    from agents.envs import make_eval_env, make_vec_env

    torch.set_num_threads(config.torch_threads)
    (out_dir / "monitor").mkdir(exist_ok=True)
    save_config(config, out_dir / CONFIG_NAME, summary={"status": "training"})
    venv = make_vec_env(config, log_dir=str(out_dir / "monitor"))
    eval_env = None
    try:
        model = make_model(config, venv, str(out_dir / "tb") if tensorboard else None, verbose)
        callbacks = []
        eval_cb = None
        if config.eval_freq > 0:
            eval_build = config.build_seeds[0] if config.eval_build is None else config.eval_build
            eval_env = make_eval_env(config, eval_build)
            eval_cb = ProtocolEvalCallback(
                eval_env,
                n_eval_episodes=sum(config.eval_trials),
                eval_freq=_every(config.eval_freq, config.n_envs),
                log_path=str(out_dir / "eval"),
                best_model_save_path=str(out_dir / "eval"),
                deterministic=True,
                verbose=0,
            )
            callbacks.append(eval_cb)
        if config.checkpoint_freq > 0:
            callbacks.append(
                CheckpointCallback(
                    _every(config.checkpoint_freq, config.n_envs),
                    str(out_dir / "checkpoints"),
                    name_prefix="ppo",
                    save_vecnormalize=True,
                )
            )
        t0 = time.perf_counter()
        model.learn(
            config.total_timesteps,
            callback=CallbackList(callbacks),
            progress_bar=progress_bar,
            tb_log_name=config.agent,
        )
        wall_s = time.perf_counter() - t0
        summary = {
            "status": "done",
            "timesteps": int(model.num_timesteps),
            "train_wall_s": round(wall_s, 2),
            "steps_per_s": round(model.num_timesteps / wall_s, 1),
            **build_summary(config),
            "device": str(model.device),
            "torch_threads": torch.get_num_threads(),
            "final_eval": eval_cb.history[-1] if eval_cb is not None and eval_cb.history else None,
        }
        save_agent(model, config, out_dir, summary)
        if eval_cb is not None:
            atomic_write_text(out_dir / CURVE_NAME, json.dumps(eval_cb.history, indent=1) + "\n")
        return summary
    finally:
        venv.close()
        if eval_env is not None:
            eval_env.close()


def build_ids(builds) -> dict:
    """Each build's id: the twin's parameters hashed, so a changed twin is not taken for the same unit."""
    from dijit_gym.sim.build import make_build

    return {str(b): make_build(b).build_id for b in builds}


def check_build_files(config: AgentConfig) -> dict:
    """Each build file the run trains on, checked (format, checksum, twin version; with a build
    spread, its identification report) before anything is made: path -> its build id, checksum and
    twin version. BuildFileError (a ValueError) in one line for a bad file."""
    from dijit_gym.identify.spread import identified_errors
    from dijit_gym.sim.build_file import build_file_record, is_build_file

    records = {}
    for build in config.build_seeds:
        if is_build_file(build):
            records[str(build)] = build_file_record(build)
            if config.build_spread > 0:
                identified_errors(build)
    return records


def build_summary(config: AgentConfig) -> dict:
    """What the training summary records of the builds: each env's, their ids, the build files
    (id, checksum, twin version: `agents.policy` checks them) and, with a build spread, the id of
    each env's drawn build."""
    from agents.envs import env_build
    from dijit_gym.sim.build import make_build

    out = {
        "builds": [config.build_seeds[i % len(config.build_seeds)] for i in range(config.n_envs)],
        "build_ids": build_ids(config.build_seeds),
        "build_files": check_build_files(config),
    }
    if config.build_spread > 0:
        out["build_spread"] = config.build_spread
        out["servo_spread"] = config.servo_spread
        out["env_build_ids"] = [make_build(env_build(config, i)).build_id for i in range(config.n_envs)]
    return out


def save_agent(model, config: AgentConfig, out_dir: Path, summary: dict | None = None) -> Path:
    """model.zip, vecnormalize.pkl and config.json (status "done" unless `summary` says otherwise),
    each written atomically; config last, so a folder whose config.json says done holds a
    complete agent. `train` does this inside the folder it builds whole."""
    out_dir = Path(out_dir)
    buf = io.BytesIO()
    model.save(buf)
    atomic_write_bytes(out_dir / MODEL_NAME, buf.getvalue())
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:  # pickled as VecNormalize.save does; it drops its venv
        atomic_write_bytes(out_dir / VECNORM_NAME, pickle.dumps(vec_normalize))
    save_config(config, out_dir / CONFIG_NAME, summary=summary or {"status": "done"})
    return out_dir / MODEL_NAME


def config_with(config: AgentConfig, **changes) -> AgentConfig:
    """A copy of `config` with top-level or `ppo.`-prefixed fields changed (for the CLI)."""
    ppo = {k[4:]: v for k, v in changes.items() if k.startswith("ppo.")}
    top = {k: v for k, v in changes.items() if not k.startswith("ppo.")}
    new_ppo = dataclasses.replace(config.ppo, **ppo) if ppo else config.ppo
    return dataclasses.replace(config, ppo=new_ppo, **top)
