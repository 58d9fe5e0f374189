"""The bridge to the real DIJIT: wire protocol, serial transport, safety, cameras, the virtual
Teensy used for tests, and the Teensy 4.0 firmware (firmware/).

`open_hardware_head(port, cameras=...)` is what `DijitEnv(backend="hardware", port=...)` calls.
Against a virtual Teensy in the same process::

    from dijit_gym.sim import SimHead
    from hw_bridge import VirtualTeensy, open_hardware_head

    with VirtualTeensy(SimHead(build=0)) as teensy, open_hardware_head(teensy.port) as head:
        head.move([10, 0, 0, 10, 0, 0, 0, 0, 0])
"""

from __future__ import annotations

from hw_bridge.cameras import (
    CAMERA_KINDS,
    CameraError,
    CameraSource,
    IdsCameras,
    NoCameras,
    OpenCVCameras,
    SimulatedCameras,
    TwinCameras,
)
from hw_bridge.emulator import VirtualTeensy, served_emulator
from hw_bridge.errors import (
    CameraSdkMissingError,
    ChecksumError,
    DeviceNackError,
    FramingError,
    LinkLostError,
    LinkTimeoutError,
    ProtocolError,
    UnsafeCommandError,
)
from hw_bridge.faults import Fault, FaultInjector
from hw_bridge.head import HardwareConfig, HardwareHead
from hw_bridge.safety import MotorSafety, SafetyLimits
from hw_bridge.transport import SerialTransport, TransportConfig

__all__ = [
    "CAMERA_KINDS",
    "CameraError",
    "CameraSdkMissingError",
    "CameraSource",
    "ChecksumError",
    "DeviceNackError",
    "Fault",
    "FaultInjector",
    "FramingError",
    "HardwareConfig",
    "HardwareHead",
    "IdsCameras",
    "NoCameras",
    "LinkLostError",
    "LinkTimeoutError",
    "MotorSafety",
    "OpenCVCameras",
    "ProtocolError",
    "SafetyLimits",
    "SerialTransport",
    "SimulatedCameras",
    "TransportConfig",
    "TwinCameras",
    "UnsafeCommandError",
    "VirtualTeensy",
    "open_cameras",
    "open_hardware_head",
    "served_emulator",
]


def open_cameras(kind: str | CameraSource, port: str, image_size=(640, 432), **camera_kwargs) -> CameraSource:
    """A camera source by name: "simulated" (the SimHead of the virtual Teensy serving `port` in
    this process), "twin" (this host's copy of the simulated build the device reports, posed by
    its reported motors: `dijit emulator` in another process; kwargs seed and SimHead's),
    "opencv" (cv2.VideoCapture, kwargs left/right), "ids" (IDS peak, kwargs left_serial/
    right_serial) or "none"."""
    if isinstance(kind, CameraSource):
        return kind
    size = (int(image_size[0]), int(image_size[1]))
    if kind == "simulated":
        teensy = served_emulator(port)
        if teensy is None:
            raise ValueError(
                f"cameras='simulated' renders from a virtual Teensy in this process, and none serves "
                f"{port!r}: start hw_bridge.VirtualTeensy(SimHead(...)) here, use cameras='twin' for an "
                "emulator in another process (`dijit emulator`), or 'opencv' or 'ids' with a real head"
            )
        return SimulatedCameras(teensy.head, teensy.lock, size)
    if kind == "twin":
        return TwinCameras(image_size=size, **camera_kwargs)
    if kind == "opencv":
        return OpenCVCameras(image_size=size, **camera_kwargs)
    if kind == "ids":
        return IdsCameras(image_size=size, **camera_kwargs)
    if kind == "none":
        return NoCameras(size)
    raise ValueError(f"cameras must be one of {CAMERA_KINDS} or a CameraSource, got {kind!r}")


def open_hardware_head(
    port: str,
    cameras: str | CameraSource = "simulated",
    image_size=(640, 432),
    *,
    camera_kwargs: dict | None = None,
    **kwargs,
) -> HardwareHead:
    """Connect to the head on `port` and enable its servos.

    kwargs go to HardwareHead: safety (SafetyLimits), config (HardwareConfig),
    transport_config (TransportConfig). camera_kwargs go to the camera source.
    """
    source = open_cameras(cameras, port, image_size, **(camera_kwargs or {}))
    try:
        return HardwareHead(port, source, **kwargs)
    except BaseException:
        source.close()
        raise
