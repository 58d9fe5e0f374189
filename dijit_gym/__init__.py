"""dijit-gym: simulation, learning and hardware toolkit for the DIJIT binocular robotic head."""

from gymnasium.envs.registration import register

__version__ = "0.1.0"

TWIN_VERSION = 3
"""The twin's behaviour version; the `-vN` of the env ids (`Dijit/Fixation-v3`) is the same number.

Bump it, together with the env ids (and the env docstring's version history), for any change in
what the twin does with valid input: servo, linkage, build draws, optics, detection, target
placement. Files made on the twin record it (calibrations, trained agents' config.json,
evaluation reports) and are refused on a twin of another version, since their numbers describe
the old one. A refactor that leaves every result bit-identical keeps the version. The ids of
older versions are not kept: their builds are drawn differently.
"""
FIXATION_ID = f"Dijit/Fixation-v{TWIN_VERSION}"
FIXATION_FRAMES_ID = f"Dijit/FixationFrames-v{TWIN_VERSION}"
HEAD_ID = f"Dijit/Head-v{TWIN_VERSION}"
PURSUIT_ID = f"Dijit/Pursuit-v{TWIN_VERSION}"  # first registered on twin version 1
STABILIZE_ID = f"Dijit/Stabilize-v{TWIN_VERSION}"  # first registered on twin version 1
SEARCH_ID = f"Dijit/Search-v{TWIN_VERSION}"  # first registered on twin version 1

# String entry points: importing dijit_gym stays cheap (no MuJoCo until an env is made).
register(
    id=FIXATION_ID,
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=2,  # a primary and a corrective saccade
    kwargs={"task": "fixation", "control": "saccade"},
)
register(
    id=FIXATION_FRAMES_ID,
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=60,  # one second at 60 Hz
    kwargs={"task": "fixation", "control": "frame", "max_delta_deg": 10.0},
)
register(
    id=HEAD_ID,
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=600,
    kwargs={"task": "none", "control": "frame", "obs_mode": "both"},
)
register(
    id=PURSUIT_ID,
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=180,  # 3 s at 60 Hz (dijit_gym.tasks.pursuit.EPISODE_TICKS)
    kwargs={"task": "pursuit", "control": "frame", "max_delta_deg": 10.0},
)
register(
    id=STABILIZE_ID,
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=180,  # 3 s at 60 Hz (dijit_gym.tasks.stabilize.EPISODE_TICKS)
    kwargs={"task": "stabilize", "control": "frame", "max_delta_deg": 10.0},
)
register(
    id=SEARCH_ID,
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=24,  # saccades (dijit_gym.tasks.search.EPISODE_STEPS)
    kwargs={"task": "search", "control": "saccade"},
)
