"""Camera sources for the hardware head: IDS (ids_peak), OpenCV capture, a twin, or simulated.

The real head's cameras are USB3 devices on the host, not behind the Teensy, so `HardwareHead`
takes its images from one of these. `SimulatedCameras` renders from the SimHead behind an
in-process virtual Teensy (the same physical state the serial link reports). `TwinCameras`
renders from the host's own copy of the simulated build the device reports, driven through the
motor values the device reports over the link, tick by tick: the cameras of `dijit emulator` in another process,
whose images never cross the link (as a real head's never do). Optical settings
(focus, exposure, gain, white balance) map to each source's own controls; what a source cannot
set in hardware it says so (white balance is applied to the pixels on OpenCV sources).
"""

from __future__ import annotations

import abc
import logging
import re
import threading
from collections.abc import Callable

import numpy as np

from dijit_gym.head import CAMERAS, OpticalSettings, check_camera
from hw_bridge.errors import CameraSdkMissingError

log = logging.getLogger("hw_bridge.cameras")
CAMERA_KINDS = ("simulated", "twin", "opencv", "ids", "none")
IDS_MISSING = (
    "the IDS camera SDK (ids_peak) is not installed: install IDS peak from ids-imaging.com, then "
    '`pip install "dijit-gym[ids]"` (the `ids` extra), or use cameras="opencv" / "simulated"'
)


class CameraError(RuntimeError):
    """A camera could not be opened or delivered no image."""


class CameraSource(abc.ABC):
    """Both cameras of the head, left first."""

    def __init__(self, image_size: tuple[int, int]):
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self._optics = {cam: OpticalSettings() for cam in CAMERAS}

    @abc.abstractmethod
    def capture(self) -> dict[str, np.ndarray]:
        """{"left": HxWx3 uint8 RGB, "right": ...} at image_size."""

    def set_optics(self, camera: str, settings: OpticalSettings) -> None:
        check_camera(camera)
        if not isinstance(settings, OpticalSettings):
            raise TypeError(f"settings must be OpticalSettings, got {type(settings).__name__}")
        self._apply_optics(camera, settings)
        self._optics[camera] = settings

    def optics(self, camera: str) -> OpticalSettings:
        return self._optics[check_camera(camera)]

    @abc.abstractmethod
    def _apply_optics(self, camera: str, settings: OpticalSettings) -> None:
        """Push settings to the device (set_optics records them after)."""

    def locate_target(self) -> dict[str, np.ndarray | None] | None:
        """A faster target locator than marker detection, where the source has one."""
        return None

    def attach(self, head) -> None:  # noqa: B027 (optional hook, most sources need nothing)
        """Called by the connected `HardwareHead` that takes its images from this source."""

    def emulator_simulation(self):
        """The simulation access (`dijit_gym.head.SimulationAccess`) of the emulator behind the images; None
        for real cameras and where the source does not offer it."""
        return None

    def close(self) -> None:
        """Release the devices."""
        self.closed = True


class NoCameras(CameraSource):
    """No cameras: servo and IMU work only (link checks, benchmarks, the fault campaign)."""

    def capture(self) -> dict[str, np.ndarray]:
        raise CameraError("this head was opened with cameras='none'")

    def _apply_optics(self, camera: str, settings: OpticalSettings) -> None:
        pass  # nothing to set; the settings are still recorded


class _Locked:
    """Calls into an object shared with the emulator's thread, holding its lock. Attributes named
    in `nested` (the scene's head, the head's scene) come wrapped the same way."""

    def __init__(self, obj, lock: threading.RLock, nested: tuple[str, ...] = ("head", "scene")):
        object.__setattr__(self, "_obj", obj)
        object.__setattr__(self, "_lock", lock)
        object.__setattr__(self, "_nested", nested)

    def __getattr__(self, name: str):
        with self._lock:
            value = getattr(self._obj, name)
        if name in self._nested and value is not None:
            return _Locked(value, self._lock, self._nested)
        if callable(value):

            def locked(*args, **kwargs):
                with self._lock:
                    return value(*args, **kwargs)

            return locked
        return value

    def __setattr__(self, name: str, value) -> None:
        with self._lock:
            setattr(self._obj, name, value)


class SimulatedCameras(CameraSource):
    """Images rendered by the simulated head that serves as the virtual Teensy's servos."""

    def __init__(self, head, lock: threading.RLock, image_size: tuple[int, int], *, offer_simulation: bool = True):
        """offer_simulation=False: offer no simulation access, so the host takes the real head's
        path (waits for the board and the target to be detected) over the emulator."""
        super().__init__(image_size)
        self.offer_simulation = bool(offer_simulation)
        if tuple(head.image_size) != self.image_size:
            raise ValueError(
                f"the emulated head renders {tuple(head.image_size)}, but image_size={self.image_size} was "
                "asked for: create the emulator's SimHead with the same image_size"
            )
        self._head, self._lock = head, lock
        self._optics = {cam: head.optics(cam) for cam in CAMERAS}

    def capture(self) -> dict[str, np.ndarray]:
        with self._lock:
            return self._head.capture()

    def _apply_optics(self, camera: str, settings: OpticalSettings) -> None:
        with self._lock:
            self._head.set_optics(camera, settings)

    def locate_target(self):
        with self._lock:
            return self._head.locate_target()

    def emulator_simulation(self):
        return _Locked(self._head.simulation(), self._lock) if self.offer_simulation else None


BUILD_ID = re.compile(r"^(nominal|seed(\d+))-[0-9a-f]+$")


def twin_build(build_id: str) -> int | str:
    """The simulated build whose id the device reports ("seed3-...": 3, "nominal-...": "nominal")."""
    m = BUILD_ID.match(build_id)
    if m is None:
        raise CameraError(
            f"the device reports build {build_id!r}, which is no simulated build (those are "
            "'seedN-...' or 'nominal-...'): cameras='twin' is for `dijit emulator`; a real head needs "
            "cameras='ids' or 'opencv'"
        )
    return "nominal" if m.group(2) is None else int(m.group(2))


class TwinCameras(CameraSource):
    """The cameras of a simulated head reached over a serial link from another process.

    When the head connects, this source builds the host's own SimHead of the build the device
    reports (refusing an id this host's twin does not reproduce). Before each capture, target
    location or simulation access it replays on that twin every device tick received since the last
    one: the motor values the device reported as applied (each STATE's `applied`, the right eye's
    delay already in them), one tick each, ticks whose STATE was lost holding the last values. So the
    twin's servos are driven as the device's were, and land where the moves they were given (not
    only the last) leave them: overshoot and play depend on where a servo came from. The first look,
    and one after more ticks than the head keeps (`HardwareHead.samples_since`), moves the twin to
    the latest values and lets it settle instead (`resyncs` counts those). The twin's servo scatter
    (repeatability) is its own draw from the same build, not the device's; the scene (board,
    target) is the twin's, so calibration and evaluation can show the board and place targets.
    """

    MAX_TICK_GAP = 600  # lost ticks replayed at most (10 s); a longer silence resyncs

    def __init__(self, image_size: tuple[int, int] = (640, 432), seed: int = 0, **sim_kwargs):
        super().__init__(image_size)
        if "right_eye_delay_s" in sim_kwargs:
            raise ValueError(
                "twin cameras take no right_eye_delay_s: the device's applied values already carry the right "
                "eye's delay (set it on the emulated head)"
            )
        self.seed, self.sim_kwargs = int(seed), dict(sim_kwargs)
        self._twin = None
        self._link = None
        self._replayed: tuple[int, int] | None = None  # (host sample number, device tick) the twin is at
        self.resyncs = 0

    def attach(self, head) -> None:
        build = twin_build(head.build_id)
        if self._twin is not None and self._twin.build_id == head.build_id:
            self._link, self._replayed = head, None
            return
        from dijit_gym.sim import SimHead

        # The device's applied values carry the right eye's delay: the twin's servos take them as they come.
        twin = SimHead(build, image_size=self.image_size, seed=self.seed, right_eye_delay_s=0.0, **self.sim_kwargs)
        if twin.build_id != head.build_id:
            twin.close()
            raise CameraError(
                f"the device reports build {head.build_id!r}, but this host's twin of build {build!r} is "
                f"{twin.build_id!r} (another version of the twin): run the emulator from the same dijit-gym"
            )
        self.close()
        self._twin, self._link, self._replayed = twin, head, None
        for cam in CAMERAS:
            twin.set_optics(cam, self._optics[cam])

    def _follow(self):
        """The twin, driven through the device ticks received since the last look."""
        if self._twin is None or self._link is None:
            raise CameraError("twin cameras render only once a HardwareHead has connected through them")
        if self._replayed is None:
            latest, samples = self._link.latest_sample, []
        else:
            samples = self._link.samples_since(self._replayed[0])
            latest = samples[-1] if samples else None
        if latest is None:
            return self._twin
        if not samples or samples[0].number != self._replayed[0] + 1:
            self._twin.move(np.asarray(latest.state.applied, dtype=np.int64))  # settle where the device is
            self.resyncs += 1
        else:
            tick, command = self._replayed[1], tuple(int(v) for v in self._twin.state.motor_command)
            for sample in samples:
                gap = (sample.state.tick - tick) % 2**32
                if gap > self.MAX_TICK_GAP:
                    self._twin.move(np.asarray(latest.state.applied, dtype=np.int64))
                    self.resyncs += 1
                    break
                for _ in range(gap - 1):  # ticks whose STATE never arrived: the last values held
                    self._twin.tick()
                if sample.state.applied != command:  # a new command: the twin's servos take it now
                    self._twin.send_motor_command(np.asarray(sample.state.applied, dtype=np.int64))
                    command = sample.state.applied
                self._twin.tick()
                tick = sample.state.tick
        self._replayed = (latest.number, latest.state.tick)
        return self._twin

    def capture(self) -> dict[str, np.ndarray]:
        return self._follow().capture()

    def locate_target(self):
        return self._follow().locate_target()

    def emulator_simulation(self):
        return None if self._twin is None else self._follow().simulation()

    def _apply_optics(self, camera: str, settings: OpticalSettings) -> None:
        if self._twin is not None:
            self._twin.set_optics(camera, settings)

    def close(self) -> None:
        twin, self._twin = self._twin, None
        if twin is not None:
            twin.close()


class OpenCVCameras(CameraSource):
    """Two `cv2.VideoCapture` sources (device indices, files or URLs), left then right.

    Exposure, gain and focus go to the capture properties (V4L2 exposure is in 100 us units;
    focus is sent as `focus_scale` x dioptres, since its units are the driver's); white balance
    is applied to the pixels. Frames are resized to image_size when the device gives another.
    """

    def __init__(
        self,
        left: int | str = 0,
        right: int | str = 1,
        image_size: tuple[int, int] = (640, 432),
        api_preference: int | None = None,
        focus_scale: float = 1.0,
    ):
        super().__init__(image_size)
        import cv2

        self._cv2 = cv2
        self.focus_scale = float(focus_scale)
        api = cv2.CAP_ANY if api_preference is None else api_preference
        self._caps = {}
        for cam, src in zip(CAMERAS, (left, right), strict=True):
            cap = cv2.VideoCapture(src, api)
            if not cap.isOpened():
                self.close()
                raise CameraError(f"OpenCV could not open the {cam} camera {src!r}")
            self._caps[cam] = cap

    def capture(self) -> dict[str, np.ndarray]:
        cv2 = self._cv2
        for cam, cap in self._caps.items():  # grab both first: the two exposures as close as possible
            if not cap.grab():
                raise CameraError(f"the {cam} camera delivered no frame")
        out = {}
        for cam, cap in self._caps.items():
            ok, bgr = cap.retrieve()
            if not ok or bgr is None:
                raise CameraError(f"the {cam} camera delivered no frame")
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            if (rgb.shape[1], rgb.shape[0]) != self.image_size:
                rgb = cv2.resize(rgb, self.image_size, interpolation=cv2.INTER_AREA)
            out[cam] = _white_balance(rgb, self._optics[cam].white_balance)
        return out

    def _apply_optics(self, camera: str, settings: OpticalSettings) -> None:
        cv2, cap = self._cv2, self._caps[camera]
        wanted = (
            (cv2.CAP_PROP_AUTO_EXPOSURE, 0.25),  # V4L2: manual exposure
            (cv2.CAP_PROP_EXPOSURE, settings.exposure_ms * 10.0),
            (cv2.CAP_PROP_GAIN, settings.gain_db),
            (cv2.CAP_PROP_AUTOFOCUS, 0.0),
            (cv2.CAP_PROP_FOCUS, self.focus_scale / settings.focus_m),
        )
        for prop, value in wanted:
            if not cap.set(prop, value):
                log.debug("%s camera does not take property %d = %s", camera, prop, value)

    def close(self) -> None:
        for cap in getattr(self, "_caps", {}).values():
            cap.release()
        self._caps = {}


def _white_balance(rgb: np.ndarray, gains: tuple[float, float, float]) -> np.ndarray:
    if gains == (1.0, 1.0, 1.0):
        return rgb
    return np.clip(rgb.astype(np.float32) * np.asarray(gains, np.float32), 0, 255).astype(np.uint8)


def import_ids_peak():
    """(ids_peak, ids_peak_ipl, ids_peak_ipl_extension), or CameraSdkMissingError."""
    try:
        from ids_peak import ids_peak, ids_peak_ipl_extension
        from ids_peak_ipl import ids_peak_ipl
    except ImportError as exc:
        raise CameraSdkMissingError(IDS_MISSING) from exc
    return ids_peak, ids_peak_ipl, ids_peak_ipl_extension


class IdsCameras(CameraSource):
    """The head's iDS U3-3881LE-AF cameras through IDS peak, chosen by serial number (or the
    first two found). Exposure (us), gain (a factor from dB) and the white-balance ratios are
    GenICam nodes; the liquid lens's focus needs `focus_map(focus_m) -> FocusStepper value`,
    which is measured per lens (docs/hardware.md). Not verified here: no camera on this host."""

    def __init__(
        self,
        left_serial: str | None = None,
        right_serial: str | None = None,
        image_size: tuple[int, int] = (640, 432),
        timeout_ms: int = 1000,
        focus_map: Callable[[float], float] | None = None,
    ):
        super().__init__(image_size)
        self._peak, self._ipl, self._ext = import_ids_peak()
        self._peak.Library.Initialize()
        self.timeout_ms, self.focus_map = int(timeout_ms), focus_map
        manager = self._peak.DeviceManager.Instance()
        manager.Update()
        found = {d.SerialNumber(): d for d in manager.Devices()}
        serials = [left_serial, right_serial]
        if None in serials:
            if len(found) < 2:
                raise CameraError(f"IDS peak found {len(found)} camera(s), the head has two")
            serials = sorted(found)[:2] if serials == [None, None] else serials
        self._devices, self._streams, self._nodes = {}, {}, {}
        for cam, serial in zip(CAMERAS, serials, strict=True):
            if serial not in found:
                raise CameraError(f"no IDS camera with serial {serial!r} (found {sorted(found)})")
            dev = found[serial].OpenDevice(self._peak.DeviceAccessType_Control)
            nodes = dev.RemoteDevice().NodeMaps()[0]
            stream = dev.DataStreams()[0].OpenDataStream()
            payload = nodes.FindNode("PayloadSize").Value()
            for _ in range(stream.NumBuffersAnnouncedMinRequired()):
                stream.QueueBuffer(stream.AllocAndAnnounceBuffer(payload))
            stream.StartAcquisition()
            nodes.FindNode("AcquisitionStart").Execute()
            self._devices[cam], self._streams[cam], self._nodes[cam] = dev, stream, nodes

    def capture(self) -> dict[str, np.ndarray]:
        import cv2

        out = {}
        for cam, stream in self._streams.items():
            buffer = stream.WaitForFinishedBuffer(self.timeout_ms)
            try:
                image = self._ext.BufferToImage(buffer).ConvertTo(self._ipl.PixelFormatName_RGB8)
                rgb = np.array(image.get_numpy_3D(), copy=True)
            finally:
                stream.QueueBuffer(buffer)
            if (rgb.shape[1], rgb.shape[0]) != self.image_size:
                rgb = cv2.resize(rgb, self.image_size, interpolation=cv2.INTER_AREA)
            out[cam] = rgb
        return out

    def _apply_optics(self, camera: str, settings: OpticalSettings) -> None:
        nodes = self._nodes[camera]
        nodes.FindNode("ExposureTime").SetValue(settings.exposure_ms * 1000.0)
        nodes.FindNode("GainSelector").SetCurrentEntry("AnalogAll")
        nodes.FindNode("Gain").SetValue(10 ** (settings.gain_db / 20.0))
        for channel, ratio in zip(("Red", "Green", "Blue"), settings.white_balance, strict=True):
            nodes.FindNode("BalanceRatioSelector").SetCurrentEntry(channel)
            nodes.FindNode("BalanceRatio").SetValue(float(ratio))
        if self.focus_map is not None:
            nodes.FindNode("FocusStepper").SetValue(int(round(self.focus_map(settings.focus_m))))
        else:
            log.warning("focus of the %s camera not set: give IdsCameras a focus_map", camera)

    def close(self) -> None:
        for cam, stream in getattr(self, "_streams", {}).items():
            try:
                self._nodes[cam].FindNode("AcquisitionStop").Execute()
                stream.StopAcquisition()
            except Exception as exc:  # the SDK raises its own types; closing must go on
                log.warning("stopping the %s camera: %s", cam, exc)
        self._streams, self._devices = {}, {}
