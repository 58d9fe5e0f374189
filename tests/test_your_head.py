"""docs/your_head.md end to end through the hardware path, with tiny budgets: `dijit emulator`
(build 3 standing in for a real head) on a real pty, calibrated with `dijit calibrate --backend
hardware --landing-approach 10`, identified with `dijit identify`, an agent trained on the
identified twin with `dijit train --build`, scored on the emulated head with `dijit evaluate --backend hardware`.
About 3 minutes (slow)."""

import json

import numpy as np
import pytest

from conftest import run_dijit, start_emulator

pytest.importorskip("stable_baselines3")
pytest.importorskip("scipy")

from dijit_gym.identify.parameters import PARAMETERS, to_vector  # noqa: E402
from dijit_gym.sim import TWIN_VERSION, BuildParams  # noqa: E402

SEED, SIZE = 3, "320x216"
TINY_PPO = ["--set", "ppo.n_steps=16", "--set", "ppo.batch_size=32", "--set", "ppo.n_epochs=1"]


def _ok(*args, timeout=600):
    result = run_dijit(*args, "--no-progress", timeout=timeout)
    assert result.returncode == 0, result.stderr
    return result


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_calibrate_identify_train_and_evaluate_an_emulated_head(tmp_path):
    proc = start_emulator(tmp_path, seconds=1100, build=str(SEED), size=(320, 216))
    try:
        port = proc.stdout.readline().strip()
        assert port, proc.stderr.read()
        link = ["--backend", "hardware", "--port", port, "--cameras", "twin", "--image-size", SIZE]
        cal, unit = tmp_path / "cal.json", tmp_path / "unit.json"
        _ok("calibrate", *link, "--step-deg", "10", "--landing-approach", "10", "--out", str(cal))
        _ok("identify", "--calibration", str(cal), "--out", str(unit))
        doc = json.loads(unit.read_text())["payload"]
        report = doc["identification"]
        assert report["calibration_build_id"].startswith(f"seed{SEED}-")  # the build the device reports
        for cam in ("left", "right"):
            assert report["rms_px"][cam] < 0.5 * report["design_rms_px"][cam]
        # every view seen twice over the link: each eye's pan and tilt servo got its landing table
        swept = {f"{cam}_{axis}" for cam in ("left", "right") for axis in ("pan", "tilt")}
        assert {t["motor"] for t in report["landing_tables"]} == swept
        # The emulated unit's true parameters: each observed one within 3.5 standard errors of the truth,
        # the camera mounts (the largest deviations) among them.
        truth = dict(zip([p.name for p in PARAMETERS], to_vector(BuildParams.from_seed(SEED))))
        observed = [p for p in report["parameters"] if p["observed"]]
        assert {f"{cam}.mount_deg.{a}" for cam in ("left", "right") for a in "xyz"} <= {p["name"] for p in observed}
        z = np.array([(p["value"] - truth[p["name"]]) / p["se"] for p in observed])
        assert np.all(np.abs(z) < 3.5), dict(zip([p["name"] for p in observed], z.round(2)))

        run = tmp_path / "run"
        train = ["train", "--agent", "features", "--build", str(unit), "--timesteps", "64", "--n-envs", "2"]
        train += ["--set", "image_size=[320,216]", "--set", "eval_freq=0", "--set", "checkpoint_freq=0", *TINY_PPO]
        _ok(*train, "--out", str(run), "--no-tensorboard")
        summary = json.loads((run / "config.json").read_text())["summary"]
        assert summary["status"] == "done" and summary["twin_version"] == TWIN_VERSION
        assert summary["build_files"][str(unit)]["build_id"] == doc["build_id"]

        out = tmp_path / "eval"
        score = ["evaluate", *link, "--policy", f"ppo:{run}", "--trials", "6", "4", "--repeatability", "0", "0"]
        _ok(*score, "--out", str(out))
        scored = json.loads((out / "report.json").read_text())
        assert scored["backend"] == "hardware" and scored["build_id"].startswith(f"seed{SEED}-")
        assert scored["trials"] == 10 and np.isfinite(scored["eyes"]["left"]["primary"]["mean_deg"])
    finally:
        proc.terminate()
        proc.wait(timeout=10)
