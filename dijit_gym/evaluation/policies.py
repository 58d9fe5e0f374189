"""Policies by name for `dijit evaluate`, from the `dijit_gym.policies` entry points.

The baselines (`homography`, `naive`, `random`) and trained agents (`ppo:PATH`) register there
from their own packages (pyproject.toml), so the harness itself depends on neither; a name's
package is imported only when the name is used.
"""

from __future__ import annotations

from dijit_gym import registry


def policy_names() -> tuple[str, ...]:
    """The registered policy names, e.g. ('homography', 'naive', 'random', 'ppo:PATH')."""
    return registry.names(registry.POLICIES)


def make_policy(spec: str, env, *, calibration_path=None, seed: int = 0, progress: bool = True):
    """A `predict()` policy for `env` from its command-line name (see `resolve_policy` for `baseline`)."""
    ep, arg = registry.find(registry.POLICIES, spec, "policy")
    factory = registry.load(ep, "policy")
    return factory(env, arg, calibration_path=calibration_path, seed=seed, progress=progress)


BASELINE = "baseline"


def resolve_policy(spec: str, task) -> str:
    """`spec`, or for "baseline" the registered baseline of `task` (a `TaskSpec`)."""
    if spec != BASELINE:
        return spec
    name = task.task.baseline_policy
    if name is None:
        raise ValueError(f"task {task.name!r} names no baseline policy; give --policy NAME")
    return name
