"""The paper's statistics on hand-made records, the report's fields, the table and the plot."""

import json

import numpy as np
import pytest

from conftest import REPORT_SUMMARY_KEYS
from dijit_gym.envs.targets import amplitude_bin
from dijit_gym.evaluation.plots import save_amplitude_error_plot
from dijit_gym.evaluation.protocol import ProtocolConfig, bin_counts, plan_trials
from dijit_gym.evaluation.report import build_report, load_report, markdown_table, write_json
from dijit_gym.evaluation.stats import error_summary, repeatability_summary, trial_summary


def record(i, amp, primary, corrective=None, start="home"):
    """Both eyes alike; h = 0.8 x error, v = 0.6 x error (a 3-4-5 triangle)."""
    corrective = primary if corrective is None else corrective
    eye = {
        "amplitude_deg": amp,
        "primary_deg": primary,
        "primary_h_deg": 0.8 * primary,
        "primary_v_deg": 0.6 * primary,
        "corrective_deg": corrective,
        "corrective_h_deg": 0.8 * corrective,
        "corrective_v_deg": 0.6 * corrective,
        "corrected": corrective != primary,
    }
    return {
        "index": i,
        "start": start,
        "steps": 2 if corrective != primary else 1,
        "left": eye,
        "right": dict(eye),
    }


@pytest.fixture()
def records():
    amps = [1.0, 3.0, 5.9, 6.0, 9.0, 12.0, 18.0]
    prim = [0.5, 0.9, 1.5, 2.5, 1.0, 3.0, 0.2]
    corr = [0.5, 0.9, 0.7, 1.2, 1.0, 0.4, 0.2]
    return [
        record(i, a, p, c, "home" if i % 2 == 0 else "previous")
        for i, (a, p, c) in enumerate(zip(amps, prim, corr, strict=True))
    ]


def test_bins_follow_the_paper():
    assert [amplitude_bin(a) for a in (0.0, 5.99, 6.0, 11.99, 12.0, 19.1)] == [
        "0-6",
        "0-6",
        "6-12",
        "6-12",
        "12+",
        "12+",
    ]


def test_error_summary_numbers(records):
    s = trial_summary(records)
    assert s["trials"] == 7 and s["starts"] == {"home": 4, "previous": 3}
    left = s["eyes"]["left"]
    prim = np.array([0.5, 0.9, 1.5, 2.5, 1.0, 3.0, 0.2])
    p = left["primary"]
    assert p["mean_deg"] == pytest.approx(prim.mean())
    assert p["std_deg"] == pytest.approx(prim.std(ddof=1))
    assert p["median_deg"] == pytest.approx(1.0)
    assert p["mean_h_deg"] == pytest.approx(0.8 * prim.mean()) and p["median_v_deg"] == pytest.approx(0.6)
    assert p["frac_lt_1"] == pytest.approx(3 / 7)  # 1.0 is not below 1
    assert p["frac_lt_2"] == pytest.approx(5 / 7)
    assert p["bins"]["0-6"] == {"n": 3, "mean_deg": pytest.approx((0.5 + 0.9 + 1.5) / 3)}
    assert p["bins"]["6-12"]["mean_deg"] == pytest.approx(1.75) and p["bins"]["12+"]["n"] == 2
    c = left["corrective"]
    assert c["mean_deg"] == pytest.approx(np.mean([0.5, 0.9, 0.7, 1.2, 1.0, 0.4, 0.2]))
    assert c["mean_deg"] < p["mean_deg"]
    assert left["frac_corrected"] == pytest.approx(3 / 7)
    assert left["amplitude"]["max_deg"] == 18.0


def test_an_empty_bin_is_none_not_nan():
    s = error_summary([1.0, 2.0], [1, 1], [0, 0], [1.0, 2.0])
    assert s["bins"]["12+"] == {"n": 0, "mean_deg": None}
    assert error_summary([1.0], [1.0], [0.0], [3.0])["std_deg"] is None


def test_repeatability_sds_are_per_position_then_averaged():
    recs = []
    for p, (home_h, spread) in enumerate([(2.0, 0.1), (5.0, 0.3)]):
        for r in range(4):
            sign = 1 if r % 2 else -1
            eye = {
                "amplitude_deg": 10.0 + p,
                "error_deg": 1.0,
                "home_h_deg": home_h + sign * spread,
                "home_v_deg": 0.5,
                "error_h_deg": sign * 2 * spread,
                "error_v_deg": np.nan if r == 0 else 0.1,
            }
            recs.append({"position": p, "repeat": r, "left": eye, "right": eye})
    rep = repeatability_summary(recs)
    assert rep["positions"] == 2 and rep["repeats"] == 4
    left = rep["eyes"]["left"]
    sd = lambda s: np.std([-s, s, -s, s], ddof=1)  # noqa: E731
    assert left["sd_home_h_deg"] == pytest.approx((sd(0.1) + sd(0.3)) / 2)
    assert left["sd_home_v_deg"] == pytest.approx(0.0)
    assert left["sd_landing_h_deg"] == pytest.approx((sd(0.2) + sd(0.6)) / 2)
    assert left["sd_landing_v_deg"] == pytest.approx(0.0)  # the NaN (target not seen) is left out
    assert left["mean_amplitude_deg"] == pytest.approx(10.5)


def test_protocol_plan_matches_the_paper():
    assert bin_counts(175, (0.58, 0.27, 0.15)) == [102, 47, 26]
    plan = plan_trials(ProtocolConfig())
    assert len(plan) == 175 and plan[0]["start"] == "home"
    assert sum(p["start"] == "home" for p in plan) == 91
    assert [sum(p["bin"] == b for p in plan) for b in range(3)] == [102, 47, 26]
    for p in plan:
        lo, hi = ProtocolConfig().bins_deg[p["bin"]]
        assert lo <= p["amplitude_deg"] <= hi
    assert plan == plan_trials(ProtocolConfig()) and plan != plan_trials(ProtocolConfig(seed=1))


def test_report_json_has_the_issue_fields_and_is_strict_json(tmp_path, records):
    report = build_report(
        policy="naive",
        build_seed=3,
        build_id="seed3-x",
        trials=records,
        repeatability=[],
        protocol={"seed": 0},
        predict_ms=[0.1, 0.3, 0.2],
    )
    path = write_json(report, tmp_path / "report.json")
    doc = json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert load_report(path)["policy"] == "naive"
    for key in ("policy", "build_seed", "trials", "eyes", "repeatability"):
        assert key in doc
    for cam in ("left", "right"):
        for phase in ("primary", "corrective"):
            summary = doc["eyes"][cam][phase]
            assert all(k in summary for k in REPORT_SUMMARY_KEYS)
            assert set(summary["bins"]) == {"0-6", "6-12", "12+"}
    assert doc["timing"]["predict_median_ms"] == pytest.approx(0.2)
    table = markdown_table(doc)
    assert "| mean error (deg) | 1.17 |" in table and "| 0.93 |" in table  # the paper's, beside ours
    assert f"{doc['eyes']['left']['primary']['mean_deg']:.2f}" in table
    png = save_amplitude_error_plot(records, tmp_path / "fig.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


def test_the_amplitude_plot_draws_the_paper_s_bin_means_beside_the_run_s():
    from dijit_gym.evaluation.plots import amplitude_error_figure
    from dijit_gym.evaluation.report import PAPER

    rng = np.random.default_rng(0)
    records = []
    for amp in rng.uniform(0.5, 18.0, 60):
        eye = {"amplitude_deg": amp, "primary_deg": 0.1 * amp, "corrective_deg": 0.05 * amp, "corrected": amp > 10}
        records.append({"left": dict(eye), "right": {**eye, "lost": "start"} if amp > 15 else dict(eye)})
    fig = amplitude_error_figure(records)
    try:
        for ax, cam in zip(fig.axes, ("left", "right"), strict=True):
            lines = {line.get_label(): line for line in ax.get_lines()}
            paper = PAPER["eyes"][cam]["primary"]["bins"]
            assert list(lines["paper, real head"].get_ydata()) == [paper[b] for b in ("0-6", "6-12", "12+")]
            ours = lines["mean per bin"].get_ydata()
            kept = [r[cam] for r in records if not r[cam].get("lost") and r[cam]["amplitude_deg"] >= 12]
            assert ours[-1] == pytest.approx(np.mean([e["primary_deg"] for e in kept]))  # lost trials left out
            shown = [r[cam] for r in records if not r[cam].get("lost")]
            assert len(ax.collections[0].get_offsets()) == len(shown)  # nor drawn,
            lost = len(records) - len(shown)
            mean = np.mean([e["primary_deg"] for e in shown])
            assert f"mean {mean:.2f} deg" in ax.get_title() and (f"{lost} lost left out" in ax.get_title()) == (
                lost > 0
            )
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
