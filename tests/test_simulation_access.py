"""The optional simulation-access protocol (dijit_gym.head.SimulationAccess): who offers it, and the real
head's path (wait for the person to place the board or the target) where nobody does."""

import contextlib
import logging

import numpy as np
import pytest

from baselines.homography.calibration import CalibrationConfig, CalibrationError, calibrate
from dijit_gym.envs.targets import TargetDistribution
from dijit_gym.head import Head, SimulationAccess, simulation_access
from dijit_gym.sim import SimHead
from dijit_gym.tasks import FixationTask
from hw_bridge import open_hardware_head
from hw_bridge.cameras import SimulatedCameras
from hw_bridge.emulator import VirtualTeensy

SIZE = (320, 216)
QUIET = {"imu_noise": False, "sensor_noise": False, "detection_noise_px": 0.0}
SMALL = CalibrationConfig(pan_range=(0, 5), tilt_range=(0, 5))


class PersonAtTheHead(Head):
    """A head that offers no simulation access, like the real one: a SimHead underneath, driven
    through the Head interface only, with a person who does `act(scene)` after `after_ticks`
    ticks (None: never). Targets are found by ArUco detection in the images, as on the real head."""

    def __init__(self, act=None, after_ticks: int | None = None):
        self._sim = SimHead("nominal", image_size=SIZE, **QUIET)
        self._act, self._after, self.ticks = act, after_ticks, 0

    image_size = property(lambda self: self._sim.image_size)
    build_id = property(lambda self: self._sim.build_id)
    state = property(lambda self: self._sim.state)

    def send_motor_command(self, values):
        return self._sim.send_motor_command(values)

    def tick(self):
        self.ticks += 1
        if self._after is not None and self.ticks == self._after:
            self._act(self._sim.scene)  # the person, not the code under test, touches the world
        return self._sim.tick()

    def capture(self):
        return self._sim.capture()

    def set_optics(self, camera, settings):
        self._sim.set_optics(camera, settings)

    def optics(self, camera):
        return self._sim.optics(camera)

    def close(self):
        self._sim.close()


def show_board(scene):
    scene.show_board(True)


def place_target(scene):
    scene.place_target(scene.eye_midpoint + np.array([0.9, 0.04, 0.02]))


def fixation_task(wait_s: float) -> FixationTask:
    return FixationTask(
        control="saccade",
        neck=False,
        corrective="if_needed",
        corrective_threshold_deg=1.0,
        lost_target_error_deg=45.0,
        targets=TargetDistribution(),
        target_wait_s=wait_s,
    )


def test_who_offers_simulation_access():
    with SimHead("nominal", image_size=SIZE, **QUIET) as sim:
        assert isinstance(sim.simulation(), SimulationAccess) and sim.simulation().head is sim
        assert sim.emulator_simulation() is None and simulation_access(sim) is sim.simulation()
    with PersonAtTheHead() as head:
        assert head.simulation() is None and head.emulator_simulation() is None
        assert simulation_access(head) is None


def test_calibration_waits_for_the_board_and_fails_clearly_when_nobody_shows_it(caplog):
    with PersonAtTheHead() as head:
        with pytest.raises(
            CalibrationError, match=r"no ChArUco board seen by the left and right camera\(s\) within 1 s"
        ):
            calibrate(head, SMALL, progress=False, board_wait_s=1.0)
        assert 55 <= head.ticks <= 75  # it waited its second of head time (60 ticks), no more
    assert "waiting up to 1 s for the ChArUco board" in caplog.text


def test_calibration_starts_once_the_person_has_shown_the_board():
    with PersonAtTheHead(show_board, after_ticks=100) as head:
        cal = calibrate(head, SMALL, progress=False, board_wait_s=5.0)
        assert head._sim.scene.board_visible  # the person's board: calibrate neither showed nor hid it
    for cam in ("left", "right"):
        assert np.isfinite(cal.cameras[cam].board_to_image).all()  # all four views usable


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), True, "5"])
def test_a_bad_board_wait_is_refused_before_the_head_moves(bad):
    with PersonAtTheHead() as head:
        with pytest.raises(ValueError, match="board_wait_s must be a finite number of seconds > 0"):
            calibrate(head, SMALL, progress=False, board_wait_s=bad)
        assert head.ticks == 0


def test_fixation_waits_for_the_persons_target_or_says_where_to_put_it():
    rng = np.random.default_rng(0)
    with PersonAtTheHead() as head:
        with pytest.raises(RuntimeError, match="no target marker seen by both cameras within 0.5 s"):
            fixation_task(0.5).reset(head, rng, None, "home")
    with PersonAtTheHead(place_target, after_ticks=20) as head:
        _, pixels, info = fixation_task(5.0).reset(head, rng, None, "home")
        assert all(pixels[cam] is not None for cam in ("left", "right"))
        assert head.ticks == 20 and all(0 < a < 10 for a in info["amplitude_deg"].values())


class PersonWhoReads(logging.Handler):
    """Does `act()` once, when the code under test says it is waiting (its log warning)."""

    def __init__(self, act):
        super().__init__(logging.WARNING)
        self.act, self.acted = act, 0

    def emit(self, record):
        if record.getMessage().startswith("waiting up to"):
            self.acted += 1
            self.act()


@pytest.fixture
def unoffered():
    """A real HardwareHead over the virtual Teensy, whose cameras hold the simulation back."""
    with VirtualTeensy.for_build("nominal", SIZE, sim_kwargs=QUIET) as teensy:
        cameras = SimulatedCameras(teensy.head, teensy.lock, SIZE, offer_simulation=False)
        yield teensy, cameras


@contextlib.contextmanager
def listening(logger_name: str, person: PersonWhoReads):
    logger = logging.getLogger(logger_name)
    logger.addHandler(person)
    try:
        yield person
    finally:
        logger.removeHandler(person)


def test_a_hardware_head_over_an_emulator_that_offers_no_access_takes_the_real_heads_path(unoffered):
    teensy, cameras = unoffered
    with open_hardware_head(teensy.port, cameras=cameras, image_size=SIZE) as head:
        assert head.simulation() is None and head.emulator_simulation() is None
        with pytest.raises(CalibrationError, match="no ChArUco board seen"):
            calibrate(head, SMALL, progress=False, board_wait_s=0.3)

        def show():
            with teensy.lock:
                teensy.head.scene.show_board(True)

        person = PersonWhoReads(show)
        with listening("baselines.homography.calibration", person):
            cal = calibrate(head, SMALL, progress=False, board_wait_s=30.0)
        assert person.acted == 1  # it waited, then found the board the person showed
        assert cal.build_id == teensy.head.build_id
        assert np.isfinite(cal.cameras["left"].board_to_image).all()
        assert np.isfinite(cal.cameras["right"].board_to_image).all()


def test_the_env_over_such_a_head_waits_for_the_target_and_has_no_ground_truth(unoffered):
    from dijit_gym.envs.dijit_env import DijitEnv

    teensy, cameras = unoffered

    def place():
        with teensy.lock:
            place_target(teensy.head.scene)

    env = DijitEnv(backend="hardware", port=teensy.port, image_size=SIZE, hardware_kwargs={"cameras": cameras})
    try:
        with pytest.raises(ValueError, match="reset option 'target' needs the simulation"):
            env.reset(seed=0, options={"target": {"amplitude_deg": 5.0}})
        person = PersonWhoReads(place)
        with listening("dijit_gym.tasks.fixation", person):
            obs, info = env.reset(seed=0)
        assert person.acted == 1
        _, _, _, _, info = env.step(env.action_space.sample())
        assert info["ground_truth"] == {} and np.isfinite(info["left_error_deg"])
    finally:
        env.close()
