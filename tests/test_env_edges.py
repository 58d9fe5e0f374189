"""DijitEnv at its edges: the Box's bounds, bad kwargs, options and actions, closed envs, ended
episodes and copies. Each error is one clear line naming what is allowed, raised before any work."""

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dijit_gym  # noqa: F401  (registers the ids)
from dijit_gym.envs import dijit_env
from dijit_gym.envs.actions import MotorActionMapping
from dijit_gym.envs.dijit_env import DijitEnv
from dijit_gym.envs.observations import optics_from_action
from dijit_gym.head import MOTOR_HI, MOTOR_LO, OpticalSettings

SMALL = {"image_size": (64, 48), "obs_image_size": (32, 24)}
OPTICS_RANGES = (
    OpticalSettings.FOCUS_RANGE,
    OpticalSettings.EXPOSURE_RANGE,
    OpticalSettings.GAIN_RANGE,
    *[OpticalSettings.WB_RANGE] * 3,
)


@pytest.fixture(scope="module")
def fixation():
    e = DijitEnv(build=1)
    yield e
    e.close()


@pytest.fixture(scope="module")
def head_env():
    e = gym.make("Dijit/Head-v3", **SMALL)
    e.reset(seed=0)
    yield e
    e.close()


@pytest.fixture
def no_head(monkeypatch):
    """Building the head is the env's long work: bad arguments must be refused before it."""

    def refuse(*args, **kwargs):
        raise AssertionError("the env started building its head before checking its arguments")

    monkeypatch.setattr(dijit_env, "_open_head", refuse)


# ---- the Box's bounds -----------------------------------------------------------------------
@pytest.mark.parametrize("bound", [-1.0, 1.0])
@pytest.mark.parametrize("channel", range(6))
def test_every_optics_channel_reaches_exactly_the_end_of_its_range(head_env, bound, channel):
    optics = np.zeros((2, 6), np.float32)
    optics[:, channel] = bound
    head_env.step({"motors": np.zeros(9, np.float32), "optics": optics})
    lo, hi = OPTICS_RANGES[channel]
    for cam in ("left", "right"):
        assert head_env.unwrapped.head.optics(cam).as_array()[channel] == (hi if bound > 0 else lo)


@pytest.mark.parametrize("bound", [-1.0, 1.0])
def test_an_action_at_a_corner_of_the_box_is_accepted(head_env, bound):
    action = {"motors": np.full(9, bound, np.float32), "optics": np.full((2, 6), bound, np.float32)}
    assert head_env.action_space.contains(action)
    _, _, _, _, info = head_env.step(action)
    assert not info["action_clipped"]
    assert np.array_equal(info["motor_values"], MOTOR_HI if bound > 0 else MOTOR_LO)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0, width=32), min_size=6, max_size=6))
def test_optics_from_any_action_in_the_box_are_valid_settings(row):
    values = optics_from_action(np.array(row, np.float64)).as_array()
    for value, (lo, hi) in zip(values, OPTICS_RANGES):
        assert lo <= value <= hi


# ---- kwargs ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs,error,match",
    [
        ({"max_delta_deg": math.inf}, ValueError, r"max_delta_deg must be a number in \(0, 270\]"),
        ({"max_delta_deg": math.nan}, ValueError, "max_delta_deg must be"),
        ({"max_delta_deg": -5.0}, ValueError, "max_delta_deg must be"),
        ({"max_delta_deg": 0}, ValueError, "max_delta_deg must be"),
        ({"max_delta_deg": 1e300}, ValueError, "max_delta_deg must be"),
        ({"max_delta_deg": "30"}, TypeError, "max_delta_deg must be"),
        ({"max_delta_deg": None}, TypeError, "max_delta_deg must be"),
        ({"max_delta_deg": True}, TypeError, "max_delta_deg must be"),
        ({"optics": "bright"}, TypeError, "optics must be an OpticalSettings or a {camera: OpticalSettings}"),
        ({"optics": {"left": 3}}, TypeError, r"optics\['left'\] must be an OpticalSettings"),
        ({"optics": {"middle": OpticalSettings()}}, ValueError, "camera must be one of"),
        ({"obs_image_size": (-5, 84)}, ValueError, r"obs_image_size must be integers .* 16x16 \.\. 1280x960"),
        ({"obs_image_size": (84,)}, ValueError, "obs_image_size must be"),
        ({"obs_image_size": "84"}, ValueError, "obs_image_size must be"),
        ({"image_size": (2000, 432)}, ValueError, "image_size must be"),
        ({"target_depth_m": (0.6, 1e9)}, ValueError, r"target_depth_m must be a number in \[0.2, 10\]"),
        ({"target_depth_m": (0.1, 2.0)}, ValueError, "target_depth_m must be"),
        ({"target_depth_m": (2.0, 1.0)}, ValueError, "near <= far"),
        ({"target_depth_m": (0.6, math.nan)}, ValueError, "target_depth_m must be"),
        ({"target_depth_m": 5}, TypeError, "target_depth_m must be"),
        ({"start_home_prob": "half"}, TypeError, r"start_home_prob must be a number in \[0, 1\]"),
        ({"start_home_prob": math.nan}, ValueError, "start_home_prob must be"),
        ({"corrective_threshold_deg": math.inf}, ValueError, "corrective_threshold_deg must be a finite number >= 0"),
        ({"corrective_threshold_deg": -1}, ValueError, "corrective_threshold_deg must be"),
        ({"lost_target_error_deg": 0}, ValueError, "lost_target_error_deg must be a finite number > 0"),
        ({"target_wait_s": math.inf}, ValueError, "target_wait_s must be"),
        ({"settle_max_ticks": 2.5}, ValueError, "settle_max_ticks must be an integer >= 2"),
        ({"neck": "yes"}, TypeError, "neck must be True or False"),
        ({"head_kwargs": [("seed", 1)]}, TypeError, "head_kwargs must be a dict"),
        ({"hardware_kwargs": "fast"}, TypeError, "hardware_kwargs must be a dict"),
        ({"task": ["fixation"]}, ValueError, "task must be one of"),
    ],
)
def test_bad_kwargs_are_refused_before_the_head_is_built(no_head, kwargs, error, match):
    with pytest.raises(error, match=match):
        DijitEnv(**kwargs)


def test_a_nan_or_infinite_target_never_reaches_the_motors():
    mapping = MotorActionMapping((0, 1, 3, 4), "relative", 30.0)
    current = np.zeros(9, np.int64)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="non-finite motor targets"):
            mapping.to_motor_values(np.array([bad, 0.0, 0.0, 0.0]), current)


def test_the_widest_relative_step_is_clipped_to_the_limits_not_wrapped():
    mapping = MotorActionMapping(tuple(range(9)), "relative", 270.0)
    values = mapping.to_motor_values(np.ones(9), np.zeros(9, np.int64))
    assert np.array_equal(values, MOTOR_HI)
    values = mapping.to_motor_values(-np.ones(9), np.zeros(9, np.int64))
    assert np.array_equal(values, MOTOR_LO)


# ---- reset options --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "options,error,match",
    [
        ([1, 2], TypeError, "reset options must be a dict with keys 'start', 'target'"),
        ("home", TypeError, "reset options must be a dict"),
        ({"target": 5}, TypeError, "reset option 'target' must be a dict"),
        ({"target": {"amplitude_deg": "x"}}, TypeError, r"target amplitude_deg must be a number in \[0, 30\]"),
        ({"target": {"amplitude_deg": math.nan}}, ValueError, "target amplitude_deg must be"),
        ({"target": {"amplitude_deg": 31}}, ValueError, "target amplitude_deg must be"),
        ({"target": {"amplitude_deg": -1}}, ValueError, "target amplitude_deg must be"),
        ({"target": {"direction_deg": math.inf}}, ValueError, "target direction_deg must be a finite number"),
        ({"target": {"depth_m": 1e9}}, ValueError, r"target depth_m must be a number in \[0.2, 10\]"),
        ({"target": {"depth_m": 0.05}}, ValueError, "target depth_m must be"),
        ({"target": {"depth_m": 1 + 2j}}, TypeError, "target depth_m must be"),
        ({"target": {"position": (1.0, 2.0)}}, ValueError, "target position must be 3 finite numbers"),
        ({"target": {"position": (1.0, math.nan, 0.0)}}, ValueError, "target position must be"),
        ({"target": {"position": "abc"}}, ValueError, "target position must be"),
        ({"target": {"position": (1.0, 0.0, 0.4), "depth_m": 1.0}}, ValueError, "'position' takes no other keys"),
        ({"target": {"size": 3}}, ValueError, "unknown target keys"),
        ({"start": 3}, ValueError, "start must be one of"),
        ({7: "home"}, ValueError, "unknown reset options"),
    ],
)
def test_bad_reset_options_are_refused_before_the_reset_changes_anything(fixation, options, error, match):
    fixation.reset(seed=1)
    rng_state = fixation.np_random.bit_generator.state
    tick = fixation.head.state.tick
    with pytest.raises(error, match=match):
        fixation.reset(seed=99, options=options)
    assert fixation.np_random.bit_generator.state == rng_state  # not even reseeded
    assert fixation.head.state.tick == tick
    fixation.step(np.zeros(4, np.float32))  # the episode goes on


@pytest.mark.parametrize("depth", [0.3, 10.0])
def test_depths_at_the_documented_range_are_accepted(fixation, depth):
    fixation.reset(seed=2, options={"start": "home", "target": {"amplitude_deg": 3.0, "depth_m": depth}})
    eyes = fixation.head.scene.eye_midpoint
    assert np.linalg.norm(fixation.head.scene.target_position - eyes) == pytest.approx(depth, rel=0.02)


def test_target_options_on_the_free_head_are_refused(head_env):
    with pytest.raises(ValueError, match="reset option 'target' is not for task='none'"):
        head_env.reset(options={"target": {"amplitude_deg": 5.0}})


# ---- actions --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "action,match",
    [
        (np.array([0.5 + 0.5j, 0, 0, 0]), "real numbers of shape"),
        (np.array([True, False, False, True]), "real numbers of shape"),
        (np.array([0.1, 0.2, 0.3, 0.4], dtype=object), "real numbers of shape"),
        ([[0.1, 0.2], [0.3]], "real numbers of shape"),
        (np.zeros((1, 4), np.float32), "shape"),
        (np.array([0.0, math.nan, 0.0, 0.0]), "finite"),
        (np.array([0.0, 0.0, -math.inf, 0.0]), "finite"),
    ],
)
def test_non_real_misshapen_or_non_finite_actions_never_move_the_head(fixation, action, match):
    fixation.reset(seed=0)
    tick, command = fixation.head.state.tick, fixation.head.state.motor_command.copy()
    with pytest.raises(ValueError, match=match):
        fixation.step(action)
    assert fixation.head.state.tick == tick
    assert np.array_equal(fixation.head.state.motor_command, command)
    fixation.step(np.zeros(4, np.float32))


@pytest.mark.parametrize(
    "part,value",
    [
        ("optics", np.full((2, 6), 0.5 + 0j)),
        ("optics", np.full((2, 6), math.nan)),
        ("motors", np.full(9, math.inf)),
        ("motors", np.zeros(8)),
    ],
)
def test_bad_head_env_actions_are_refused(head_env, part, value):
    action = {"motors": np.zeros(9, np.float32), "optics": np.zeros((2, 6), np.float32), part: value}
    tick = head_env.unwrapped.head.state.tick
    with pytest.raises(ValueError, match="real numbers|shape|finite") as caught:
        head_env.step(action)
    assert "\n" not in str(caught.value)  # one line, even for a (2, 6) array
    assert head_env.unwrapped.head.state.tick == tick


# ---- episode ends, close, copies ------------------------------------------------------------
@pytest.mark.parametrize("corrective,steps", [("never", 1), ("always", 2), ("if_needed", None)])
def test_a_step_after_termination_asks_for_reset(corrective, steps):
    e = gym.make("Dijit/Fixation-v3", corrective=corrective, build="nominal").unwrapped  # no TimeLimit
    e.reset(seed=4)
    n, terminated = 0, False
    while not terminated:
        _, _, terminated, _, _ = e.step(np.zeros(4, np.float32))
        n += 1
    assert steps is None or n == steps
    tick = e.head.state.tick
    with pytest.raises(RuntimeError, match=r"episode has ended.*call reset\(\)") as caught:
        e.step(np.zeros(4, np.float32))
    assert type(caught.value).__name__ == "ResetNeededError"
    assert e.head.state.tick == tick
    e.reset()
    e.step(np.zeros(4, np.float32))
    e.close()


def test_a_step_after_a_failed_reset_asks_for_reset(fixation):
    fixation.reset(seed=0)
    with pytest.raises(ValueError, match="no target position"):  # 30 deg from home leaves the target region
        fixation.reset(options={"start": "home", "target": {"amplitude_deg": 30.0, "direction_deg": 0.0}})
    with pytest.raises(RuntimeError, match=r"reset\(\) failed"):
        fixation.step(np.zeros(4, np.float32))
    fixation.reset()
    fixation.step(np.zeros(4, np.float32))


def test_frame_control_never_terminates_and_its_time_limit_truncates():
    e = gym.make("Dijit/FixationFrames-v3", build="nominal")
    e.reset(seed=0)
    ends = [e.step(np.zeros(4, np.float32))[2:4] for _ in range(60)]
    assert ends[-1] == (False, True) and all(end == (False, False) for end in ends[:-1])
    e.close()


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_a_closed_env_raises_a_named_error_and_closes_twice(render_mode):
    e = DijitEnv(build="nominal", render_mode=render_mode, **SMALL)
    e.reset(seed=0)
    e.close()
    calls = {
        "step": lambda: e.step(np.zeros(4, np.float32)),
        "reset": lambda: e.reset(seed=0),
        "render": e.render,
        "motor_values_to_action": lambda: e.motor_values_to_action(np.zeros(9)),
    }
    for name, call in calls.items():
        with pytest.raises(RuntimeError, match="was closed") as caught:
            call()
        assert type(caught.value).__name__ == "EnvClosedError", name
    e.close()


@pytest.mark.parametrize("how", [copy.deepcopy, copy.copy, pickle.dumps])
def test_copying_an_env_is_refused_saying_what_to_do_instead(fixation, how):
    fixation.reset(seed=0)
    with pytest.raises(TypeError, match="cannot be copied or pickled.*gym.make"):
        how(fixation)
    with pytest.raises(TypeError, match="cannot be copied or pickled"):
        how(fixation.head)
    fixation.step(np.zeros(4, np.float32))  # still usable


def test_copying_a_wrapped_env_is_refused_too():
    e = gym.make("Dijit/Fixation-v3", build="nominal")
    with pytest.raises(TypeError, match="cannot be copied or pickled"):
        copy.deepcopy(e)
    e.close()


# ---- anything at all: only the documented errors escape ---------------------------------------
_junk = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.complex_numbers()
    | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=12), inner, max_size=4),
    max_leaves=12,
)
_option_like = st.dictionaries(
    st.sampled_from(["start", "target", "other"]),
    st.one_of(
        _junk,
        st.sampled_from(["home", "previous"]),
        st.dictionaries(st.sampled_from(["amplitude_deg", "direction_deg", "depth_m", "position", "x"]), _junk),
    ),
)


@settings(max_examples=200, deadline=None)
@given(st.one_of(_junk, _option_like))
def test_reset_options_of_any_shape_raise_only_value_or_type_errors(options):
    from dijit_gym.envs.validation import check_reset_options

    try:
        checked = check_reset_options(options)
    except (ValueError, TypeError) as exc:
        assert "\n" not in str(exc)
        return
    target = checked.get("target") or {}
    for key, (lo, hi) in {"amplitude_deg": (0, 30), "depth_m": (0.2, 10)}.items():
        assert key not in target or lo <= target[key] <= hi
    assert "position" not in target or np.all(np.isfinite(target["position"]))


@settings(max_examples=200, deadline=None)
@given(_junk)
def test_actions_of_any_shape_raise_only_value_errors_or_come_back_in_the_box(action):
    from gymnasium import spaces

    from dijit_gym.envs.validation import check_box_action

    space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    try:
        arr, _ = check_box_action(action, space)
    except ValueError as exc:
        assert "\n" not in str(exc)
        return
    assert arr.shape == (2,) and arr.dtype == np.float64 and np.all((-1 <= arr) & (arr <= 1))


def test_the_docstring_states_the_ranges_the_code_enforces():
    from dijit_gym.envs.actions import MAX_DELTA_LIMIT_DEG
    from dijit_gym.envs.targets import AMPLITUDE_RANGE_DEG, DEPTH_RANGE_M

    doc = " ".join(dijit_env.__doc__.split())  # line breaks do not matter
    assert f"in (0, {MAX_DELTA_LIMIT_DEG:g}] deg" in doc
    assert f"`amplitude_deg` in [{AMPLITUDE_RANGE_DEG[0]:g}, {AMPLITUDE_RANGE_DEG[1]:g}]" in doc
    assert f"`depth_m` in [{DEPTH_RANGE_M[0]:g}, {DEPTH_RANGE_M[1]:g}] m" in doc
    assert f"within {DEPTH_RANGE_M[0]:g}..{DEPTH_RANGE_M[1]:g} m" in doc
    for name in ("ResetNeededError", "EnvClosedError"):
        assert issubclass(getattr(dijit_env, name), RuntimeError) and f"`{name}`" in doc
