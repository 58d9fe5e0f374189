"""Bad paths and bad files on the `dijit` command line: one line on stderr, exit code 2, found before
the work starts (a guard makes the work itself fail the test if it runs)."""

import json

import pytest

from dijit_gym.cli import main

# A folder nobody can create files in, root included (a real kernel refusal, not a mock).
UNWRITABLE = "/proc/dijit-gym-test"
UNREADABLE = "/proc/self/mem"  # a regular file whose read fails with EIO


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("dijit ") and ": error: " in err, err
    for needle in needles:
        assert str(needle) in err, (needle, err)
    return err


@pytest.fixture
def no_calibration(monkeypatch):
    """Running a calibration fails the test: the error must come before it."""
    import baselines.homography.calibration as calibration

    def refuse(*args, **kwargs):
        raise AssertionError("the calibration ran before the bad path was found")

    monkeypatch.setattr(calibration, "calibrate", refuse)


@pytest.fixture
def no_protocol(monkeypatch):
    import dijit_gym.evaluation.evaluate as evaluate

    def refuse(*args, **kwargs):
        raise AssertionError("the protocol ran before the bad path was found")

    monkeypatch.setattr(evaluate, "run_protocol", refuse)


@pytest.mark.parametrize(
    "out, needle",
    [
        (f"{UNWRITABLE}/cal.json", "cannot write"),  # a read-only place
        ("{tmp}/afile/cal.json", "is a file, not a folder"),  # a file where a folder is expected
        ("{tmp}/adir", "is a folder"),  # a folder where a file is expected
    ],
)
def test_calibrate_out_is_checked_before_calibrating(tmp_path, capsys, no_calibration, out, needle):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    out = out.format(tmp=tmp_path)
    assert main(["calibrate", "--build", "nominal", "--out", out, "--no-progress"]) == 2
    _one_line_error(capsys, out, needle)


@pytest.mark.parametrize("kind", ["file", "unwritable", "foreign folder"])
def test_evaluate_out_is_checked_before_the_protocol(tmp_path, capsys, no_protocol, kind):
    if kind == "file":
        out = tmp_path / "report"
        out.write_text("not a folder")
    elif kind == "unwritable":
        out = f"{UNWRITABLE}/report"
    else:  # a folder of the user's own files is never replaced by a report
        out = tmp_path / "mine"
        out.mkdir()
        (out / "notes.txt").write_text("keep me")
    assert main(["evaluate", "--policy", "naive", "--out", str(out), "--no-progress"]) == 2
    _one_line_error(capsys, out)
    if kind == "foreign folder":
        assert (out / "notes.txt").read_text() == "keep me"


def test_a_calibration_path_that_is_a_folder_is_refused_before_calibrating(tmp_path, capsys, no_calibration):
    folder = tmp_path / "cal"
    folder.mkdir()
    args = ["evaluate", "--policy", "homography", "--calibration", str(folder), "--out", str(tmp_path / "e")]
    assert main([*args, "--no-progress"]) == 2
    _one_line_error(capsys, folder)


def test_an_unreadable_calibration_is_one_line_naming_it(tmp_path, capsys, no_calibration):
    args = ["evaluate", "--policy", "homography", "--calibration", UNREADABLE, "--out", str(tmp_path / "e")]
    assert main([*args, "--no-progress"]) == 2
    _one_line_error(capsys, UNREADABLE, "cannot be read")


@pytest.mark.parametrize("name", ["noext", "eyes.txt", "eyes"])
def test_render_needs_a_known_image_extension(tmp_path, capsys, name):
    out = tmp_path / name
    assert main(["render", "--out", str(out), "--size", "64", "48"]) == 2
    _one_line_error(capsys, out, ".png")
    assert not out.exists()


def test_render_writes_the_extension_it_was_given(tmp_path, capsys):
    out = tmp_path / "eyes.jpg"
    assert main(["render", "--out", str(out), "--size", "64", "48"]) == 0
    assert out.read_bytes()[:2] == b"\xff\xd8"  # a JPEG, not a PNG under another name


def test_train_with_a_bogus_device_creates_nothing(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "run"
    assert main(["train", "--device", "bogus", "--out", str(out), "--timesteps", "64", "--no-progress"]) == 2
    _one_line_error(capsys, "bogus")
    assert list(tmp_path.iterdir()) == []  # no run folder, no half-made config.json


def _agent_config(tmp_path, **changes) -> "object":
    from agents import AgentConfig

    data = {**AgentConfig().to_dict(), "summary": {"status": "done"}, **changes}
    path = tmp_path / "config.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"ppo": "nope"}, "ppo"),
        ({"n_envs": "4"}, "n_envs"),
        ({"image_size": [640]}, "image_size"),
        ({"env_kwargs": [1, 2]}, "env_kwargs"),
        ({"eval_build": 2.5}, "eval_build"),
        ({"summary": "done"}, "summary"),
    ],
)
def test_config_fields_of_the_wrong_type_are_refused_naming_file_and_field(tmp_path, changes, field):
    from agents.config import read_config_file

    path = _agent_config(tmp_path, **changes)
    with pytest.raises(ValueError) as exc:
        read_config_file(path)
    assert str(path) in str(exc.value) and field in str(exc.value)


def test_nested_ppo_fields_are_checked_too(tmp_path):
    from agents import AgentConfig
    from agents.config import read_config_file

    ppo = {**AgentConfig().to_dict()["ppo"], "learning_rate": "fast"}
    with pytest.raises(ValueError, match="learning_rate"):
        read_config_file(_agent_config(tmp_path, ppo=ppo))


def test_a_config_that_is_not_utf8_names_the_file(tmp_path):
    from agents.config import read_config_file

    path = _agent_config(tmp_path)
    path.write_bytes(b"\xff" + path.read_bytes())
    with pytest.raises(ValueError) as exc:
        read_config_file(path)
    assert str(path) in str(exc.value)


def test_evaluating_an_agent_with_a_bad_config_is_one_line(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    import zipfile

    path = _agent_config(tmp_path, ppo="nope")
    with zipfile.ZipFile(tmp_path / "model.zip", "w") as z:
        z.writestr("data", "{}")
    assert main(["evaluate", "--policy", f"ppo:{tmp_path}", "--out", str(tmp_path / "e"), "--no-progress"]) == 2
    _one_line_error(capsys, path, "ppo")


def test_os_errors_name_their_path():
    from dijit_gym.cli import error_line

    assert error_line(PermissionError(13, "Permission denied", "/some/where")) == "/some/where: Permission denied"
    assert error_line(ValueError("two\nlines")) == "two lines"


@pytest.mark.parametrize("content", [b"\xff{}", b"[1, 2]"])
def test_a_damaged_report_is_refused_naming_it(tmp_path, content):
    from dijit_gym.evaluation.report import load_report

    path = tmp_path / "report.json"
    path.write_bytes(content)
    with pytest.raises(ValueError) as exc:
        load_report(path)
    assert str(path) in str(exc.value)


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "soon"])
def test_calibrate_board_wait_is_checked_by_the_parser(value, capsys):
    """--board-wait-s (how long a head without simulation access waits for the board) is refused
    before any head is built."""
    with pytest.raises(SystemExit) as exit_info:
        main(["calibrate", "--board-wait-s", value])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--board-wait-s" in err and "seconds > 0" in err
