"""The MuJoCo digital twin of DIJIT: model, servos, linkages, optics, IMUs, scene."""

from dijit_gym.sim.build import BuildParams, make_build
from dijit_gym.sim.sim_head import SimHead

TWIN_VERSION = 0
"""The twin's behaviour version; the `-vN` of the env ids (`Dijit/Fixation-v0`) is the same number.

Bump it, together with the env ids (and the env docstring's version history), for any change in
what the twin does with valid input: servo, linkage, build draws, optics, detection, target
placement. Files made on the twin record it (calibrations, trained agents' config.json,
evaluation reports) and are refused on a twin of another version, since their numbers describe
the old one. A refactor that leaves every result bit-identical keeps the version.
"""


def twin_version_of(head) -> int | None:
    """The twin version behind `head`: a SimHead's; None for a hardware head, which has none."""
    return head.twin_version if isinstance(head, SimHead) else None


__all__ = ["TWIN_VERSION", "BuildParams", "SimHead", "make_build", "twin_version_of"]
