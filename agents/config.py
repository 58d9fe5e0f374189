"""The configuration of one PPO agent: what it sees, where it trains, how PPO learns.

An `AgentConfig` is saved as `config.json` beside the model (format "dijit-gym/ppo-agent",
`FORMAT_VERSION`), so a trained agent says which observation mode, action scale and builds it
belongs to, and `load_policy` can refuse an env it was not trained for. The training summary
beside it records the twin version the agent was trained on (`dijit_gym.sim.TWIN_VERSION`), so an
agent is refused on a twin that behaves differently.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import types
import typing
from pathlib import Path

from agents.io import atomic_write_text
from dijit_gym.sim.build_file import is_build_file

# What the features agent sees, each scaled to order one by agents.wrappers.scale_features.
FEATURE_KEYS = ("target_offset", "target_visible", "motors", "imu")

FORMAT = "dijit-gym/ppo-agent"
FORMAT_VERSION = 1
AGENT_KINDS = ("features", "pixels")
ENGINES = ("sb3", "rllib")  # stable-baselines3 on one machine; Ray RLlib on one or many (agents/rllib_train.py)
POLICY_PREFIX = {"sb3": "ppo", "rllib": "rllib"}  # each engine's agents in `dijit evaluate --policy PREFIX:PATH`
VEC_ENVS = ("dummy", "subproc")
LR_SCHEDULES = ("constant", "linear", "cosine")
ACTIVATIONS = ("tanh", "relu", "elu")
RLLIB_CONNECTORS = ("lean", "rllib")  # agents/rllib_connectors.py, or RLlib's default pipelines
# Env kwargs an agent may not override: they define what the agent is.
RESERVED_ENV_KWARGS = ("obs_mode", "build", "build_seed", "backend", "render_mode")


@dataclasses.dataclass
class PPOParams:
    """stable-baselines3 PPO hyperparameters (its names), plus the policy network's shape.

    Defaults are the features agent's (see docs/agents.md for why): one saccade is one step and its
    reward is that saccade's own error, so gamma = 0 turns PPO into a contextual bandit whose
    advantage is the saccade's error minus the value net's expectation; a small initial action
    noise and a decaying learning rate buy the sub-degree precision.
    """

    learning_rate: float = 1e-3
    lr_schedule: str = "linear"  # decays from learning_rate to lr_final_fraction * learning_rate
    lr_final_fraction: float = 0.05
    n_steps: int = 128  # per env and rollout
    batch_size: int = 512
    n_epochs: int = 10
    gamma: float = 0.0
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    log_std_init: float = -1.5  # action noise std exp(-1.5) = 0.22, i.e. 6.7 deg at max_delta_deg 30
    net_arch_pi: tuple[int, ...] = (256, 256)
    net_arch_vf: tuple[int, ...] = (256, 256)
    activation: str = "tanh"
    # pixels agent only: the eye-image encoder (agents/extractors.py)
    cnn_channels: tuple[int, ...] = (16, 32, 32)
    cnn_features_dim: int = 128

    def __post_init__(self):
        check_field_types(self)
        self.net_arch_pi, self.net_arch_vf = tuple(self.net_arch_pi), tuple(self.net_arch_vf)
        self.cnn_channels = tuple(self.cnn_channels)
        _check_choice("lr_schedule", self.lr_schedule, LR_SCHEDULES)
        _check_choice("activation", self.activation, ACTIVATIONS)
        if not self.learning_rate > 0 or not 0 <= self.lr_final_fraction <= 1:
            raise ValueError("learning_rate must be > 0 and lr_final_fraction in [0, 1]")
        if self.n_steps < 1 or self.batch_size < 2 or self.n_epochs < 1:
            raise ValueError("n_steps >= 1, batch_size >= 2 and n_epochs >= 1 are needed")
        if not 0 <= self.gamma <= 1 or not 0 <= self.gae_lambda <= 1:
            raise ValueError("gamma and gae_lambda must be in [0, 1]")
        if not self.clip_range > 0 or self.ent_coef < 0 or self.vf_coef < 0 or not self.max_grad_norm > 0:
            raise ValueError("clip_range and max_grad_norm must be > 0, ent_coef and vf_coef >= 0")
        if any(n < 1 for n in (*self.net_arch_pi, *self.net_arch_vf, *self.cnn_channels)):
            raise ValueError("layer sizes must be positive")
        if len(self.cnn_channels) < 1 or self.cnn_features_dim < 1:
            raise ValueError("cnn_channels needs at least one layer and cnn_features_dim >= 1")


@dataclasses.dataclass
class RLlibParams:
    """Where a Ray RLlib run (engine "rllib") samples and learns; PPO's settings stay in `PPOParams`.

    `num_env_runners` Ray actors each step `envs_per_runner` envs (0 runners: the driver steps
    them); `num_learners` learner actors update the policy (0: the driver does). `connectors`:
    "lean" (agents/rllib_connectors.py: the same data in fewer steps, a train batch of real steps
    only, infos dropped before the vector env) or "rllib" (RLlib's default pipelines).
    """

    num_env_runners: int = 1
    envs_per_runner: int = 16
    num_cpus_per_env_runner: float = 1.0
    num_learners: int = 0
    num_gpus_per_learner: float = 0.0
    connectors: str = "lean"

    def __post_init__(self):
        check_field_types(self)
        _check_choice("connectors", self.connectors, RLLIB_CONNECTORS)
        if self.num_env_runners < 0 or self.num_learners < 0:
            raise ValueError(
                f"num_env_runners and num_learners must be >= 0, got {self.num_env_runners} and {self.num_learners}"
            )
        if self.envs_per_runner < 1:
            raise ValueError(f"envs_per_runner must be >= 1, got {self.envs_per_runner}")
        if not self.num_cpus_per_env_runner > 0 or self.num_gpus_per_learner < 0:
            raise ValueError("num_cpus_per_env_runner must be > 0 and num_gpus_per_learner >= 0")

    @property
    def n_envs(self) -> int:
        """Envs in all: the driver's when there are no runners, else every runner's."""
        return max(1, self.num_env_runners) * self.envs_per_runner


# AgentConfig fields the rllib engine has no use for (SB3's VecNormalize, vector envs, history),
# with the values an rllib config must hold, so that none is silently ignored.
RLLIB_FIXED_FIELDS = {"norm_obs": False, "norm_reward": False, "vec_env": "dummy", "history": 1}


@dataclasses.dataclass
class AgentConfig:
    """One training run: the agent kind, its env, its builds, PPO's settings, the budget.

    `build_seeds`: the build of each training env, cycled over `n_envs` (one entry: one build;
    several: a distribution of heads, each env its own unit); "nominal" is the ideal head, a path
    ending in .json a build file (`dijit identify` writes one: the twin of one unit).
    `build_spread`: with build files, each env trains on its own build drawn around the file's,
    each observed parameter within `build_spread` times its standard error
    (`dijit_gym.identify.spread`); 0 trains on the file's build itself. `servo_spread`: with a
    build spread, each env's servos are also drawn as a unit's (what identification does not fit)
    instead of the design's.
    """

    agent: str = "features"
    task: str = "fixation"  # a registered task (dijit_gym.tasks); its newest env id is trained on
    history: int = 1  # features agent: how many of the latest observations it sees (1: the latest only)
    # features agent: which of its features it sees (ablations leave some out, e.g. the IMUs)
    observe: tuple[str, ...] = FEATURE_KEYS
    engine: str = "sb3"
    env_id: str | None = None  # a registered Dijit/* id; None: the fixation env (agents.envs.ENV_ID)
    total_timesteps: int = 300_000
    n_envs: int = 16
    vec_env: str = "dummy"  # in-process; "subproc" runs each env in its own process
    build_seeds: tuple = (0,)
    build_spread: float = 0.0  # build files only: standard errors around the identified build
    servo_spread: bool = False  # with build_spread: each env's servos drawn as a unit's, not the design's
    # Training env: both saccades every episode (twice the data per reset); targets as near as the
    # protocol's 0.45 m (the env's default starts at 0.6 m).
    env_kwargs: dict = dataclasses.field(
        default_factory=lambda: {"max_delta_deg": 30.0, "corrective": "always", "target_depth_m": [0.45, 2.0]}
    )
    wide_amplitude_prob: float = 0.5  # share of training targets with amplitudes uniform in 0.3-20 deg
    image_size: tuple[int, int] = (640, 432)
    norm_obs: bool = True
    norm_reward: bool = False
    clip_obs: float = 10.0
    seed: int = 0
    ppo: PPOParams = dataclasses.field(default_factory=PPOParams)
    # evaluation during training: a slice of the paper's protocol on eval_build (None: first build)
    eval_freq: int = 50_000  # timesteps between evaluations, 0: none
    eval_trials: tuple[int, int] = (91, 84)  # (from home, from the previous fixation): the paper's 175
    eval_build: int | str | None = None
    checkpoint_freq: int = 100_000  # timesteps between checkpoints, 0: none
    torch_threads: int = 1  # 2 threads collapse when the other core is busy (docs/agents.md)
    device: str = "auto"  # "cpu" for the features agent (an MLP is faster there), "auto" for pixels
    rllib: RLlibParams = dataclasses.field(default_factory=RLlibParams)  # engine "rllib" only

    def __post_init__(self):
        if isinstance(self.ppo, dict):
            self.ppo = PPOParams(**self.ppo)
        if isinstance(self.rllib, dict):
            self.rllib = RLlibParams(**self.rllib)
        check_field_types(self)
        _check_choice("agent", self.agent, AGENT_KINDS)
        _check_task(self.task)
        _check_choice("engine", self.engine, ENGINES)
        if self.env_id is not None and not self.env_id.startswith("Dijit/"):
            raise ValueError(f"env_id must be a registered Dijit/* env id, got {self.env_id!r}")
        if self.env_id is not None and self.task != "fixation":
            raise ValueError(f"give a task ({self.task!r}) or an env_id ({self.env_id!r}), not both")
        if self.engine == "rllib":
            self._check_rllib()
        _check_choice("vec_env", self.vec_env, VEC_ENVS)
        self.build_seeds = tuple(self.build_seeds)
        self.observe = tuple(self.observe)
        unknown = sorted(set(self.observe) - set(FEATURE_KEYS))
        if unknown or not self.observe or len(set(self.observe)) != len(self.observe):
            raise ValueError(
                f"observe must name distinct features among {', '.join(FEATURE_KEYS)}, got {list(self.observe)}"
            )
        if self.agent != "features" and self.observe != FEATURE_KEYS:
            raise ValueError("observe chooses the features agent's features; the pixels agent sees images and motors")
        self.image_size = tuple(int(x) for x in self.image_size)
        self.eval_trials = tuple(int(x) for x in self.eval_trials)
        self.env_kwargs = dict(self.env_kwargs)
        if not self.build_seeds:
            raise ValueError("build_seeds needs at least one build (a seed or 'nominal')")
        for b in self.build_seeds:
            if not (b == "nominal" or is_build_file(b) or (isinstance(b, int) and not isinstance(b, bool) and b >= 0)):
                raise ValueError(
                    f"a build is a non-negative integer seed, 'nominal' or a build file (.json), got {b!r}"
                )
        if not (math.isfinite(self.build_spread) and self.build_spread >= 0):
            raise ValueError(f"build_spread must be a number >= 0 (standard errors), got {self.build_spread!r}")
        if self.build_spread > 0 and not all(is_build_file(b) for b in self.build_seeds):
            raise ValueError(
                "build_spread draws builds around an identified one: every build must be a build file "
                f"(dijit train --build FILE), got {list(self.build_seeds)}"
            )
        if self.servo_spread and not self.build_spread > 0:
            raise ValueError(
                "servo_spread draws each env's servos, whose per-unit tables follow its drawn geometry: "
                "use it with build_spread > 0 (dijit train --build FILE --build-spread X --servo-spread)"
            )
        reserved = sorted(set(self.env_kwargs) & set(RESERVED_ENV_KWARGS))
        if reserved:
            raise ValueError(f"env_kwargs may not set {reserved}: use agent, build_seeds or image_size")
        if self.env_kwargs.get("action_mode", "relative") != "relative":
            raise ValueError("agents act in relative mode (saccade amplitudes); drop action_mode")
        if self.total_timesteps < 1 or self.n_envs < 1 or self.torch_threads < 1:
            raise ValueError("total_timesteps, n_envs and torch_threads must be positive")
        if self.eval_freq < 0 or self.checkpoint_freq < 0 or min(self.eval_trials) < 0 or self.eval_trials[0] < 1:
            raise ValueError("eval_freq and checkpoint_freq must be >= 0; eval_trials needs >= 1 from home")
        if self.history < 1 or (self.history > 1 and self.agent != "features"):
            raise ValueError(f"history must be >= 1, and above 1 only for the features agent, got {self.history!r}")
        if self.task != "fixation" and (self.eval_freq or self.wide_amplitude_prob):
            raise ValueError(
                f"eval_freq and wide_amplitude_prob are the fixation task's (its protocol, its targets); for "
                f"task {self.task!r} set both to 0 and score the agent with "
                f"`dijit evaluate --task {self.task} --policy ppo:PATH`"
            )
        if not 0 <= self.wide_amplitude_prob <= 1:
            raise ValueError(f"wide_amplitude_prob must be in [0, 1], got {self.wide_amplitude_prob!r}")
        if self.clip_obs <= 0:
            raise ValueError("clip_obs must be positive")

    def _check_rllib(self) -> None:
        for name, value in RLLIB_FIXED_FIELDS.items():
            if getattr(self, name) != value:
                raise ValueError(
                    f"the rllib engine has no {name} (an SB3 setting): it needs {name}={json.dumps(value)}, "
                    f"got {json.dumps(getattr(self, name))}"
                )
        want_device = "cuda" if self.rllib.num_gpus_per_learner > 0 else "cpu"
        if self.device != want_device:
            raise ValueError(
                f"the rllib engine places its learners by num_gpus_per_learner ({self.rllib.num_gpus_per_learner:g}): "
                f"it needs device={want_device!r}, got {self.device!r}"
            )
        if self.n_envs != self.rllib.n_envs:
            raise ValueError(
                f"n_envs={self.n_envs}, but {self.rllib.num_env_runners} env runner(s) x "
                f"{self.rllib.envs_per_runner} envs make {self.rllib.n_envs}: set envs_per_runner instead"
            )

    @property
    def obs_mode(self) -> str:
        return self.agent  # the features agent sees "features", the pixels agent "pixels"

    @property
    def rollout_size(self) -> int:
        return self.ppo.n_steps * self.n_envs

    def to_dict(self) -> dict:
        return {"format": FORMAT, "format_version": FORMAT_VERSION, **dataclasses.asdict(self)}

    @classmethod
    def from_dict(cls, data: dict) -> AgentConfig:
        data = dict(data)
        fmt, version = data.pop("format", None), data.pop("format_version", None)
        if fmt != FORMAT:
            raise ValueError(f"not a dijit-gym PPO agent config (format {fmt!r}, expected {FORMAT!r})")
        if version != FORMAT_VERSION:
            raise ValueError(f"agent config format version {version!r}, this dijit-gym reads version {FORMAT_VERSION}")
        data.pop("summary", None)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown agent config keys {unknown}")
        data["build_seeds"] = tuple(data.get("build_seeds", (0,)))
        return cls(**data)


def rllib_config(config: AgentConfig, **rllib) -> AgentConfig:
    """`config` for the rllib engine: `rllib` fields changed (None: kept), the SB3-only fields
    fixed (RLLIB_FIXED_FIELDS), and n_envs split over the env runners unless envs_per_runner is
    given; the device follows num_gpus_per_learner."""
    rllib = {k: v for k, v in rllib.items() if v is not None}
    params = dataclasses.replace(config.rllib, **rllib)
    if "envs_per_runner" not in rllib and config.engine != "rllib":
        per_runner = math.ceil(config.n_envs / max(1, params.num_env_runners))
        params = dataclasses.replace(params, envs_per_runner=per_runner)
    device = "cuda" if params.num_gpus_per_learner > 0 else "cpu"
    return dataclasses.replace(
        config, engine="rllib", rllib=params, n_envs=params.n_envs, device=device, **RLLIB_FIXED_FIELDS
    )


def save_config(config: AgentConfig, path: str | os.PathLike, summary: dict | None = None) -> Path:
    """Write config.json atomically; `summary` (training time, steps, builds) rides along, with the
    twin version the agent trains on (this twin's, unless `summary` says another)."""
    from dijit_gym.sim import TWIN_VERSION

    data = config.to_dict()
    data["summary"] = {"twin_version": TWIN_VERSION, **(summary or {})}
    return atomic_write_text(Path(path), json.dumps(data, indent=2) + "\n")


def read_config_file(path: str | os.PathLike) -> tuple[AgentConfig, dict]:
    """(config, summary) from a config.json; ValueError naming the file (and the field) when it is
    not one: unreadable, not UTF-8 JSON, another format, or a field of the wrong type."""
    path = Path(path)
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise ValueError(f"{path} cannot be read ({exc.strerror or exc}); expected a {FORMAT} config") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not UTF-8 JSON ({exc}); expected a {FORMAT} config") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not a {FORMAT} config")
    summary = data.get("summary")
    if summary is not None and not isinstance(summary, dict):
        raise ValueError(f"{path}: summary must be an object, got {summary!r}")
    # config.json files written before twin versions were recorded have none: all were trained on
    # twin version 0.
    summary = {"twin_version": 0, **(summary or {})}
    twin_version = summary["twin_version"]
    if twin_version is not None and (type(twin_version) is not int or twin_version < 0):
        raise ValueError(f"{path}: summary.twin_version must be a non-negative integer, got {twin_version!r}")
    try:
        return AgentConfig.from_dict(data), summary
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


def _check_task(task) -> None:
    from dijit_gym.tasks import task_names

    names = tuple(n for n in task_names() if n != "none")
    if task not in names:
        raise ValueError(f"task must be one of {names}, got {task!r}")


def _check_choice(name: str, value, allowed: tuple) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")


def _type_ok(value, hint) -> bool:
    """Whether a field value (as config.json or Python gives it) fits its annotation."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is typing.Any:
        return True
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(value, a) for a in args)
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin is tuple or hint is tuple:
        if not isinstance(value, (tuple, list)):
            return False
        if not args:
            return True
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_type_ok(v, args[0]) for v in value)
        return len(value) == len(args) and all(_type_ok(v, a) for v, a in zip(value, args, strict=True))
    if origin is dict or hint is dict:
        return isinstance(value, dict) and all(isinstance(k, str) for k in value)
    if isinstance(hint, type):
        return isinstance(value, hint)
    return True


def check_field_types(obj) -> None:
    """TypeError naming the first field whose value does not fit its annotation."""
    hints = typing.get_type_hints(type(obj))
    for field in dataclasses.fields(obj):
        value = getattr(obj, field.name)
        if not _type_ok(value, hints[field.name]):
            hint = hints[field.name]
            expected = str(hint) if typing.get_args(hint) else getattr(hint, "__name__", str(hint))
            raise TypeError(f"field {field.name!r} must be {expected}, got {value!r}")
