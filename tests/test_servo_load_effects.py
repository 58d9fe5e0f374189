"""The servo and linkage effects that make landing errors depend on the move (BuildParams' preload,
overtravel, overshoot, track_sd_deg, breakaway_deg): off in every build today, bit for bit, and
each doing what it claims on one servo when switched on."""

import dataclasses
import hashlib

import numpy as np
import pytest

from conftest import motor_vector
from dijit_gym.head import MOTOR_HI, MOTOR_HOME, MOTOR_INDEX, MOTOR_LO
from dijit_gym.sim import BuildParams, SimHead
from dijit_gym.sim import build as build_module
from dijit_gym.sim.tick_loop import c_kernel_available

# Looked up when used, so that the freeze tests also run (and pass) on a checkout without them.
LOAD_EFFECT_RANGES = getattr(build_module, "LOAD_EFFECT_RANGES", {})
per_motor = getattr(build_module, "per_motor", None)
LEFT_PAN, LEFT_TILT = MOTOR_INDEX["left_pan"], MOTOR_INDEX["left_tilt"]
# Made on /work/pristine (main before these effects existed) with
# `BuildParams.from_seed(s).build_id` and `BuildParams.nominal().build_id`.
PRISTINE_IDS = {
    0: "seed0-14886b9d4d",
    1: "seed1-69e2c069e6",
    2: "seed2-db0259d7f6",
    7: "seed7-5e160c621a",
    "nominal": "nominal-416cbb4d22",
}
# `_rollout_digest(...)` on /work/pristine (MuJoCo 3.x wheel of the project's venv, x86-64), with
# both tick loops: what today's twin does, to the bit.
PRISTINE_ROLLOUT_DIGEST = "bd04f04a1ec1a3d8"


def _rollout_digest(tick_loop: str) -> str:
    h = hashlib.sha256()
    for build in ("nominal", 2):
        head = SimHead(build, seed=5, tick_loop=tick_loop)
        rng = np.random.default_rng(3)
        for i in range(8):
            head.send_motor_command(np.clip(MOTOR_HOME + rng.integers(-20, 21, 9), MOTOR_LO, MOTOR_HI))
            state = head.tick() if i % 3 == 2 else head.settle(max_ticks=40)
            row = [head.data.qpos, head.data.qvel, state.imu_euler_deg.ravel(), head.ground_truth()["servo_output_deg"]]
            h.update(np.concatenate(row).tobytes())
        head.close()
    return h.hexdigest()[:16]


def test_every_build_today_has_the_effects_off_and_keeps_its_id():
    for key, build_id in PRISTINE_IDS.items():
        build = BuildParams.nominal() if key == "nominal" else BuildParams.from_seed(key)
        for field in LOAD_EFFECT_RANGES:
            assert not any(getattr(build, field)), (key, field)
        assert build.build_id == build_id
    for seed in range(3, 40):  # no seed draws them yet
        build = BuildParams.from_seed(seed)
        assert not any(any(getattr(build, field)) for field in LOAD_EFFECT_RANGES)


NEEDS_KERNEL = pytest.mark.skipif(not c_kernel_available(), reason="the C tick loop was not built")


@pytest.mark.parametrize("tick_loop", ["python", pytest.param("c", marks=NEEDS_KERNEL)])
def test_a_short_rollout_is_bit_identical_to_the_twin_before_these_effects(tick_loop):
    assert _rollout_digest(tick_loop) == PRISTINE_ROLLOUT_DIGEST


def test_switching_an_effect_on_changes_the_build_id():
    base = BuildParams.from_seed(0)
    on = dataclasses.replace(base, overshoot=per_motor(pan=-0.03))
    assert on.build_id != base.build_id and on.name == base.name


@pytest.mark.parametrize(
    "field, value",
    [
        ("preload", 1.5),
        ("overtravel", -0.1),
        ("overshoot", 2.0),
        ("track_sd_deg", -1.0),
        ("breakaway_deg", float("nan")),
    ],
)
def test_out_of_range_effects_are_rejected_naming_the_range(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(BuildParams.from_seed(0), **{field: per_motor(pan=value)})


def _head(**effects) -> SimHead:
    """Build seed 0 with `effects` on (and, for `exact=True`, no potentiometer scatter)."""
    exact = effects.pop("exact", False)
    if exact:
        effects["repeatability_deg"] = (0.0,) * len(MOTOR_HOME)
    build = dataclasses.replace(BuildParams.from_seed(0), name="effects", **effects)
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


def test_overtravel_throws_the_output_ahead_within_the_play_by_a_share_of_the_move():
    head = _head(overtravel=per_motor(pan=0.06))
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
