"""Seeded episodes of every registered env, held bit for bit against digests recorded before the
env was split into head + task + observation mode + action mapping.

Each case runs seeded episodes with actions from a seeded generator (or a fixed script) and
hashes, step by step, the observations (every key, raw bytes), reward, terminated, truncated and
every number, flag and string in info (nested dicts included). The twin version 0 digests were
recorded on this repository at commit 23a46a3 (the env before its refactor onto `dijit_gym.tasks`;
`git archive 23a46a3` into a scratch folder, this file copied in), MuJoCo 4.1.0 on x86-64, by running
`python tests/test_env_digests.py` there, which prints the table. They belong to the twin
version named below: when the twin's behaviour changes on purpose (and TWIN_VERSION with it),
re-record them (versions 1 and 2: on the commit that made each); when they change for any
other reason, the env's behaviour changed. The two nominal-build cases kept their version 0
digests through versions 1 and 2 (the nominal build did not change).
"""

from __future__ import annotations

import hashlib
import struct

import gymnasium as gym
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
from conftest import numpy_cpu_features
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

RECORDED_TWIN_VERSION = 2
DIGESTS = {
    "fixation_always": "08eba23d15cab5774fb7523d82c7fb418f7b64cea1aec6fca4ab4c6fdb575e3f",
    "fixation_both": "0f6c810de049c1e1718604a585d13d0dde6904c0fc5d5aea14b8d5840adefd67",
    "fixation_features": "c3944d8f6b5dde120823116a2078289b159b8f0d2eadc933637136567c2706b9",
    "fixation_hold_one_eye": "414226584ce9724f56eae79507d7ba0c74b61ef64ab069185c6b7f53c21bc695",
    "fixation_neck_absolute": "13ad7caabc5e6b1bbbca65f557fcfe3d5332ab40960531b8526937d79d05d2e6",
    "fixation_never": "8c9b8e6fefd0c36fc1b6f71d99cabd5d800a12024c074ffee86aa8420a662c39",
    "fixation_nominal_threshold": "f03d380ae3d6863ec616161576b6bdcb5a64e32edae4d23637fb581be584d3e0",
    "fixation_pixels": "c8eef5056bc1265edb850221dde22202ddb9455359352229bed90cf78302a8fd",
    "fixation_targets": "f83c292ac1dbee48de4f86fdba7252d3c274bfac7ae3022391c62c8b7d1b18a1",
    "frames_features": "b03a43fa74c0abb1acbeb28cfa7e9cc886613743a3449c1b033351cb084f7329",
    "frames_pixels": "2451f46b2cdca110c9b451d2d7b948627daa9c270115567e5d6adcd2db227971",
    "head_both": "c946aa07da9863d3f0c938c038f1571381fb7dd215528236646b94a27d07c34b",
}

# The same episodes, the same code, on a machine whose CPU lacks AVX-512 (an AMD EPYC, numpy's
# X86_V3 kernels; MuJoCo 4.1.0 and 4.2.0 alike): commit 5fc9177, which gave DIGESTS on the machines
# of earlier sessions, gives these here. numpy picks its SIMD kernels (sin, exp and the like) when
# it loads, by what the CPU has, and their last bits can differ between such kernels; the physics
# carries a last bit on (the likely cause). A seeded episode is bit for bit the same on one kind of machine.
DIGESTS_AVX2 = {
    "fixation_always": "0af9511803f4a8bcea5de99e4c4070552ee77bc563914cb70fecee1b8d701a6e",
    "fixation_both": "925f0a97b39fea8439296e0c1f1c85e1387b6fc4072b583d0d7f6bb8edd38de2",
    "fixation_features": "ce71e141a7487b80ace5c03c0120e700dc7cd6def3c6f4dc19a30c0fbc5c26e5",
    "fixation_hold_one_eye": "6c461defb9e637e95d277b6a13e80fc010e6cda44716c861876ef871b2219c56",
    "fixation_neck_absolute": "fd971753807285d4ea4b3178021ddd2be94564952c73bd88cbe2b293f280c81f",
    "fixation_never": "8123e80a4aaabf60653456f344c2a0b4b49d7a4e3a11da68b890fc490e77ae99",
    "fixation_nominal_threshold": "fc71ce8ecc5ca0f7762b378f2e4c61f71582ca5d893c41501f396118e5407b90",
    "fixation_pixels": "d94c42a0ff2a154c68265a7ad46525e841932038128509fbd7b59163efe3ba96",
    "fixation_targets": "1285177c06b9a5cfb0bd979e43516819af3709d3715ea8d31a86ac56081904b5",
    "frames_features": "58c4c849f9f96d54a39f5fd578699262015fd4398d17215b4db839ac8acedcb9",
    "frames_pixels": "7a4df54a803eff72cdd5579c046c666ad7ea8a9f3fcf71166f5da4a68285f4fd",
    "head_both": "faae291a95bbf2e8e7558dec6a3f6b962b97474d8d1f146143b15f4e62bf7110",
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
    got = digest(name)
    assert got in (DIGESTS[name], DIGESTS_AVX2[name]), (
        f"{name}: {got} is neither machine kind's recorded digest (numpy's CPU features here: {numpy_cpu_features()})"
    )


if __name__ == "__main__":
    print("DIGESTS = {")
    for case in sorted(CASES):
        print(f'    "{case}": "{digest(case)}",')
    print("}")
