"""The evaluation harness on the real env: reproducible, the paper's corrective rule, the CLI's files."""

import argparse
import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
from baselines.naive import NaiveSaccadePolicy
from baselines.random_policy import RandomPolicy
from conftest import REPORT_SUMMARY_KEYS
from dijit_gym.envs.targets import BIN_LABELS, amplitude_bin
from dijit_gym.evaluation import ProtocolConfig, run_protocol
from dijit_gym.evaluation.policies import make_policy
from dijit_gym.head import CAMERAS

SMALL = ProtocolConfig(n_home=6, n_previous=4, repeat_positions=2, repeats=3, seed=5, detector="projection")


def _run(policy_cls, config=SMALL, build=1):
    env = gym.make("Dijit/Fixation-v3", build_seed=build, corrective="if_needed")
    try:
        return run_protocol(env, policy_cls.from_env(env), config)
    finally:
        env.close()


def test_the_harness_reproduces_its_own_numbers_for_a_fixed_seed():
    a, b = _run(NaiveSaccadePolicy), _run(NaiveSaccadePolicy)
    assert a.trials == b.trials and a.repeatability == b.repeatability
    c = _run(NaiveSaccadePolicy, dataclasses.replace(SMALL, seed=6))
    assert c.trials != a.trials


def test_trials_follow_the_protocol_and_the_corrective_rule():
    result = _run(NaiveSaccadePolicy)
    trials = result.trials
    assert len(trials) == 10 and sum(t["start"] == "home" for t in trials) >= 6
    for t in trials:
        assert t["steps"] in (1, 2)
        for cam in CAMERAS:
            e = t[cam]
            assert 0 < e["amplitude_deg"] < 20.5
            if t["steps"] == 1:  # no corrective saccade: both eyes were within 1 deg
                assert e["primary_deg"] <= 1.0 and e["corrective_deg"] == e["primary_deg"] and not e["corrected"]
            if e["corrected"]:
                assert e["primary_deg"] > 1.0
    # Targets are placed so that both eyes see them in the planned amplitude bin (per camera, as the paper).
    in_bin = [amplitude_bin(t[cam]["amplitude_deg"]) == BIN_LABELS[t["bin"]] for t in trials for cam in CAMERAS]
    assert np.mean(in_bin) >= 0.9
    assert len(result.repeatability) == 6
    # Repeats of one position share the target: the same place each time, seen from home. Where
    # the head lands at home depends on the move that brought it there (twin version 2: a servo's
    # landing short depends on where it stops and how far it came), so the first repeat, which
    # comes home from another trial, may see it from elsewhere; the repeats after it come home
    # from the same place.
    first = [r for r in result.repeatability if r["position"] == 0]
    assert np.ptp([r["left"]["amplitude_deg"] for r in first[1:]]) < 1.0
    assert len(result.predict_ms) >= 16


def test_random_actions_are_much_worse_than_a_controller():
    naive = _run(NaiveSaccadePolicy).trials
    rand = _run(RandomPolicy).trials
    mean = lambda rs: np.mean([r["left"]["primary_deg"] for r in rs])  # noqa: E731
    assert mean(rand) > 3 * mean(naive)


def test_unknown_policies_get_a_clear_error():
    with pytest.raises(
        ValueError,
        match="homography, homography-pursuit, homography-search, homography-stabilize, naive, random, ppo:PATH",
    ):
        make_policy("pid", env=None)
    with pytest.raises(ValueError, match="needs the path of a trained agent"):
        make_policy("ppo:", env=None)


def test_evaluate_command_calibrates_first_and_writes_report_table_and_plot(tmp_path, monkeypatch, capsys):
    from dijit_gym.evaluation import cli

    monkeypatch.setenv("DIJIT_GYM_CACHE", str(tmp_path / "cache"))
    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers(dest="command"))
    out = tmp_path / "eval"
    args = parser.parse_args(
        [
            "evaluate",
            "--policy",
            "homography",
            "--build-seed",
            "2",
            "--image-size",
            "320x216",
            "--trials",
            "4",
            "3",
            "--repeatability",
            "2",
            "2",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert args.func(args) == 0
    assert len(list((tmp_path / "cache" / "calibrations").glob("seed2-*_320x216_twin*.json"))) == 1
    doc = json.loads((out / "report.json").read_text())
    assert doc["policy"] == "homography" and doc["build_seed"] == 2 and doc["trials"] == 7
    for cam in ("left", "right"):
        for phase in ("primary", "corrective"):
            s = doc["eyes"][cam][phase]
            for key in REPORT_SUMMARY_KEYS:
                if key != "bins":
                    assert isinstance(s[key], float), (cam, phase, key)
            assert set(s["bins"]) == {"0-6", "6-12", "12+"}
        assert set(doc["repeatability"]["eyes"][cam]) >= {"sd_home_h_deg", "sd_landing_v_deg"}
    assert doc["calibration"]["build_id"] == doc["build_id"]
    assert "| mean error (deg) | 1.17 |" in (out / "report.md").read_text()
    assert (out / "amplitude_vs_error.png").read_bytes()[:4] == b"\x89PNG"
    assert "paper left" in capsys.readouterr().out


class _FailsAfterFirstReset(gym.Wrapper):
    """The real env, whose target placement fails on the 2nd to 4th resets with options (as the env
    does where no position fits: ValueError)."""

    def __init__(self, env):
        super().__init__(env)
        self.placements = 0

    def reset(self, **kwargs):
        if kwargs.get("options"):
            self.placements += 1
            if 1 < self.placements <= 4:
                raise ValueError("no target position fits (injected)")
        return self.env.reset(**kwargs)


def test_a_target_placed_before_a_failed_try_is_placed_again_so_the_trial_can_step():
    from dijit_gym.evaluation.protocol import place_target

    env = _FailsAfterFirstReset(gym.make("Dijit/Fixation-v3", build_seed=1))
    try:
        env.reset(seed=0)
        config = dataclasses.replace(SMALL, placement_retries=3)
        # 1 deg: placed on the first try, but outside the top bin; the three later tries fail
        _, info, used = place_target(
            env,
            "home",
            {"amplitude_deg": 1.0, "direction_deg": 0.0, "depth_m": 1.0},
            np.random.default_rng(0),
            config,
            bin_index=2,
        )
        assert env.placements == 5 and used["amplitude_deg"] == 1.0
        env.step(np.zeros(4, np.float32))  # the env was reset again with that target: it steps
    finally:
        env.close()


def test_a_target_outside_its_amplitude_bin_is_refused_before_it_is_captured():
    from dijit_gym.tasks.fixation import TargetOutsideBin

    env = gym.make("Dijit/Fixation-v3", build_seed=1, head_kwargs={"target_detector": "aruco"})
    head = env.unwrapped.head
    captures = []
    locate = head.locate_target
    head.locate_target = lambda: captures.append(1) or locate()
    try:
        env.reset(seed=0)
        captures.clear()
        target = {"amplitude_deg": 10.0, "direction_deg": 30.0, "depth_m": 1.0}
        with pytest.raises(TargetOutsideBin, match="outside 0.3-3 deg"):
            env.reset(options={"start": "home", "target": {**target, "amplitude_bin_deg": (0.3, 3.0)}})
        assert captures == []
        _, info = env.reset(options={"start": "home", "target": {**target, "amplitude_bin_deg": (6.0, 20.0)}})
        assert captures == [1] and all(6.0 <= a < 20.0 for a in info["amplitude_deg"].values())
    finally:
        env.close()


@pytest.mark.parametrize("bin_deg", [(6.0, 6.0), (-1.0, 2.0), (0.0, float("inf")), "0-6", (1.0,), {"lo": 1}])
def test_a_bad_amplitude_bin_gets_a_clear_error(bin_deg):
    env = gym.make("Dijit/Fixation-v3", build_seed=1)
    try:
        with pytest.raises(ValueError, match="amplitude_bin_deg"):
            env.reset(options={"target": {"amplitude_bin_deg": bin_deg}})
    finally:
        env.close()
