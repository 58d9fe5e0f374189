"""`dijit train --build FILE [--build-spread X]`: an agent trained on the twin of one unit (an
identified build file) or on builds drawn around it, what its config records of the file, and the
checks made before training and when it is loaded."""

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import dijit_gym  # noqa: E402
from agents import AgentConfig, AgentFileError, load_policy, preset  # noqa: E402
from agents.presets import tiny  # noqa: E402
from dijit_gym.cli import main  # noqa: E402
from dijit_gym.identify.parameters import PARAMETERS, to_vector  # noqa: E402
from dijit_gym.identify.spread import build_around  # noqa: E402
from dijit_gym.sim import BuildParams, make_build  # noqa: E402
from dijit_gym.sim.build_file import BuildFileError, save_build  # noqa: E402

OBSERVED = np.arange(len(PARAMETERS)) % 3 != 0  # a third of them "not observed by the sweep"


def _identified_file(path, build=None):
    """A build file with the report `dijit identify` writes: here every third parameter unobserved,
    the others with standard errors of a tenth of their manufacturing spread."""
    build = build or BuildParams.from_seed(5)
    values = to_vector(build)
    params = [
        {"name": p.name, "unit": p.unit, "design": v, "value": v, "se": 0.1 * p.scale, "observed": bool(o)}
        for p, v, o in zip(PARAMETERS, values, OBSERVED)
    ]
    return save_build(build, path, identification={"parameters": params})


def test_builds_around_an_identified_one_spread_its_observed_parameters_only(tmp_path):
    path = _identified_file(tmp_path / "unit.json")
    centre = to_vector(make_build(str(path)))
    scale = np.array([0.1 * p.scale for p in PARAMETERS])
    draws = np.array([to_vector(build_around(path, 2.0, [0, k])) for k in range(40)])
    assert np.array_equal(draws[:, ~OBSERVED], np.broadcast_to(centre[~OBSERVED], draws[:, ~OBSERVED].shape))
    z = (draws[:, OBSERVED] - centre[OBSERVED]) / scale[OBSERVED]
    assert 1.7 < z.std() < 2.3 and abs(z.mean()) < 0.2  # factor 2 around the identified values
    assert build_around(path, 2.0, [0, 3]) == build_around(path, 2.0, [0, 3])  # seeded
    assert build_around(path, 0.0, 7) == make_build(str(path))
    with pytest.raises(ValueError, match="must be a number >= 0"):
        build_around(path, -1.0, 0)
    bare = save_build(BuildParams.from_seed(5), tmp_path / "bare.json")
    with pytest.raises(BuildFileError, match="no identification report"):
        build_around(bare, 1.0, 0)


def test_a_servo_spread_draws_each_env_s_servos_as_a_unit_s(tmp_path):
    from dijit_gym.identify.parameters import SERVO_FIELDS

    path = _identified_file(tmp_path / "unit.json")
    geometry_only = build_around(path, 1.0, [0, 1])
    draws = [build_around(path, 1.0, [0, k], servos=True) for k in range(6)]
    units = [BuildParams.from_seed(k) for k in range(6)]
    drawn_fields = [f for f in SERVO_FIELDS if len({getattr(u, f) for u in units}) > 1]  # this twin's
    assert {"deadband_deg", "backlash_deg", "overshoot", "overshoot_cv", "track_sd_deg"} <= set(drawn_fields)
    for field in drawn_fields:  # drawn as a unit's (not the file's), differently per env
        assert len({getattr(d, field) for d in draws}) > 1, field
    assert draws[1].overshoot_cv != geometry_only.overshoot_cv
    assert np.array_equal(to_vector(draws[1]), to_vector(geometry_only))  # the same geometry draw
    assert build_around(path, 1.0, [0, 1], servos=True) == draws[1]  # seeded
    tables = [d.overshoot_scale()[0] for d in draws]  # the pan servos' factor tables differ per env
    assert not np.allclose(tables[0], tables[1])
    with pytest.raises(ValueError, match="use it with build_spread > 0"):
        AgentConfig(build_seeds=(str(path),), servo_spread=True)


def test_an_agent_trained_around_a_build_file_records_it_and_is_refused_on_another_twin(tmp_path):
    from agents.train import train

    path = _identified_file(tmp_path / "unit.json")
    identified = make_build(str(path))
    config = AgentConfig(**{**tiny(preset("features"), timesteps=32).__dict__, "build_seeds": (str(path),)})
    config = AgentConfig(**{**config.__dict__, "build_spread": 1.0})
    summary = train(config, tmp_path / "run", progress_bar=False, tensorboard=False)
    record = summary["build_files"][str(path)]
    assert record["build_id"] == identified.build_id and record["twin_version"] == dijit_gym.TWIN_VERSION
    assert record["sha256"] == json.loads(path.read_text())["sha256"]
    drawn = summary["env_build_ids"]
    assert len(set(drawn)) == 2 and identified.build_id not in drawn  # each env its own draw
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["build_seeds"] == [str(path)] and saved["build_spread"] == 1.0
    env = gym.make(dijit_gym.FIXATION_ID, build=str(path), obs_mode="features")
    try:
        policy = load_policy(tmp_path / "run", env)
        obs, _ = env.reset(seed=1)
        assert policy.predict(obs)[0].shape == (4,)
        saved["summary"]["build_files"][str(path)]["twin_version"] = dijit_gym.TWIN_VERSION + 1
        (tmp_path / "run" / "config.json").write_text(json.dumps(saved))
        with pytest.raises(AgentFileError, match="identified on twin version"):
            load_policy(tmp_path / "run", env)
    finally:
        env.close()


def _exit_code(argv) -> int:
    """`dijit ARGV`'s exit code, whether argparse (SystemExit) or the command refused it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--build", "{tmp}/missing.json"], "no build file at"),
        (["--build", "{tmp}/unit.txt"], "--build takes a build file (.json"),
        (["--build", "{tmp}/bare.json", "--build-spread", "1"], "no identification report"),
        (["--build-seeds", "3", "--build-spread", "1"], "every build must be a build file"),
        (["--build", "{tmp}/bare.json", "--build-spread", "-1"], "must be a number >= 0"),
        (["--build", "{tmp}/bare.json", "--servo-spread"], "use it with build_spread > 0"),
        (["--build", "{tmp}/bare.json", "--build-seeds", "3"], "not allowed with argument"),
    ],
)
def test_bad_build_files_are_refused_in_one_line_before_training(tmp_path, capsys, args, needle):
    save_build(BuildParams.from_seed(5), tmp_path / "bare.json")
    args = [a.format(tmp=tmp_path) for a in args]
    assert _exit_code(["train", *args, "--timesteps", "32", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert needle in err[-1], err
    assert not (tmp_path / "run").exists() and not (tmp_path / "run.partial").exists()
