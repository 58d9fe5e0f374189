"""The DIJIT serial protocol, host <-> Teensy, as pure functions: no I/O, no clocks.

A frame on the wire is ``b"\\x00" + COBS(packet) + b"\\x00"`` where

    packet = version u8 | type u8 | seq u16 | body | crc16 u16

all little-endian. The leading delimiter ends whatever stray bytes came before (line noise), so
they spoil nothing but themselves; a receiver ignores empty frames (two zeros in a row). The CRC
is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over everything before it. Each side numbers
its own frames (seq, modulo 2**16). Message bodies are the `struct` formats below; motor values
are int16 servo degrees, IMU angles float32 degrees (the paper: "integers and floats, which
represent motor and IMU values"). The firmware's C++ core (firmware/dijit_teensy/
dijit_protocol.cpp) implements the same bytes; the shared test vectors (firmware/test/
vectors.txt, made by `hw_bridge.vectors`) keep the two equal.
"""

from __future__ import annotations

import dataclasses
import enum
import operator
import struct
from typing import ClassVar

from hw_bridge.errors import ChecksumError, ProtocolError
from hw_bridge.framing import MAX_PACKET, FrameSplitter, cobs_decode, cobs_encode, crc16

PROTOCOL_VERSION = 1
N_MOTORS = 9
HEADER = struct.Struct("<BBH")
CRC = struct.Struct("<H")
MAX_TEXT = MAX_PACKET - HEADER.size - CRC.size - 6  # room left for a log line or a build id


class MsgType(enum.IntEnum):
    # host -> device
    SET_TARGETS = 0x01
    SET_LIMITS = 0x02
    ENABLE = 0x03
    RELAX = 0x04
    ESTOP = 0x05
    HEARTBEAT = 0x06
    CONFIG = 0x07
    GET_INFO = 0x08
    # device -> host
    STATE = 0x81
    IMU = 0x82
    ACK = 0x83
    NACK = 0x84
    LOG = 0x85
    INFO = 0x86


class NackCode(enum.IntEnum):
    BAD_VERSION = 1
    UNKNOWN_TYPE = 2
    BAD_LENGTH = 3
    DUPLICATE_SEQ = 4
    STALE_SEQ = 5
    OUT_OF_RANGE = 6
    ESTOPPED = 7
    BAD_CONFIG = 8


class StateFlag(enum.IntFlag):
    ENABLED = 1 << 0  # servos driven
    CLAMPED = 1 << 1  # the current targets are the host's, clamped to the device limits
    WATCHDOG_HOLD = 1 << 2  # host silent: holding position
    WATCHDOG_RELAXED = 1 << 3  # host silent too long: servos relaxed until ENABLE
    ESTOP = 1 << 4  # emergency stop latched until ENABLE
    I2C_ERROR = 1 << 5  # an I2C transfer failed this tick
    IMU_STALE = 1 << 6  # no fresh IMU sample this tick
    OVERRUN = 1 << 7  # the last loop took longer than its period


class LogLevel(enum.IntEnum):
    DEBUG = 0
    INFO = 1
    WARNING = 2
    ERROR = 3


# ---- messages -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Message:
    """A message body. Subclasses set TYPE and FORMAT (fixed part) and may carry a text tail."""

    TYPE: ClassVar[MsgType]
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<")
    TEXT_TAIL: ClassVar[bool] = False

    def fields(self) -> tuple:
        """The fixed-format values in wire order (flattened)."""
        return ()

    @classmethod
    def from_fields(cls, values: tuple, text: str = "") -> Message:
        return cls()

    def text(self) -> str:
        return ""


def _integer(value, what: str) -> int:
    """An integer field (int or numpy integer), else ProtocolError: never a silent truncation."""
    try:
        return operator.index(value)
    except TypeError as exc:
        raise ProtocolError(f"{what} must be an integer, got {value!r}") from exc


def _motors(values) -> tuple[int, ...]:
    try:
        out = tuple(_integer(v, "a motor value") for v in values)
    except TypeError as exc:  # not iterable
        raise ProtocolError(f"need {N_MOTORS} motor values, got {values!r}") from exc
    if len(out) != N_MOTORS:
        raise ProtocolError(f"need {N_MOTORS} motor values, got {len(out)}")
    return out


def _enum(kind: type[enum.IntEnum], value) -> enum.IntEnum:
    try:
        return kind(value)
    except (ValueError, TypeError) as exc:
        allowed = ", ".join(f"{m.value} {m.name}" for m in kind)
        raise ProtocolError(f"unknown {kind.__name__} {value!r} (allowed: {allowed})") from exc


@dataclasses.dataclass(frozen=True)
class SetTargets(Message):
    TYPE: ClassVar = MsgType.SET_TARGETS
    FORMAT: ClassVar = struct.Struct("<9h")
    targets: tuple[int, ...]

    def __post_init__(self):
        object.__setattr__(self, "targets", _motors(self.targets))

    def fields(self):
        return self.targets

    @classmethod
    def from_fields(cls, values, text=""):
        return cls(values)


@dataclasses.dataclass(frozen=True)
class SetLimits(Message):
    """Device-side limits per motor; max_step caps the change per tick (0: no cap)."""

    TYPE: ClassVar = MsgType.SET_LIMITS
    FORMAT: ClassVar = struct.Struct("<9h9h9B")
    lo: tuple[int, ...]
    hi: tuple[int, ...]
    max_step: tuple[int, ...]

    def __post_init__(self):
        for name in ("lo", "hi", "max_step"):
            object.__setattr__(self, name, _motors(getattr(self, name)))

    def fields(self):
        return self.lo + self.hi + self.max_step

    @classmethod
    def from_fields(cls, values, text=""):
        return cls(values[0:9], values[9:18], values[18:27])


@dataclasses.dataclass(frozen=True)
class Enable(Message):
    """Drive the servos; clears an emergency stop and a watchdog relax."""

    TYPE: ClassVar = MsgType.ENABLE


@dataclasses.dataclass(frozen=True)
class Relax(Message):
    """Stop driving the servos (PWM off)."""

    TYPE: ClassVar = MsgType.RELAX


@dataclasses.dataclass(frozen=True)
class EmergencyStop(Message):
    """Relax and latch: targets are refused until ENABLE."""

    TYPE: ClassVar = MsgType.ESTOP


@dataclasses.dataclass(frozen=True)
class Heartbeat(Message):
    """Keeps the device's watchdog fed when the host has nothing else to say."""

    TYPE: ClassVar = MsgType.HEARTBEAT


@dataclasses.dataclass(frozen=True)
class GetInfo(Message):
    """Ask for INFO; also restarts the device's sequence tracking (a new host session)."""

    TYPE: ClassVar = MsgType.GET_INFO


@dataclasses.dataclass(frozen=True)
class Config(Message):
    TYPE: ClassVar = MsgType.CONFIG
    FORMAT: ClassVar = struct.Struct("<HHB")
    watchdog_hold_ms: int = 250
    watchdog_relax_ms: int = 2000
    state_divider: int = 1  # send STATE and IMU every n-th tick

    def fields(self):
        return (self.watchdog_hold_ms, self.watchdog_relax_ms, self.state_divider)

    @classmethod
    def from_fields(cls, values, text=""):
        return cls(*values)


@dataclasses.dataclass(frozen=True)
class State(Message):
    TYPE: ClassVar = MsgType.STATE
    FORMAT: ClassVar = struct.Struct("<II9h9hHHHHH")
    tick: int
    time_us: int
    applied: tuple[int, ...]  # what the servos are driven to now
    target: tuple[int, ...]  # the targets the device holds (host's, clamped to its limits)
    flags: StateFlag
    last_cmd_seq: int  # seq of the last SET_TARGETS the device took
    loop_time_us: int
    i2c_errors: int  # counters since boot, modulo 2**16
    rx_errors: int

    def __post_init__(self):
        object.__setattr__(self, "applied", _motors(self.applied))
        object.__setattr__(self, "target", _motors(self.target))
        object.__setattr__(self, "flags", StateFlag(_integer(self.flags, "STATE flags")))

    def fields(self):
        return (
            self.tick,
            self.time_us,
            *self.applied,
            *self.target,
            int(self.flags),
            self.last_cmd_seq,
            self.loop_time_us,
            self.i2c_errors,
            self.rx_errors,
        )

    @classmethod
    def from_fields(cls, values, text=""):
        return cls(values[0], values[1], values[2:11], values[11:20], *values[20:25])


@dataclasses.dataclass(frozen=True)
class Imu(Message):
    """Both BNO085s: roll, pitch, yaw (deg) of the left then the right camera frame."""

    TYPE: ClassVar = MsgType.IMU
    FORMAT: ClassVar = struct.Struct("<I6f2BI")
    tick: int
    euler_deg: tuple[float, ...]  # 6 values: left r, p, y, right r, p, y
    accuracy: tuple[int, int]  # BNO08x status 0 (unreliable) .. 3 (high)
    sensor_time_us: int

    def __post_init__(self):
        try:
            if any(isinstance(v, (str, bytes)) for v in self.euler_deg):
                raise TypeError("text is not an angle")
            euler = tuple(float(v) for v in self.euler_deg)
        except (TypeError, ValueError) as exc:
            raise ProtocolError(f"IMU angles must be real numbers, got {self.euler_deg!r}") from exc
        object.__setattr__(self, "euler_deg", euler)
        object.__setattr__(self, "accuracy", tuple(_integer(v, "an IMU accuracy") for v in self.accuracy))
        if len(self.euler_deg) != 6 or len(self.accuracy) != 2:
            raise ProtocolError("IMU needs 6 angles and 2 accuracies")

    def fields(self):
        return (self.tick, *self.euler_deg, *self.accuracy, self.sensor_time_us)

    @classmethod
    def from_fields(cls, values, text=""):
        return cls(values[0], values[1:7], values[7:9], values[9])


@dataclasses.dataclass(frozen=True)
class Ack(Message):
    TYPE: ClassVar = MsgType.ACK
    FORMAT: ClassVar = struct.Struct("<HB")
    seq: int
    msg_type: int

    def fields(self):
        return (self.seq, self.msg_type)

    @classmethod
    def from_fields(cls, values, text=""):
        return cls(*values)


@dataclasses.dataclass(frozen=True)
class Nack(Message):
    TYPE: ClassVar = MsgType.NACK
    FORMAT: ClassVar = struct.Struct("<HBB")
    seq: int
    msg_type: int
    code: NackCode

    def __post_init__(self):
        object.__setattr__(self, "code", _enum(NackCode, self.code))

    def fields(self):
        return (self.seq, self.msg_type, int(self.code))

    @classmethod
    def from_fields(cls, values, text=""):
        return cls(*values)


@dataclasses.dataclass(frozen=True)
class Log(Message):
    TYPE: ClassVar = MsgType.LOG
    FORMAT: ClassVar = struct.Struct("<B")
    TEXT_TAIL: ClassVar = True
    level: LogLevel
    message: str

    def __post_init__(self):
        object.__setattr__(self, "level", _enum(LogLevel, self.level))
        if not isinstance(self.message, str):
            raise ProtocolError(f"a LOG message is text, got {self.message!r}")

    def fields(self):
        return (int(self.level),)

    def text(self):
        return self.message

    @classmethod
    def from_fields(cls, values, text=""):
        return cls(values[0], text)


@dataclasses.dataclass(frozen=True)
class Info(Message):
    TYPE: ClassVar = MsgType.INFO
    FORMAT: ClassVar = struct.Struct("<BBBBH")
    TEXT_TAIL: ClassVar = True
    protocol_version: int
    firmware_major: int
    firmware_minor: int
    n_motors: int
    tick_period_us: int
    build_id: str

    def __post_init__(self):
        if not isinstance(self.build_id, str):
            raise ProtocolError(f"an INFO build id is text, got {self.build_id!r}")

    def fields(self):
        return (
            self.protocol_version,
            self.firmware_major,
            self.firmware_minor,
            self.n_motors,
            self.tick_period_us,
        )

    def text(self):
        return self.build_id

    @classmethod
    def from_fields(cls, values, text=""):
        return cls(*values, text)


MESSAGES: dict[int, type[Message]] = {
    cls.TYPE: cls
    for cls in (
        SetTargets,
        SetLimits,
        Enable,
        Relax,
        EmergencyStop,
        Heartbeat,
        Config,
        GetInfo,
        State,
        Imu,
        Ack,
        Nack,
        Log,
        Info,
    )
}


@dataclasses.dataclass(frozen=True)
class Frame:
    """A decoded frame: the sender's sequence number and its message."""

    seq: int
    message: Message
    version: int = PROTOCOL_VERSION

    @property
    def msg_type(self) -> MsgType:
        return self.message.TYPE


# ---- packets and frames -------------------------------------------------------------------
def encode_packet(message: Message, seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    """header + body + CRC (before COBS)."""
    try:
        body = message.FORMAT.pack(*message.fields())
    except (struct.error, OverflowError, TypeError, ValueError) as exc:
        raise ProtocolError(f"{type(message).__name__} does not fit its wire format: {exc}") from exc
    if message.TEXT_TAIL:
        body += message.text().encode("utf-8", "replace")[:MAX_TEXT]
    head = HEADER.pack(version & 0xFF, int(message.TYPE), seq & 0xFFFF)
    packet = head + body
    return packet + CRC.pack(crc16(packet))


def encode_frame(message: Message, seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    """The bytes to write: the COBS-encoded packet between two zero delimiters."""
    return b"\x00" + cobs_encode(encode_packet(message, seq, version)) + b"\x00"


def split_packet(packet: bytes) -> tuple[int, int, int, bytes]:
    """Check length and CRC of a COBS-decoded packet -> (version, type, seq, body)."""
    if len(packet) < HEADER.size + CRC.size:
        raise ProtocolError(f"packet of {len(packet)} bytes is shorter than header + CRC")
    if len(packet) > MAX_PACKET:
        raise ProtocolError(f"packet of {len(packet)} bytes exceeds {MAX_PACKET}")
    (crc,) = CRC.unpack_from(packet, len(packet) - CRC.size)
    if crc16(packet[: -CRC.size]) != crc:
        raise ChecksumError("CRC-16 mismatch")
    version, msg_type, seq = HEADER.unpack_from(packet)
    return version, msg_type, seq, packet[HEADER.size : -CRC.size]


def decode_body(msg_type: int, body: bytes) -> Message:
    """A message body of a known type -> Message; raises ProtocolError (and nothing else) for
    any bytes: an unknown type, a wrong length, a field value the message does not allow."""
    cls = MESSAGES.get(msg_type)
    if cls is None:
        raise ProtocolError(f"unknown message type 0x{msg_type:02x}")
    size = cls.FORMAT.size
    if len(body) < size or (not cls.TEXT_TAIL and len(body) != size):
        raise ProtocolError(f"{cls.__name__} body of {len(body)} bytes, expected {size}")
    text = body[size:].decode("utf-8", "replace") if cls.TEXT_TAIL else ""
    try:
        return cls.from_fields(cls.FORMAT.unpack_from(body), text)
    except ProtocolError:
        raise
    except (ValueError, TypeError, OverflowError) as exc:  # a field the message refuses: still the peer's fault
        raise ProtocolError(f"{cls.__name__} with a value it does not allow: {exc}") from exc


def decode_packet(packet: bytes) -> Frame:
    """A COBS-decoded packet -> Frame; raises ChecksumError or ProtocolError."""
    version, msg_type, seq, body = split_packet(packet)
    if version != PROTOCOL_VERSION:
        raise ProtocolError(f"protocol version {version}, this host speaks {PROTOCOL_VERSION}")
    return Frame(seq, decode_body(msg_type, body), version)


def decode_frame(frame: bytes) -> Frame:
    """One frame from the wire (with or without its delimiters) -> Frame."""
    return decode_packet(cobs_decode(frame.strip(b"\x00")))


class FrameDecoder:
    """A byte stream -> Frames and ProtocolErrors, in arrival order."""

    def __init__(self):
        self._splitter = FrameSplitter()

    def feed(self, data: bytes) -> list[Frame | ProtocolError]:
        out: list[Frame | ProtocolError] = []
        for item in self._splitter.feed(data):
            if isinstance(item, ProtocolError):
                out.append(item)
                continue
            try:
                out.append(decode_packet(item))
            except ProtocolError as exc:
                out.append(exc)
        return out

    def reset(self) -> None:
        self._splitter.reset()


def seq_newer(seq: int, last: int) -> bool:
    """True when seq comes after last in modulo-2**16 serial arithmetic."""
    d = (seq - last) & 0xFFFF
    return 0 < d < 0x8000
