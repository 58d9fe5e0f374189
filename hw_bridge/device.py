"""The Teensy's device logic, in Python: the twin of firmware/dijit_teensy/dijit_device.cpp.

`DeviceCore` takes packets and the 60 Hz tick and returns the frames to send; it enforces the
device-side limits, checks sequence numbers, answers with ACK/NACK and runs the watchdog (hold
position when the host goes silent, relax when it stays silent). Servo output and IMU input go
through a `DeviceBackend`: the PCA9685 and BNO085s on the Teensy, the simulated head in the
virtual Teensy. The C++ core produces the same bytes for the same inputs (tests/test_hw_firmware.py
replays one script through both), so what the emulator shows is what the firmware does.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

from dijit_gym.head import MOTOR_HI, MOTOR_HOME, MOTOR_LO, MOTOR_NAMES
from hw_bridge import protocol as p
from hw_bridge.errors import ProtocolError
from hw_bridge.safety import default_max_step

FIRMWARE_VERSION = (1, 0)
TICK_PERIOD_US = 16667  # 60 Hz (paper, "ROS Interface")
# Limits compiled into the firmware: SET_LIMITS may narrow them, never widen them.
HARD_LO = tuple(int(v) for v in MOTOR_LO)
HARD_HI = tuple(int(v) for v in MOTOR_HI)
HOST_TYPES = frozenset(range(p.MsgType.SET_TARGETS, p.MsgType.GET_INFO + 1))
MIN_HOLD_MS = 20
MAX_DIVIDER = 60
U32 = 0xFFFFFFFF


@dataclasses.dataclass(frozen=True)
class ImuSample:
    euler_deg: tuple[float, ...]  # left roll, pitch, yaw, right roll, pitch, yaw (deg)
    accuracy: tuple[int, int]
    sensor_time_us: int


class DeviceBackend(Protocol):
    """What the device logic drives and reads once per tick."""

    def drive(self, output: tuple[int, ...]) -> None:
        """Write these motor values to the servos (called every tick while enabled)."""

    def relax(self) -> None:
        """Stop driving the servos."""

    def step(self) -> None:
        """The tick's time passes (the physics, on the emulator; nothing on the Teensy)."""

    def applied(self) -> tuple[int, ...]:
        """The motor values the servos are being driven to now."""

    def read_imu(self) -> ImuSample | None:
        """This tick's IMU sample, None when no fresh one came."""

    def i2c_errors(self) -> int:
        """I2C transfers failed since boot."""


class DeviceCore:
    """Protocol state machine of the Teensy. Times are microseconds on a wrapping u32 clock."""

    def __init__(self, backend: DeviceBackend, build_id: str = "", now_us: int = 0):
        self.backend = backend
        self.build_id = build_id
        self.lo, self.hi = list(HARD_LO), list(HARD_HI)
        self.max_step = list(default_max_step())  # until the host sends SET_LIMITS
        self.target = [int(v) for v in MOTOR_HOME]
        self.output = list(self.target)
        self.hold_ms, self.relax_ms, self.divider = 250, 2000, 1
        self.enabled = self.estop = self.wd_hold = self.wd_relaxed = self.clamped = False
        self.have_seq, self.last_seq, self.last_cmd_seq, self.tx_seq = False, 0, 0, 0
        self.tick_count = 0
        self.last_rx_us = now_us & U32
        self.rx_errors = 0
        self.last_i2c = 0
        self.imu = ImuSample((0.0,) * 6, (0, 0), 0)
        self.splitter = p.FrameSplitter()

    # ---- input ----------------------------------------------------------------------------
    def receive_bytes(self, data: bytes, now_us: int) -> list[bytes]:
        """Raw bytes from the serial port -> frames to send back."""
        out: list[bytes] = []
        for item in self.splitter.feed(data):
            if isinstance(item, ProtocolError):
                self.rx_errors += 1
            else:
                out += self.receive_packet(item, now_us)
        return out

    def receive_packet(self, packet: bytes, now_us: int) -> list[bytes]:
        """One COBS-decoded packet -> frames to send back."""
        try:
            version, msg_type, seq, body = p.split_packet(packet)
        except ProtocolError:
            self.rx_errors += 1
            return []
        if version != p.PROTOCOL_VERSION:
            return self._reject(seq, msg_type, p.NackCode.BAD_VERSION)
        if msg_type not in HOST_TYPES:
            return self._reject(seq, msg_type, p.NackCode.UNKNOWN_TYPE)
        try:
            msg = p.decode_body(msg_type, body)
        except ProtocolError:
            return self._reject(seq, msg_type, p.NackCode.BAD_LENGTH)
        if msg_type != p.MsgType.GET_INFO and self.have_seq and not p.seq_newer(seq, self.last_seq):
            code = p.NackCode.DUPLICATE_SEQ if seq == self.last_seq else p.NackCode.STALE_SEQ
            return [self._nack(seq, msg_type, code)]
        self.have_seq, self.last_seq = True, seq
        self.last_rx_us = now_us & U32
        self.wd_hold = False
        return self._handle(msg, seq)

    def _reject(self, seq: int, msg_type: int, code: p.NackCode) -> list[bytes]:
        self.rx_errors += 1
        return [self._nack(seq, msg_type, code)]

    def _handle(self, msg: p.Message, seq: int) -> list[bytes]:
        t = msg.TYPE
        if isinstance(msg, p.SetTargets):
            if self.estop:
                return [self._nack(seq, t, p.NackCode.ESTOPPED)]
            self.last_cmd_seq = seq
            return self._set_targets(list(msg.targets))
        if isinstance(msg, p.SetLimits):
            ok = all(
                HARD_LO[i] <= msg.lo[i] <= msg.hi[i] <= HARD_HI[i] and 0 <= msg.max_step[i] <= 255
                for i in range(p.N_MOTORS)
            )
            if not ok:
                return [self._nack(seq, t, p.NackCode.OUT_OF_RANGE)]
            self.lo, self.hi, self.max_step = list(msg.lo), list(msg.hi), list(msg.max_step)
            return [self._ack(seq, t)] + self._set_targets(list(self.target))
        if isinstance(msg, p.Config):
            ok = (
                msg.watchdog_hold_ms >= MIN_HOLD_MS
                and msg.watchdog_relax_ms >= msg.watchdog_hold_ms
                and 1 <= msg.state_divider <= MAX_DIVIDER
            )
            if not ok:
                return [self._nack(seq, t, p.NackCode.BAD_CONFIG)]
            self.hold_ms, self.relax_ms = msg.watchdog_hold_ms, msg.watchdog_relax_ms
            self.divider = msg.state_divider
            return [self._ack(seq, t)]
        if isinstance(msg, p.Enable):
            self.enabled, self.estop, self.wd_relaxed = True, False, False
            return [self._ack(seq, t)]
        if isinstance(msg, (p.Relax, p.EmergencyStop)):
            self.enabled = False
            self.backend.relax()
            if isinstance(msg, p.EmergencyStop):
                self.estop = True
                return [self._ack(seq, t), self._log(p.LogLevel.ERROR, "emergency stop: servos relaxed")]
            return [self._ack(seq, t)]
        if isinstance(msg, p.GetInfo):
            major, minor = FIRMWARE_VERSION
            info = p.Info(p.PROTOCOL_VERSION, major, minor, p.N_MOTORS, TICK_PERIOD_US, self.build_id)
            return [self._frame(info)]
        return []  # heartbeat: feeding the watchdog was all it had to do

    def _set_targets(self, values: list[int]) -> list[bytes]:
        """Clamp to the device limits; one log line names every motor that was clamped."""
        notes = []
        for i, v in enumerate(values):
            c = min(max(v, self.lo[i]), self.hi[i])
            if c != v:
                notes.append(f"{MOTOR_NAMES[i]} {v}->{c}")
            self.target[i] = c
        self.clamped = bool(notes)
        if notes:
            return [self._log(p.LogLevel.WARNING, "clamped " + ", ".join(notes))]
        return []

    # ---- the 60 Hz tick -------------------------------------------------------------------
    def tick(self, now_us: int, loop_time_us: int = 0) -> list[bytes]:
        """One control period: watchdog, servo output, IMU; returns STATE and IMU (and logs)."""
        out: list[bytes] = []
        self.tick_count = (self.tick_count + 1) & U32
        silence_us = (now_us - self.last_rx_us) & U32
        if self.enabled:
            if silence_us > self.relax_ms * 1000:
                self.enabled, self.wd_hold, self.wd_relaxed = False, False, True
                self.backend.relax()
                out.append(
                    self._log(p.LogLevel.WARNING, f"watchdog: host silent {silence_us // 1000} ms, servos relaxed")
                )
            elif silence_us > self.hold_ms * 1000 and not self.wd_hold:
                self.wd_hold = True
                out.append(
                    self._log(p.LogLevel.WARNING, f"watchdog: host silent {silence_us // 1000} ms, holding position")
                )
        if self.enabled and not self.wd_hold:
            for i in range(p.N_MOTORS):
                d, cap = self.target[i] - self.output[i], self.max_step[i]
                if cap and abs(d) > cap:
                    d = cap if d > 0 else -cap
                self.output[i] += d
        if self.enabled:
            self.backend.drive(tuple(self.output))
        self.backend.step()
        sample = self.backend.read_imu()
        if sample is not None:
            self.imu = sample
        i2c = self.backend.i2c_errors() & 0xFFFF
        i2c_failed, self.last_i2c = i2c != self.last_i2c, i2c
        if self.tick_count % self.divider:
            return out
        flags = p.StateFlag(0)
        for on, flag in (
            (self.enabled, p.StateFlag.ENABLED),
            (self.clamped, p.StateFlag.CLAMPED),
            (self.wd_hold, p.StateFlag.WATCHDOG_HOLD),
            (self.wd_relaxed, p.StateFlag.WATCHDOG_RELAXED),
            (self.estop, p.StateFlag.ESTOP),
            (i2c_failed, p.StateFlag.I2C_ERROR),
            (sample is None, p.StateFlag.IMU_STALE),
            (loop_time_us > TICK_PERIOD_US, p.StateFlag.OVERRUN),
        ):
            if on:
                flags |= flag
        state = p.State(
            self.tick_count,
            now_us & U32,
            self.backend.applied(),
            tuple(self.target),
            flags,
            self.last_cmd_seq,
            min(loop_time_us, 0xFFFF),
            i2c,
            self.rx_errors & 0xFFFF,
        )
        imu = p.Imu(self.tick_count, self.imu.euler_deg, self.imu.accuracy, self.imu.sensor_time_us & U32)
        return out + [self._frame(state), self._frame(imu)]

    # ---- output ---------------------------------------------------------------------------
    def _frame(self, msg: p.Message) -> bytes:
        frame = p.encode_frame(msg, self.tx_seq)
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF
        return frame

    def _ack(self, seq: int, msg_type: int) -> bytes:
        return self._frame(p.Ack(seq, int(msg_type)))

    def _nack(self, seq: int, msg_type: int, code: p.NackCode) -> bytes:
        return self._frame(p.Nack(seq, int(msg_type), code))

    def _log(self, level: p.LogLevel, text: str) -> bytes:
        return self._frame(p.Log(level, text))
