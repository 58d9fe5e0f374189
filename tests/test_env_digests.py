"""Seeded episodes of every registered env, held bit for bit against digests recorded before the
env was split into head + task + observation mode + action mapping.

Each case runs seeded episodes with actions from a seeded generator (or a fixed script) and
hashes, step by step, the observations (every key, raw bytes), reward, terminated, truncated and
every number, flag and string in info (nested dicts included). The twin version 0 digests were
recorded on this repository at commit 23a46a3 (the env before its refactor onto `dijit_gym.tasks`;
`git archive 23a46a3` into a scratch folder, this file copied in), MuJoCo 4.1.0 on x86-64, by running
`python tests/test_env_digests.py` there, which prints the table. They belong to the twin
version named below: when the twin's behaviour changes on purpose (and TWIN_VERSION with it),
re-record them (versions 1 to 3: on the commit that made each); when they change for any
other reason, the env's behaviour changed. The two nominal-build cases kept their version 0
digests through versions 1 to 3 (the nominal build did not change).
"""

from __future__ import annotations

import hashlib
import struct

import gymnasium as gym
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
from conftest import machine_kind, numpy_cpu_features
from dijit_gym.sim import TWIN_VERSION

SMALL = {"image_size": (64, 48), "obs_image_size": (16, 16)}

# name: (env id, make kwargs, episodes as (reset seed or None, reset options or None))
CASES = {
    "fixation_features": (
        "Dijit/Fixation-v3",
        {},
        [(0, None), (None, None), (None, None), (None, {"start": "previous"}), (7, None), (None, None)],
    ),
    "fixation_targets": (
        "Dijit/Fixation-v3",
        {"build": 2},
        [
            (3, {"target": {"amplitude_deg": 12.0, "direction_deg": 45.0}}),
            (None, {"start": "previous", "target": {"depth_m": 1.5}}),
            (None, {"start": "home", "target": {"position": (0.05, 1.0, 0.02)}}),
            (None, {"target": {"amplitude_deg": 0.5}}),
        ],
    ),
    "fixation_always": ("Dijit/Fixation-v3", {"corrective": "always"}, [(1, None), (None, None), (None, None)]),
    "fixation_never": ("Dijit/Fixation-v3", {"corrective": "never"}, [(1, None), (None, None)]),
    "fixation_nominal_threshold": (
        "Dijit/Fixation-v3",
        {"build": "nominal", "corrective_threshold_deg": 5.0},
        [(4, None), (None, None), (None, None)],
    ),
    "fixation_neck_absolute": (
        "Dijit/Fixation-v3",
        {"neck": True, "action_mode": "absolute", "max_delta_deg": 12.0},
        [(5, None), (None, {"start": "previous"})],
    ),
    "fixation_pixels": ("Dijit/Fixation-v3", {"obs_mode": "pixels", **SMALL}, [(0, None), (None, None)]),
    "fixation_both": ("Dijit/Fixation-v3", {"obs_mode": "both", **SMALL}, [(2, None)]),
    "frames_features": ("Dijit/FixationFrames-v3", {}, [(0, None), (None, {"start": "previous"})]),
    "frames_pixels": ("Dijit/FixationFrames-v3", {"obs_mode": "pixels", **SMALL}, [(1, None)]),
    "head_both": ("Dijit/Head-v3", SMALL, [(0, None), (None, None)]),
    # scripted: the left eye stays near a small target, the right one leaves it, so the corrective
    # saccade holds the left eye (corrective="if_needed")
    "fixation_hold_one_eye": (
        "Dijit/Fixation-v3",
        {"build": "nominal", "corrective_threshold_deg": 5.0},
        [(6, {"start": "home", "target": {"amplitude_deg": 2.0}})] * 2 + [(None, {"target": {"amplitude_deg": 3.0}})],
    ),
}
# fixed action sequences (cycled) where random ones would not reach a branch
SCRIPTED = {"fixation_hold_one_eye": [(0.0, 0.0, 0.6, 0.6), (0.4, -0.4, -0.2, 0.3)]}
MAX_STEPS = {"Dijit/FixationFrames-v3": 60, "Dijit/Head-v3": 12}  # saccade envs end by themselves

# Which digests a machine must give depends on its kind (numpy's top SIMD level, `machine_kind`,
# which tells the machines with AVX-512 from those without). Not numpy's own kernels, nor OpenBLAS's
# or OpenCV's: on an X86_V3 machine, numpy held to X86_V2 (NPY_DISABLE_CPU_FEATURES=X86_V3),
# OpenBLAS to its Prescott kernels (OPENBLAS_CORETYPE) or OpenCV without its AVX paths
# (OPENCV_CPU_DISABLE) gives the same digests. What differs lies below them (MuJoCo's compiled
# code or the C library's, on CPUs with AVX-512: not pinned down), and the physics carries a last
# bit on. A seeded episode is bit for bit the same on one kind of machine. Each kind's digests were
# recorded on one twin version, on a machine of that kind: a kind whose recording is of an older
# twin version checks only the nominal-build cases (NOMINAL_CASES), whose episodes have not changed
# since version 0, and says in its skip which kind must record the others.
# - X86_V4 (AVX-512: the machines of the earlier sessions): twin version 2, on the commit that made it.
# - X86_V3 (an AMD EPYC without AVX-512; MuJoCo 4.1.0 and 4.2.0 alike): twin version 3, on the
#   commit that made it (on version 2, commit 5fc9177 gave other digests here than on X86_V4).
RECORDED = {
    "X86_V4": (
        2,
        {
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
        },
    ),
    "X86_V3": (
        3,
        {
            "fixation_always": "44118947727033fd29779891ae5589129efd000e9f5a7a8fedcff48807c986c3",
            "fixation_both": "54002df70d92e1ea5ee7e38367624cd036f45f5412b5305ea959438c96df9e93",
            "fixation_features": "dea8a0cf21510c9b2aa0718f9c392c533ea145fd45d673af769832d4b9a50139",
            "fixation_hold_one_eye": "6c461defb9e637e95d277b6a13e80fc010e6cda44716c861876ef871b2219c56",
            "fixation_neck_absolute": "d4c7ad7558237596c4d2a41b894a4016a058c872c781c8fad0b63ca813c07f16",
            "fixation_never": "c74ec6dbef196d33d9ce1e4a444afc036e926cf90ab40836205e769927bd8735",
            "fixation_nominal_threshold": "fc71ce8ecc5ca0f7762b378f2e4c61f71582ca5d893c41501f396118e5407b90",
            "fixation_pixels": "133aafba3ca92f6810e8264a3d475e18b6b315e610ac2b60cf714f178d586dd3",
            "fixation_targets": "0399458ace42dab75263fcf1a8e7bee4ed7dc22f36da9690e7ce87f859e80f93",
            "frames_features": "42680cbff9acbeac7e52b04630181c783193fbe9d94bf270e672c1618d839f4e",
            "frames_pixels": "058642b9061a13ad86cdab90c999c3e2b6665401f10006740db138e23cb10ed8",
            "head_both": "15265206b0997d779f4092f3d50e742da39d66c5454af66eecaa927f35fa2447",
        },
    ),
}
NOMINAL_CASES = {"fixation_nominal_threshold", "fixation_hold_one_eye"}  # build "nominal": unchanged since v0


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
    kind = machine_kind()
    if kind not in RECORDED:
        pytest.skip(f"no digests recorded on a machine of this kind ({numpy_cpu_features()})")
    version, digests = RECORDED[kind]
    if version != TWIN_VERSION and name not in NOMINAL_CASES:
        pytest.skip(
            f"{kind} machines' digests were recorded on twin version {version}, this is {TWIN_VERSION}: "
            "re-record them on such a machine (python tests/test_env_digests.py) and say so in the commit"
        )
    got = digest(name)
    assert got == digests[name], (
        f"{name}: {got} is not {kind} machines' recorded digest (numpy: {numpy_cpu_features()})"
    )


def test_some_machine_kind_recorded_this_twin_version():
    assert TWIN_VERSION in {version for version, _ in RECORDED.values()}, (
        f"no digests of twin version {TWIN_VERSION}: record them (python tests/test_env_digests.py)"
    )


if __name__ == "__main__":
    print(f"{machine_kind()}: twin version {TWIN_VERSION}")
    print("{")
    for case in sorted(CASES):
        print(f'    "{case}": "{digest(case)}",')
    print("}")
