"""Builds drawn around an identified one, each observed parameter within its standard error.

`dijit train --build FILE --build-spread F` gives each training env its own draw, so that the agent
tolerates what identification could not pin down. A parameter the sweep observed is drawn from a
normal distribution about its identified value, F times its standard error wide (a draw that
cannot be assembled is drawn again); the parameters the sweep did not observe stay at the file's
(design) values, and so does the neck. The servos, which `dijit identify` does not fit, stay the
design's, or with `servos=True` (`--servo-spread`) are drawn as `BuildParams.from_seed` draws a
unit's (deadband, play, repeatability, load effects; the per-unit tables follow each draw's
geometry), so that the agent does not learn the design servos' landing as the unit's; a servo
whose landing `dijit identify` fitted (`BuildParams.landing_tables`, from a sweep with two
approaches) keeps its table and the share that table is relative to. Parameters
are drawn independently (the identification's correlations are not kept). Seeded: the same file,
factor, servo choice and seed give the same build.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from dijit_gym.identify.parameters import PARAMETERS, SERVO_FIELDS, from_vector, to_vector
from dijit_gym.sim.build import BuildParams
from dijit_gym.sim.build_file import BuildFileError, load_build, read_build_file

MAX_TRIES = 20  # draws of one build before giving up on a spread that cannot be assembled


def identified_errors(path: str | os.PathLike) -> tuple[BuildParams, np.ndarray]:
    """(build, standard errors in PARAMETERS order, 0 where not observed) of a build file that
    `dijit identify` wrote; BuildFileError for a file without its identification report."""
    build = load_build(path)
    report = read_build_file(path).get("identification") or {}
    estimates = report.get("parameters")
    if not isinstance(estimates, list) or not estimates:
        raise BuildFileError(
            f"build file {path} holds no identification report (standard errors): a spread is drawn around a "
            "build `dijit identify` wrote"
        )
    try:
        by_name = {str(p["name"]): p for p in estimates}
        se = np.array([float(by_name[p.name]["se"]) if by_name[p.name]["observed"] else 0.0 for p in PARAMETERS])
    except (KeyError, TypeError, ValueError) as exc:
        raise BuildFileError(f"build file {path}: its identification report lacks parameter {exc}") from None
    if not np.all(np.isfinite(se)) or np.any(se < 0):
        raise BuildFileError(f"build file {path}: its identification report has a standard error that is not >= 0")
    return build, se


def check_spread(factor: float) -> float:
    factor = float(factor)
    if not (np.isfinite(factor) and factor >= 0):
        raise ValueError(f"build spread must be a number >= 0 (standard errors), got {factor!r}")
    return factor


def build_around(path: str | os.PathLike, factor: float, seed, servos: bool = False) -> BuildParams:
    """One build drawn around the identified build in `path` (see the module docstring); `seed`
    is anything numpy's default_rng takes (an int, a list of ints)."""
    factor = check_spread(factor)
    build, se = identified_errors(path)
    if (factor == 0 or not se.any()) and not servos:
        return build
    rng = np.random.default_rng(seed)
    if factor > 0 and se.any():
        centre = to_vector(build)
        for _ in range(MAX_TRIES):
            try:
                drawn = from_vector(build, centre + factor * se * rng.normal(size=se.size), name=f"{build.name}-spread")
                break
            except ValueError:  # a four-bar that cannot be assembled, a lens outside its range
                continue
        else:
            raise BuildFileError(f"build file {path}: no build around it can be assembled at spread {factor:g}")
        build = drawn
    if servos:
        unit = BuildParams.from_seed(int(rng.integers(1 << 31)))
        drawn = {f: getattr(unit, f) for f in SERVO_FIELDS}
        # A servo with the unit's own landing table keeps the share its table is relative to.
        measured = {t[0] for t in build.landing_tables}
        drawn["overshoot"] = tuple(build.overshoot[m] if m in measured else x for m, x in enumerate(unit.overshoot))
        build = dataclasses.replace(build, name=f"{build.name}-servos", **drawn)
    return build
