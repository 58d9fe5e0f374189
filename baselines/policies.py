"""The baselines' `dijit_gym.policies` entry points (pyproject.toml): `dijit evaluate --policy NAME`.

Each is `factory(env, arg, *, calibration_path, seed, progress)`; the baselines take no argument.
"""

from __future__ import annotations


def homography(env, arg=None, *, calibration_path=None, progress: bool = True, **_):
    """The paper's controller, calibrated on `env`'s build (or read from `calibration_path`)."""
    from baselines.homography.policy import HomographySaccadePolicy

    return HomographySaccadePolicy.from_env(env, path=calibration_path, progress=progress)


def naive(env, arg=None, **_):
    """Saccades from the nominal optics alone, no calibration."""
    from baselines.naive import NaiveSaccadePolicy

    return NaiveSaccadePolicy.from_env(env)


def random(env, arg=None, *, seed: int = 0, **_):
    """Uniform random actions, seeded."""
    from baselines.random_policy import RandomPolicy

    return RandomPolicy.from_env(env, seed=seed)


def homography_pursuit(env, arg=None, *, calibration_path=None, progress: bool = True, **_):
    """`Dijit/Pursuit-v3`: the homography map with latency compensation and velocity feed-forward."""
    from baselines.homography.pursuit import HomographyPursuitPolicy

    return HomographyPursuitPolicy.from_env(env, path=calibration_path, progress=progress)


def homography_stabilize(env, arg=None, *, calibration_path=None, progress: bool = True, **_):
    """`Dijit/Stabilize-v3`: counter-rotation from the neck commands and IMUs through the calibrated
    map, with delayed visual correction."""
    from baselines.homography.stabilize import HomographyStabilizePolicy

    return HomographyStabilizePolicy.from_env(env, path=calibration_path, progress=progress)


def homography_search(env, arg=None, *, calibration_path=None, progress: bool = True, **_):
    """`Dijit/Search-v3`: a scripted scan of the neck, then homography saccades once the marker is seen."""
    from baselines.homography.search import HomographySearchPolicy

    return HomographySearchPolicy.from_env(env, path=calibration_path, progress=progress)
