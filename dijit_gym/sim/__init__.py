"""The MuJoCo digital twin of DIJIT: model, servos, linkages, optics, IMUs, scene."""

from dijit_gym import TWIN_VERSION  # the twin's behaviour version: see dijit_gym/__init__.py
from dijit_gym.sim.build import BuildParams, make_build
from dijit_gym.sim.sim_head import SimHead


def twin_version_of(head) -> int | None:
    """The twin version behind `head`: a SimHead's; None for a hardware head, which has none."""
    return head.twin_version if isinstance(head, SimHead) else None


__all__ = ["TWIN_VERSION", "BuildParams", "SimHead", "make_build", "twin_version_of"]
