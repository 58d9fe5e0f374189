"""benchmarks/pixels_agents.py: the pixels preset's seeds and ablations trained, scored on the
protocol with their checkpoints beside the homography, summarised over seeds, and reused."""

import dataclasses
import json

import pytest

from conftest import load_benchmark

pixels_agents = load_benchmark("pixels_agents")


def test_the_config_is_the_presets_with_the_seed_checkpoints_and_changes():
    import agents

    preset = agents.preset("pixels")
    config = pixels_agents.pixels_config(2)
    assert config.agent == "pixels" and config.seed == 2 and config.eval_freq == 0
    assert config.checkpoint_freq == pixels_agents.CHECKPOINT_FREQ and config.ppo == preset.ppo
    changed = pixels_agents.pixels_config(0, {"ppo": {"batch_size": 256}, "checkpoint_freq": 0})
    assert changed.ppo.batch_size == 256 and changed.checkpoint_freq == 0
    assert dataclasses.replace(changed.ppo, batch_size=preset.ppo.batch_size) == preset.ppo
    assert config.total_timesteps == preset.total_timesteps


def test_ablations_come_in_the_labels_order_then_the_others_sorted():
    labelled = list(pixels_agents.ABLATION_LABELS)
    recorded = dict.fromkeys(["zeta", *sorted(labelled), "alpha"])  # as figures.json sorts them, and two new
    assert pixels_agents.ablation_order(recorded) == [*labelled, "alpha", "zeta"]
    assert pixels_agents.ablation_order({labelled[-1]: 1}) == [labelled[-1]]


def test_the_summary_is_over_seeds_and_against_the_homography():
    def run(left, right):
        return {
            "final": {
                "left": {"primary_mean_deg": left, "corrective_mean_deg": 0.5},
                "right": {"primary_mean_deg": right, "corrective_mean_deg": 0.7},
            }
        }

    homography = {"left": {"primary_mean_deg": 1.0}, "right": {"primary_mean_deg": 2.0}}
    out = pixels_agents.summarise({"0": run(0.6, 1.0), "1": run(0.8, 1.4)}, homography)
    assert out["left"]["primary_mean_deg"] == pytest.approx(0.7)
    assert out["left"]["below_homography"] == pytest.approx(0.3)
    assert out["right"]["below_homography"] == pytest.approx(0.4)
    assert out["right"]["primary_sd_deg"] == pytest.approx(0.282843, abs=1e-6)  # stdev of 1.0 and 1.4
    assert (out["left"]["primary_min_deg"], out["left"]["primary_max_deg"]) == (0.6, 0.8)


@pytest.mark.timeout(600)
def test_tiny_runs_are_scored_with_their_checkpoints_and_reused(tmp_path, monkeypatch):
    from agents.presets import tiny

    real = pixels_agents.pixels_config
    monkeypatch.setattr(
        pixels_agents,
        "pixels_config",
        lambda seed=0, changes=None, builds="single": dataclasses.replace(
            tiny(real(seed, changes, builds), timesteps=96), checkpoint_freq=0 if changes else 48, seed=seed
        ),
    )
    monkeypatch.setattr(pixels_agents, "HELD_OUT_BUILDS", (100,))
    monkeypatch.setattr(pixels_agents, "SEEDS", (0, 1))
    monkeypatch.setattr(pixels_agents, "TRIALS", (2, 1))
    monkeypatch.setattr(pixels_agents, "CURVE_PNG", tmp_path / "curve.png")
    result = pixels_agents.pixels_ppo(tmp_path)
    assert set(result["seeds"]) == {"0", "1"} and set(result["ablations"]) == set(pixels_agents.ABLATIONS)
    for r in result["seeds"].values():
        assert list(r["checkpoints"]) == ["48"], "the checkpoint before the end is scored, the end is the final"
        assert r["final"]["left"]["primary_mean_deg"] > 0
    assert result["ablations"]["batch_256"]["checkpoints"] == {}
    assert list(result["over_builds"]["builds"]) == ["100"]
    assert result["over_builds"]["builds"]["100"]["right"]["primary_mean_deg"] > 0
    assert result["homography"]["left"]["primary_mean_deg"] < result["summary"]["left"]["primary_mean_deg"]
    assert result["summary"]["left"]["below_homography"] < 0  # 96 steps learn nothing
    model = tmp_path / "pixels_seed1" / "model.zip"
    before = model.stat().st_mtime_ns
    again = pixels_agents.pixels_ppo(tmp_path)
    assert model.stat().st_mtime_ns == before  # the finished run is reused, not retrained
    assert json.dumps(again["seeds"]["1"]["final"]) == json.dumps(result["seeds"]["1"]["final"])
    assert (tmp_path / "curve.png").stat().st_size > 1000
