"""Named extensions, registered through entry points, so the core imports none of its clients.

Four groups, declared in pyproject.toml's `[project.entry-points."GROUP"]` tables:

- `dijit_gym.policies`: a `--policy` name (`NAME:ARG`, e.g. `ppo:PATH`, takes an argument) ->
  `factory(env, arg, *, calibration_path, seed, progress)`, returning a `predict()` policy;
- `dijit_gym.commands`: a `dijit` subcommand -> `register(subparsers)`, which adds it;
- `dijit_gym.backends`: a `DijitEnv(backend=...)` -> a `dijit_gym.envs.backends.Backend`;
- `dijit_gym.tasks`: a `DijitEnv(task=...)` -> a `dijit_gym.tasks.TaskSpec`.

Names are listed without importing anything; an object is imported only when its name is used.
Any installed distribution may add names (the package's own metadata must be installed:
`pip install -e .` after editing pyproject.toml).
"""

from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points

POLICIES = "dijit_gym.policies"
COMMANDS = "dijit_gym.commands"
BACKENDS = "dijit_gym.backends"
TASKS = "dijit_gym.tasks"
GROUPS = (POLICIES, COMMANDS, BACKENDS, TASKS)


def registered(group: str) -> dict[str, EntryPoint]:
    """The entry points of `group` by name; the first installed distribution wins a name."""
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=group):
        found.setdefault(ep.name, ep)
    return found


def names(group: str) -> tuple[str, ...]:
    """The registered names: plain ones first, then those taking an argument, each sorted."""
    return tuple(sorted(registered(group), key=lambda name: (":" in name, name)))


def missing_error(group: str, what: str) -> ValueError:
    return ValueError(
        f"no {what} is registered (entry point group {group!r}): the dijit-gym package metadata is "
        "missing or stale; reinstall it (pip install -e .)"
    )


def find(group: str, spec: str, what: str) -> tuple[EntryPoint, str | None]:
    """The entry point `spec` names and its argument (None for a plain name).

    `spec` is a plain name, or `PREFIX:ARG` matching a registered `PREFIX:PLACEHOLDER`.
    Unknown names raise one ValueError listing the registered ones.
    """
    eps = registered(group)
    if not eps:
        raise missing_error(group, what)
    if not isinstance(spec, str):
        raise TypeError(f"a {what} name must be a string, got {type(spec).__name__}")
    if spec in eps and ":" not in spec:
        return eps[spec], None
    head, sep, arg = spec.partition(":")
    if sep:
        for name, ep in eps.items():
            if name.partition(":")[0] == head and ":" in name:
                return ep, arg
    raise ValueError(f"unknown {what} {spec!r}; choose one of {', '.join(names(group))}")


def load(ep: EntryPoint, what: str):
    """Import the object behind `ep`; a missing dependency is one clear ImportError."""
    try:
        return ep.load()
    except ImportError as exc:
        extras = f" (pip install -e '.[{','.join(ep.extras)}]')" if ep.extras else ""
        raise ImportError(
            f"{what} {ep.name!r} comes from {ep.value.split()[0]}, which cannot be imported here ({exc}); "
            f"install what it needs{extras}"
        ) from exc
