"""Seeded episodes of every registered env, held bit for bit against digests recorded before the
env was split into head + task + observation mode + action mapping.

Each case runs seeded episodes with actions from a seeded generator (or a fixed script) and
hashes, step by step, the observations (every key, raw bytes), reward, terminated, truncated and
every number, flag and string in info (nested dicts included). The twin version 0 digests were
recorded on this repository at commit 23a46a3 (the env before its refactor onto `dijit_gym.tasks`;
`git archive 23a46a3` into a scratch folder, this file copied in), MuJoCo 4.1.0 on x86-64, by running
`python tests/test_env_digests.py` there, which prints the table. They belong to the twin
version named below: when the twin's behaviour changes on purpose (and TWIN_VERSION with it),
re-record them (the version 1 digests: on the commit that made it); when they change for any
other reason, the env's behaviour changed. The two nominal-build cases kept their version 0
digests through version 1 (the nominal build did not change).
"""

from __future__ import annotations

import hashlib
import struct

import gymnasium as gym
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.sim import TWIN_VERSION

SMALL = {"image_size": (64, 48), "obs_image_size": (16, 16)}

# name: (env id, make kwargs, episodes as (reset seed or None, reset options or None))
CASES = {
    "fixation_features": (
        "Dijit/Fixation-v2",
        {},
        [(0, None), (None, None), (None, None), (None, {"start": "previous"}), (7, None), (None, None)],
    ),
    "fixation_targets": (
        "Dijit/Fixation-v2",
        {"build": 2},
        [
            (3, {"target": {"amplitude_deg": 12.0, "direction_deg": 45.0}}),
            (None, {"start": "previous", "target": {"depth_m": 1.5}}),
            (None, {"start": "home", "target": {"position": (0.05, 1.0, 0.02)}}),
            (None, {"target": {"amplitude_deg": 0.5}}),
        ],
    ),
    "fixation_always": ("Dijit/Fixation-v2", {"corrective": "always"}, [(1, None), (None, None), (None, None)]),
    "fixation_never": ("Dijit/Fixation-v2", {"corrective": "never"}, [(1, None), (None, None)]),
    "fixation_nominal_threshold": (
        "Dijit/Fixation-v2",
        {"build": "nominal", "corrective_threshold_deg": 5.0},
        [(4, None), (None, None), (None, None)],
    ),
    "fixation_neck_absolute": (
        "Dijit/Fixation-v2",
        {"neck": True, "action_mode": "absolute", "max_delta_deg": 12.0},
        [(5, None), (None, {"start": "previous"})],
    ),
    "fixation_pixels": ("Dijit/Fixation-v2", {"obs_mode": "pixels", **SMALL}, [(0, None), (None, None)]),
    "fixation_both": ("Dijit/Fixation-v2", {"obs_mode": "both", **SMALL}, [(2, None)]),
    "frames_features": ("Dijit/FixationFrames-v2", {}, [(0, None), (None, {"start": "previous"})]),
    "frames_pixels": ("Dijit/FixationFrames-v2", {"obs_mode": "pixels", **SMALL}, [(1, None)]),
    "head_both": ("Dijit/Head-v2", SMALL, [(0, None), (None, None)]),
    # scripted: the left eye stays near a small target, the right one leaves it, so the corrective
    # saccade holds the left eye (corrective="if_needed")
    "fixation_hold_one_eye": (
        "Dijit/Fixation-v2",
        {"build": "nominal", "corrective_threshold_deg": 5.0},
        [(6, {"start": "home", "target": {"amplitude_deg": 2.0}})] * 2 + [(None, {"target": {"amplitude_deg": 3.0}})],
    ),
}
# fixed action sequences (cycled) where random ones would not reach a branch
SCRIPTED = {"fixation_hold_one_eye": [(0.0, 0.0, 0.6, 0.6), (0.4, -0.4, -0.2, 0.3)]}
MAX_STEPS = {"Dijit/FixationFrames-v2": 60, "Dijit/Head-v2": 12}  # saccade envs end by themselves

RECORDED_TWIN_VERSION = 1
DIGESTS = {
    "fixation_always": "0fdfd1b72d44508c7210239954b676204b7e5602400bb62f7847cae1cccc456b",
    "fixation_both": "71903c077141abc09c0f805b5eb9244a63aac02096213f3e6292a1d78603501a",
    "fixation_features": "2d4a9d8e48fb395209c4836888ffae3377840f782776345edbd8cbbf6e0b0902",
    "fixation_hold_one_eye": "414226584ce9724f56eae79507d7ba0c74b61ef64ab069185c6b7f53c21bc695",
    "fixation_neck_absolute": "5b12d1f7443ac07edbd07142c920aa6c60c97866350c446e9cca16eef279397b",
    "fixation_never": "266796c7391018f1fe73e44a80d64b0be44c3736ab83df29468d43c712e69a01",
    "fixation_nominal_threshold": "f03d380ae3d6863ec616161576b6bdcb5a64e32edae4d23637fb581be584d3e0",
    "fixation_pixels": "6621438604e1e9194ec295126aea49ce09e188cf6d1b3e29aa56b4f3f042063a",
    "fixation_targets": "df1db8a2aa600b023c455f57d22d5d8fcda9dac4dec071feec992f7d4b1bdf65",
    "frames_features": "985a666e733262e3c5c3e3094793ff4a18cf51ad43c24f729b4462def4dcfade",
    "frames_pixels": "24f4677a9c0f3af78818385780d9c058ba2482c06553cba5a6f27a41e0afebef",
    "head_both": "ddc06ae9d40d50fc298b15ce027d57f277320006f533bb1c45fdeba5c98d0542",
}


def _feed(h, value) -> None:
    """Hash `value` unambiguously: type tags, sorted dict keys, raw array bytes."""
    if isinstance(value, dict):
        h.update(b"{")
        for key in sorted(value):
            h.update(str(key).encode() + b":")
            _feed(h, value[key])
        h.update(b"}")
    elif isinstance(value, (bool, np.bool_)):
        h.update(b"b1" if value else b"b0")
    elif isinstance(value, (int, np.integer)):
        h.update(b"i" + str(int(value)).encode())
    elif isinstance(value, (float, np.floating)):
        h.update(b"f" + struct.pack("<d", float(value)))
    elif isinstance(value, str):
        h.update(b"s" + value.encode() + b"\0")
    elif isinstance(value, (np.ndarray, list, tuple)):
        arr = np.asarray(value)
        h.update(f"a{arr.dtype.str}{arr.shape}".encode() + np.ascontiguousarray(arr).tobytes())
    elif value is None:
        h.update(b"n")
    else:
        raise TypeError(f"no digest for {type(value).__name__}")


def _action(space, rng):
    if isinstance(space, gym.spaces.Dict):
        return {key: rng.uniform(-1, 1, sub.shape).astype(np.float32) for key, sub in space.spaces.items()}
    return rng.uniform(-1, 1, space.shape).astype(np.float32)


def digest(name: str) -> str:
    env_id, kwargs, episodes = CASES[name]
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(sum(map(ord, name)))
    h = hashlib.sha256()
    try:
        for seed, options in episodes:
            obs, info = env.reset(seed=seed, options=options)
            _feed(h, {"obs": obs, "info": info})
            for i in range(MAX_STEPS.get(env_id, 10)):
                script = SCRIPTED.get(name)
                action = np.float32(script[i % len(script)]) if script else _action(env.action_space, rng)
                obs, reward, terminated, truncated, info = env.step(action)
                _feed(h, {"obs": obs, "r": reward, "term": terminated, "trunc": truncated, "info": info})
                if terminated or truncated:
                    break
    finally:
        env.close()
    return h.hexdigest()


@pytest.mark.parametrize("name", sorted(CASES))
def test_seeded_episodes_match_the_recorded_digests(name):
    assert TWIN_VERSION == RECORDED_TWIN_VERSION, (
        f"the digests were recorded on twin version {RECORDED_TWIN_VERSION}, this is {TWIN_VERSION}: "
        "re-record them (python tests/test_env_digests.py) and say so in the commit"
    )
    assert digest(name) == DIGESTS[name]


if __name__ == "__main__":
    print("DIGESTS = {")
    for case in sorted(CASES):
        print(f'    "{case}": "{digest(case)}",')
    print("}")
