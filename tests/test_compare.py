"""agents.compare: reusing an earlier baseline report gives the row a fresh evaluation gives."""

import json

import pytest

from agents.compare import compare
from dijit_gym.evaluation.evaluate import evaluate
from dijit_gym.evaluation.protocol import ProtocolConfig

TRIALS = (4, 3)


@pytest.fixture(scope="module")
def naive_with_repeatability(tmp_path_factory):
    """A full-protocol evaluation (trials, then repeatability), as `dijit demo` makes before comparing."""
    config = ProtocolConfig(n_home=TRIALS[0], n_previous=TRIALS[1], repeat_positions=1, repeats=2)
    out = tmp_path_factory.mktemp("naive") / "r"
    _, folder = evaluate("naive", build=0, out_dir=out, config=config, progress=False)
    return folder


def test_reused_report_matches_a_fresh_evaluation(naive_with_repeatability, tmp_path):
    fresh = compare([], [0], tmp_path / "fresh", baselines=("naive",), trials=TRIALS)
    reused = compare(
        [], [0], tmp_path / "reused", baselines=("naive",), trials=TRIALS, reuse={"naive": naive_with_repeatability}
    )
    assert reused == fresh
    copied = json.loads((tmp_path / "reused" / "naive_0" / "report.json").read_text())
    assert copied["repeatability"], "the reused folder is the earlier one, repeatability included"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"trials": (5, 3)}, "protocol n_home"),
        ({"builds": [1]}, r"builds \[1\]"),
        ({"builds": [0, 1]}, "one build"),
        ({"baselines": ("homography",), "name": "homography"}, "policy 'naive'"),
        ({"seed": 3}, "protocol seed"),
    ],
)
def test_reuse_refuses_a_report_of_other_trials_before_any_work(naive_with_repeatability, tmp_path, kwargs, message):
    name = kwargs.pop("name", "naive")
    builds = kwargs.pop("builds", [0])
    kwargs = {"trials": TRIALS, "baselines": (name,), **kwargs}
    with pytest.raises(ValueError, match=message):
        compare([], builds, tmp_path / "c", reuse={name: naive_with_repeatability}, **kwargs)
    assert not (tmp_path / "c").exists()


def test_reuse_of_a_missing_folder_is_refused(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        compare([], [0], tmp_path / "c", baselines=("naive",), trials=TRIALS, reuse={"naive": tmp_path / "nowhere"})
