"""The servo and linkage effects that make landing errors depend on the move (BuildParams' preload,
overtravel, overshoot, track_sd_deg, breakaway_deg): drawn per seeded build within their ranges
(twin version 1), none on the nominal build, and each doing what it claims on one servo."""

import dataclasses
import hashlib

import numpy as np
import pytest

from conftest import motor_vector, numpy_cpu_features
from dijit_gym.head import MOTOR_HI, MOTOR_HOME, MOTOR_INDEX, MOTOR_LO, MOTORS, N_MOTORS
from dijit_gym.sim import BuildParams, SimHead
from dijit_gym.sim.build import LOAD_EFFECT_RANGES, OVERSHOOT_FACTOR_MAX, OVERSHOOT_KNOT_DEG, motor_kind, per_motor
from dijit_gym.sim.servo import TRACK_GRID_DEG
from dijit_gym.sim.tick_loop import c_kernel_available

LEFT_PAN, LEFT_TILT = MOTOR_INDEX["left_pan"], MOTOR_INDEX["left_tilt"]
# The nominal build is the same unit in every twin version: made on the commit before these
# effects existed (twin version 0) with `BuildParams.nominal().build_id` and, with both tick loops,
# `_rollout_digest(...)` (commit a1c4d37, MuJoCo wheel of the project's venv, x86-64).
NOMINAL_ID = "nominal-416cbb4d22"
# The second: the same code on a CPU without AVX-512 (X86_V3: tests/test_env_digests.py, RECORDED).
NOMINAL_ROLLOUT_DIGESTS = ("481470ad01d25142", "8515f1834e9d2def")


def _rollout_digest(tick_loop: str) -> str:
    h = hashlib.sha256()
    head = SimHead("nominal", seed=5, tick_loop=tick_loop)
    rng = np.random.default_rng(3)
    for i in range(8):
        head.send_motor_command(np.clip(MOTOR_HOME + rng.integers(-20, 21, 9), MOTOR_LO, MOTOR_HI))
        state = head.tick() if i % 3 == 2 else head.settle(max_ticks=40)
        row = [head.data.qpos, head.data.qvel, state.imu_euler_deg.ravel(), head.ground_truth()["servo_output_deg"]]
        h.update(np.concatenate(row).tobytes())
    head.close()
    return h.hexdigest()[:16]


def test_seeded_builds_draw_every_effect_within_its_range_and_nominal_has_none():
    nominal = BuildParams.nominal()
    assert nominal.build_id == NOMINAL_ID
    assert not any(any(getattr(nominal, field)) for field in LOAD_EFFECT_RANGES)
    draws = {field: [] for field in LOAD_EFFECT_RANGES}
    for seed in range(20):
        build = BuildParams.from_seed(seed)
        for field, ranges in LOAD_EFFECT_RANGES.items():
            values = getattr(build, field)
            for spec, value in zip(MOTORS, values, strict=True):
                lo, hi = ranges[motor_kind(spec.name)]
                assert lo <= value <= hi, (seed, field, spec.name)
            draws[field].append(values)
    for field, ranges in LOAD_EFFECT_RANGES.items():  # each unit its own, where a range is open
        spread = np.ptp(np.asarray(draws[field]), axis=0)
        for spec, width in zip(MOTORS, spread, strict=True):
            lo, hi = ranges[motor_kind(spec.name)]
            assert (width > 0.3 * (hi - lo)) if hi > lo else width == 0, (field, spec.name)


NEEDS_KERNEL = pytest.mark.skipif(not c_kernel_available(), reason="the C tick loop was not built")


@pytest.mark.parametrize("tick_loop", ["python", pytest.param("c", marks=NEEDS_KERNEL)])
def test_the_nominal_build_moves_as_in_twin_version_0(tick_loop):
    got = _rollout_digest(tick_loop)
    assert got in NOMINAL_ROLLOUT_DIGESTS, f"{got}: numpy's CPU features here: {numpy_cpu_features()}"


def test_switching_an_effect_on_changes_the_build_id():
    base = BuildParams.from_seed(0)
    on = dataclasses.replace(base, overshoot=per_motor(pan=-0.03, tilt=-0.01))
    assert on.build_id != base.build_id and on.name == base.name


@pytest.mark.parametrize(
    "field, value",
    [
        ("preload", 1.5),
        ("overtravel", -0.1),
        ("overshoot", 2.0),
        ("track_sd_deg", -1.0),
        ("breakaway_deg", float("nan")),
        ("overshoot_cv", -0.5),
    ],
)
def test_out_of_range_effects_are_rejected_naming_the_range(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(BuildParams.from_seed(0), **{field: per_motor(pan=value)})


def _head(**effects) -> SimHead:
    """Build seed 0 with its drawn load effects off and `effects` on (and, for `exact=True`, no
    potentiometer scatter)."""
    exact = effects.pop("exact", False)
    if exact:
        effects["repeatability_deg"] = (0.0,) * len(MOTOR_HOME)
    off = {field: (0.0,) * N_MOTORS for field in LOAD_EFFECT_RANGES}
    build = dataclasses.replace(BuildParams.from_seed(0), name="effects", **{**off, **effects})
    return SimHead(build, seed=0, imu_noise=False, sensor_noise=False)


def _land(head: SimHead, start: int, target: int, motor: int = LEFT_PAN) -> dict:
    values = MOTOR_HOME.copy()
    values[motor] = start
    head.reset(seed=0, motor_values=values)
    values = values.copy()
    values[motor] = target
    head.move(values)
    truth = head.ground_truth()
    return {"shaft": truth["servo_shaft_deg"][motor], "output": truth["servo_output_deg"][motor]}


def test_overshoot_moves_the_landing_in_proportion_to_the_move():
    plain, short = _head(), _head(overshoot=per_motor(pan=-0.04))
    for start, target in ((8, 10), (0, 10), (-20, 10), (30, 10)):
        shift = _land(short, start, target)["shaft"] - _land(plain, start, target)["shaft"]
        assert shift == pytest.approx(-0.04 * (target - start), abs=0.03), (start, shift)  # short of it
    plain.close(), short.close()


def test_the_overshoot_share_varies_along_the_travel_and_repeats_at_each_stop():
    """overshoot_cv: where the servo stops decides its share (a factor of mean 1 per degree), so two
    moves to one target from one start land alike, and moves of one length to different targets
    do not."""
    plain = _head(exact=True)
    varied = _head(exact=True, overshoot=per_motor(pan=-0.05), overshoot_cv=per_motor(pan=1.0))
    scale = varied.build.overshoot_scale()
    assert np.all(scale[LEFT_TILT] == 1.0) and scale[LEFT_PAN].min() > 0
    step = int(OVERSHOOT_KNOT_DEG)
    knots = scale[LEFT_PAN][::step]  # gamma draws of mean 1, sd overshoot_cv (before the cap), at every knot
    assert knots.mean() == pytest.approx(0.9, abs=0.25) and 0.5 < knots.std() < 1.0
    assert knots.max() == pytest.approx(OVERSHOOT_FACTOR_MAX)  # a draw of 3 or more is held at the cap
    inner = np.diff(scale[LEFT_PAN].reshape(-1)[: step * (knots.size - 1)].reshape(-1, step), axis=1)
    assert np.allclose(np.diff(inner, axis=1), 0.0, atol=1e-12)  # straight between knots

    def share(start, target):
        shift = _land(varied, start, target)["shaft"] - _land(plain, start, target)["shaft"]
        return shift / (-0.05 * (target - start))

    targets = range(-10, 11, 2)
    shares = [share(t - 20, t) for t in targets]  # 20 deg moves ending at 11 targets
    assert np.std(shares) > 0.4  # the stop decides the share: the factor tabulated at that degree
    tabulated = [scale[LEFT_PAN][t - int(TRACK_GRID_DEG[0])] for t in targets]
    assert np.corrcoef(shares, tabulated)[0, 1] > 0.95 and shares == pytest.approx(tabulated, rel=0.2, abs=0.1)
    # The stop decides, not the start or the move's length and side: three moves ending at 8 deg.
    assert share(-12, 8) == pytest.approx(share(0, 8), abs=0.1) and share(-12, 8) == pytest.approx(
        share(28, 8), abs=0.1
    )
    assert np.any(BuildParams.from_seed(0).overshoot_scale()[LEFT_PAN] != 1.0)  # seeded builds draw a table
    plain.close(), varied.close()


def test_overtravel_throws_the_output_ahead_within_the_play_by_a_share_of_the_move():
    head = _head(overtravel=per_motor(pan=0.06), backlash_deg=per_motor(pan=1.75, tilt=0.7))
    width = head.build.backlash_deg[LEFT_PAN]  # 1.75 deg: a 0.06 throw fills it on a 30 deg move
    lead = {a: (lambda t: t["output"] - t["shaft"])(_land(head, -10, -10 + a)) for a in (3, 10, 20, 40)}
    assert lead[3] < 0 < lead[20] and lead[3] < lead[10] < lead[20] < width / 2  # the longer, the further
    assert lead[40] == pytest.approx(width / 2, abs=1e-6)  # up to the play's far flank, no further
    # On by a step: the output thrown to the far flank stays where it was (the pushing flank has
    # not caught up with it).
    before = _land(head, -10, 30)
    head.move(motor_vector(left_pan=31))
    assert head.ground_truth()["servo_output_deg"][LEFT_PAN] == pytest.approx(before["output"], abs=1e-9)
    head.close()


def test_preload_holds_the_play_closed_on_one_side_whichever_side_the_servo_came_from():
    plain, loaded = _head(), _head(preload=per_motor(tilt=1.0))
    gap = {}
    for name, head in (("plain", plain), ("loaded", loaded)):
        below, above = _land(head, -10, 0, LEFT_TILT), _land(head, 10, 0, LEFT_TILT)
        gap[name] = abs((above["output"] - above["shaft"]) - (below["output"] - below["shaft"]))
    assert gap["plain"] > 0.1  # today: the output trails on the side it came from
    assert gap["loaded"] < 1e-9  # fully preloaded: always on the loaded flank
    plain.close(), loaded.close()


def test_track_error_is_repeatable_per_position_and_differs_between_positions():
    plain, tracked = _head(), _head(track_sd_deg=per_motor(pan=0.5))
    shift = {}
    for start, target in ((0, 10), (20, 10), (0, 11), (0, 12)):
        shift[start, target] = _land(tracked, start, target)["shaft"] - _land(plain, start, target)["shaft"]
    assert shift[0, 10] == pytest.approx(shift[20, 10], abs=0.02)  # the same position, the same error
    assert np.ptp([shift[0, 10], shift[0, 11], shift[0, 12]]) > 0.1  # another degree, another error
    plain.close(), tracked.close()
    # One unit's potentiometers: a variant under another name keeps them; another unit has others.
    on = tracked.build
    assert np.array_equal(on.track_error_rad(), dataclasses.replace(on, name="renamed").track_error_rad())
    other = dataclasses.replace(BuildParams.from_seed(1), track_sd_deg=on.track_sd_deg)
    assert not np.array_equal(on.track_error_rad(), other.track_error_rad())


def test_breakaway_ignores_small_changes_from_rest_until_they_add_up():
    head = _head(breakaway_deg=per_motor(pan=1.5), exact=True)
    rest = _land(head, 0, 10)["shaft"]
    head.move(motor_vector(left_pan=11))  # 1 deg: too little to break loose
    assert head.ground_truth()["servo_shaft_deg"][LEFT_PAN] == pytest.approx(rest, abs=1e-3)
    head.move(motor_vector(left_pan=12))  # 2 deg from where it drives to: it goes
    assert head.ground_truth()["servo_shaft_deg"][LEFT_PAN] > rest + 1.5
    assert _land(head, 0, 3)["shaft"] > 2  # a move larger than the band runs as before
    head.close()
