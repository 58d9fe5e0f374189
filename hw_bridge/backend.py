"""The `hardware` entry point of `dijit_gym.backends` (pyproject.toml): `DijitEnv(backend="hardware")`."""

from __future__ import annotations

from dijit_gym.camera_model import SENSOR_PIXELS
from dijit_gym.envs.backends import Backend
from dijit_gym.head import Head


def _open(*, build, image_size, port, hardware_kwargs, head_kwargs) -> Head:
    if port is None:
        raise ValueError("backend='hardware' needs port= (the head's serial device, e.g. /dev/ttyACM0)")
    if head_kwargs:
        raise ValueError("head_kwargs are for backend='mujoco'; the hardware head takes hardware_kwargs")
    from hw_bridge import open_hardware_head

    return open_hardware_head(port=port, image_size=tuple(image_size), **(hardware_kwargs or {}))


HARDWARE = Backend(open=_open, max_image_size=SENSOR_PIXELS)
