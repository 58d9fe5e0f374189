"""The protocol's detector option: the fast ground-truth projection (the default) or OpenCV ArUco
on the rendered frames, as on the real head. A trial whose target a detector lost in an eye (in
view, yet not found) is counted in that eye's `n_lost` and left out of its figures; a target that
really left the image is no loss. Losses here are real: a saturated camera, a marker cut by the
image border, never a stubbed detector."""

import json

import gymnasium as gym
import numpy as np
import pytest

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.cli import main
from dijit_gym.evaluation import ProtocolConfig, run_trials, trial_summary
from dijit_gym.head import CAMERAS, OpticalSettings

FEW = {"n_home": 3, "n_previous": 2, "repeat_positions": 0, "repeats": 0, "seed": 4}
# The liquid lens focused at its nearest, 5 cm, with targets 0.45-1.5 m away: the marker blurs
# beyond what ArUco can find. (Saturating the exposure is not enough: the marker's black stays black.)
BLINDING = OpticalSettings(focus_m=0.05)


def _env(detector: str, **kwargs):
    return gym.make(
        "Dijit/Fixation-v3", build_seed=2, corrective="if_needed", head_kwargs={"target_detector": detector}, **kwargs
    )


def _naive(env):
    from baselines.naive import NaiveSaccadePolicy

    return NaiveSaccadePolicy.from_env(env)


def test_detector_is_one_of_the_named_choices():
    assert ProtocolConfig().detector == "aruco"  # as on the real head (twin version 1 on)
    with pytest.raises(ValueError, match="detector must be one of projection, aruco, got 'bogus'"):
        ProtocolConfig(detector="bogus")


def test_projection_loses_nothing_and_keeps_the_figures_over_every_trial():
    env = _env("projection")
    try:
        records = run_trials(env, _naive(env), ProtocolConfig(**FEW, detector="projection"))
    finally:
        env.close()
    summary = trial_summary(records)
    for cam in CAMERAS:
        assert summary["eyes"][cam]["n_lost"] == 0
        assert all(r[cam]["lost"] is None for r in records)
        assert summary["eyes"][cam]["primary"]["n"] == len(records)
        mean = np.mean([r[cam]["primary_deg"] for r in records])
        assert summary["eyes"][cam]["primary"]["mean_deg"] == pytest.approx(mean, rel=1e-12)


def test_a_protocol_and_an_env_of_different_detectors_are_refused():
    env = _env("projection")
    try:
        with pytest.raises(ValueError, match="asks for the 'aruco' detector, this env's head uses 'projection'"):
            run_trials(env, _naive(env), ProtocolConfig(**FEW, detector="aruco"))
    finally:
        env.close()


def test_a_blinded_eye_loses_every_target_at_the_start_and_is_left_out(tmp_path):
    """The left camera defocused: ArUco finds nothing there, the policy cannot aim that eye (it
    holds it), each trial is lost at the start in the left eye only, and the left figures are over
    no trial while the right eye's are over all of them."""
    from dijit_gym.evaluation.evaluate import evaluate

    config = ProtocolConfig(**FEW, detector="aruco")
    report, out = evaluate(
        "naive",
        build=2,
        out_dir=tmp_path / "r",
        config=config,
        env_kwargs={"optics": {"left": BLINDING}},
        progress=False,
    )
    left, right = report["eyes"]["left"], report["eyes"]["right"]
    n = report["trials"]
    assert left["n_lost"] == n and right["n_lost"] == 0
    assert left["primary"]["n"] == 0 and left["primary"]["mean_deg"] is None  # never a made-up number
    assert right["primary"]["n"] == n and right["primary"]["mean_deg"] is not None
    for rec in report["records"]:
        assert rec["left"]["lost"] == "start" and rec["right"]["lost"] is None
        # held, not aimed: the eye's error stays its true amplitude (the target is still in view)
        assert rec["left"]["primary_deg"] == pytest.approx(rec["left"]["amplitude_deg"], abs=0.5)
    saved = json.loads((out / "report.json").read_text())
    assert saved["eyes"]["left"]["n_lost"] == n and saved["protocol"]["detector"] == "aruco"
    assert saved["detector"] == "aruco"
    table = (out / "report.md").read_text()
    assert f"| trials lost by the detector (left out above) | n/a | {n} | n/a | 0 |" in table
    assert "Target detection: aruco." in table


def _position_at_pixel(head, cam: str, u: float, v: float, depth_m: float, *, pinhole: bool = False) -> np.ndarray:
    """The world point at depth `depth_m` on the true ray of pixel (u, v) in `cam`, the lens's
    distortion undone (`pinhole=True`: ignored, for a pixel far outside the image)."""
    k = head.true_intrinsics(cam)
    rot, centre = head.camera_pose(cam)
    ray = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0]) if pinhole else k.ray([u, v])
    return centre + depth_m * rot @ (ray / ray[2])


@pytest.mark.parametrize("detector", ["projection", "aruco"])
def test_a_marker_cut_by_the_image_border_is_lost_by_aruco_only(detector):
    """The target's centre 4 px inside the left image's edge: the projection reports it, ArUco
    cannot find a marker half outside the image, and `lost_eyes` calls that a loss (the target is
    in view); a target far outside the image is no loss for either detector."""
    from dijit_gym.evaluation.protocol import lost_eyes

    env = _env(detector)
    try:
        env.reset(seed=0)
        head = env.unwrapped.head
        k = head.true_intrinsics("left")
        assert k.is_distorted  # a drawn build's lens: the ray above undoes it
        edge = _position_at_pixel(head, "left", 4.0, k.cy, 0.8)
        obs, _ = env.reset(options={"start": "home", "target": {"position": edge.tolist()}})
        seen = bool(obs["target_visible"][0] > 0.5)
        lost = lost_eyes(env, {"left": seen, "right": True})
        assert seen == (detector == "projection")
        assert lost["left"] == (detector == "aruco") and not lost["right"]
        outside = _position_at_pixel(head, "left", -300.0, k.cy, 0.8, pinhole=True)
        obs, _ = env.reset(options={"start": "home", "target": {"position": outside.tolist()}})
        assert obs["target_visible"][0] == 0
        assert lost_eyes(env, {"left": False, "right": True}) == {"left": False, "right": False}
    finally:
        env.close()


def test_lost_trials_are_left_out_of_that_eyes_statistics_only():
    """Pure statistics: an eye's figures are those of its kept trials; the other eye keeps all."""
    rng = np.random.default_rng(0)

    def eye(err, lost=None):
        return {
            "amplitude_deg": 5.0,
            "primary_deg": err,
            "primary_h_deg": err,
            "primary_v_deg": 0.0,
            "corrective_deg": err,
            "corrective_h_deg": err,
            "corrective_v_deg": 0.0,
            "corrected": False,
            "lost": lost,
        }

    errors = rng.uniform(0.2, 2.0, 8)
    records = [
        {"index": i, "start": "home", "left": eye(e, "primary" if i < 3 else None), "right": eye(e)}
        for i, e in enumerate(errors)
    ]
    records.append({"index": 8, "start": "home", "left": eye(30.0), "right": eye(30.0, "corrective")})
    summary = trial_summary(records)["eyes"]
    assert summary["left"]["n_lost"] == 3 and summary["right"]["n_lost"] == 1
    assert summary["left"]["primary"]["mean_deg"] == pytest.approx(np.mean([*errors[3:], 30.0]))
    assert summary["right"]["primary"]["mean_deg"] == pytest.approx(np.mean(errors))
    assert summary["right"]["corrective"]["n"] == 8  # both phases over the same kept trials
    old = [{**r, "left": {k: v for k, v in r["left"].items() if k != "lost"}} for r in records]
    assert trial_summary(old)["eyes"]["left"]["n_lost"] == 0  # an older report's records: none lost


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)


def test_cli_refuses_an_unknown_detector_in_one_line_before_work(tmp_path, capsys, monkeypatch):
    import dijit_gym.evaluation.evaluate as evaluate

    monkeypatch.setattr(evaluate, "make_env", lambda *a, **k: pytest.fail("an env was made for a bad --detector"))
    assert main(["evaluate", "--policy", "naive", "--detector", "bogus", "--out", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, "detector must be one of projection, aruco", "'bogus'")


def test_cli_refuses_a_detector_for_a_hardware_head(tmp_path, capsys):
    port = tmp_path / "ttyFAKE"
    port.write_text("")
    argv = ["evaluate", "--backend", "hardware", "--port", str(port), "--cameras", "twin", "--detector", "aruco"]
    assert main([*argv, "--out", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, "--detector", "hardware head")
