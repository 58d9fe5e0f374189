"""Head backends for `DijitEnv(backend=NAME)`, from the `dijit_gym.backends` entry points.

A backend is a `Backend`: the largest camera resolution it renders or captures, and `open`,
called as `open(build=, image_size=, port=, hardware_kwargs=, head_kwargs=)` after every
argument is checked; it refuses arguments that are not its own and returns a `Head`. The
simulator registers `mujoco` (below); `hw_bridge` registers `hardware` from its own package.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from dijit_gym import registry
from dijit_gym.head import Head


@dataclass(frozen=True)
class Backend:
    open: Callable[..., Head]
    max_image_size: tuple[int, int]


def backend_names() -> tuple[str, ...]:
    return registry.names(registry.BACKENDS)


def get_backend(name: str) -> Backend:
    """The registered backend `name` (imports its package); check the name first (check_choice)."""
    ep, _ = registry.find(registry.BACKENDS, name, "backend")
    return registry.load(ep, "backend")


def _open_sim_head(*, build, image_size, port, hardware_kwargs, head_kwargs) -> Head:
    if port is not None or hardware_kwargs:
        raise ValueError("port and hardware_kwargs are for backend='hardware'")
    from dijit_gym.sim.sim_head import SimHead

    return SimHead(build=build, image_size=tuple(image_size), **(head_kwargs or {}))


MUJOCO = Backend(open=_open_sim_head, max_image_size=(1280, 960))
