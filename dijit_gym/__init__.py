"""dijit-gym: simulation, learning and hardware toolkit for the DIJIT binocular robotic head."""

from gymnasium.envs.registration import register

__version__ = "0.1.0"

# String entry points: importing dijit_gym stays cheap (no MuJoCo until an env is made).
register(
    id="Dijit/Fixation-v0",
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=2,  # a primary and a corrective saccade
    kwargs={"task": "fixation", "control": "saccade"},
)
register(
    id="Dijit/FixationFrames-v0",
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=60,  # one second at 60 Hz
    kwargs={"task": "fixation", "control": "frame", "max_delta_deg": 10.0},
)
register(
    id="Dijit/Head-v0",
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=600,
    kwargs={"task": "none", "control": "frame", "obs_mode": "both"},
)
register(
    id="Dijit/Pursuit-v0",
    entry_point="dijit_gym.envs.dijit_env:DijitEnv",
    max_episode_steps=180,  # 3 s at 60 Hz (dijit_gym.tasks.pursuit.EPISODE_TICKS)
    kwargs={"task": "pursuit", "control": "frame", "max_delta_deg": 10.0},
)
