"""`HardwareHead`: the real DIJIT behind the `Head` interface, over the serial link.

Motor commands go through `MotorSafety` (the one place where limits, step caps and NaN are
handled), then to the Teensy as SET_TARGETS. `tick()` waits for the device's next 60 Hz STATE +
IMU pair that reflects the last command; a command the device has not taken after
`resend_after_states` states is resent (targets are absolute, so resending is safe). A request
the step cap held back is slewed towards its target on the following ticks, one capped step per
tick. After the serial link comes back the head repeats its handshake (limits, configuration,
targets, enable). Images come from a `CameraSource`, attached once the device has said which
build it is. close() relaxes the servos.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import threading
import time

import numpy as np

from dijit_gym.head import (
    CAMERAS,
    MOTOR_HOME,
    N_MOTORS,
    TICK_HZ,
    Head,
    HeadNotConnectedError,
    HeadState,
    OpticalSettings,
)
from hw_bridge import protocol as p
from hw_bridge.cameras import CameraSource
from hw_bridge.errors import DeviceNackError, LinkLostError, LinkTimeoutError, ProtocolError
from hw_bridge.safety import MotorSafety, SafetyLimits
from hw_bridge.transport import SerialTransport, TransportConfig

log = logging.getLogger("hw_bridge.head")
U32 = 1 << 32
PERIOD_US = 1e6 / TICK_HZ
SAMPLE_HISTORY = 3600  # samples kept for `samples_since` (a minute of device ticks): twin cameras replay them


@dataclasses.dataclass(frozen=True)
class HardwareConfig:
    watchdog_hold_ms: int = 250  # device holds position after this much host silence
    watchdog_relax_ms: int = 2000  # ... and relaxes the servos after this much
    # True: the transport's heartbeat feeds the watchdog, so it fires only when the process or the
    # link is gone. False: only the control loop does (each tick()), so a stalled loop holds too.
    keepalive: bool = True
    request_timeout_s: float = 0.2
    request_retries: int = 3
    state_timeout_s: float = 0.5  # tick() raises LinkTimeoutError after this long without a state
    resend_after_states: int = 2
    connect_timeout_s: float = 5.0
    enable_on_connect: bool = True
    stall_periods: float = 2.5  # a gap of this many periods between states counts as a stall

    def __post_init__(self):
        if not 20 <= self.watchdog_hold_ms <= self.watchdog_relax_ms <= 65535:
            raise ValueError("need 20 <= watchdog_hold_ms <= watchdog_relax_ms <= 65535")
        if not (self.request_timeout_s > 0 and self.state_timeout_s > 0 and self.connect_timeout_s > 0):
            raise ValueError("timeouts must be positive")
        if self.resend_after_states < 1 or self.request_retries < 0:
            raise ValueError("resend_after_states must be >= 1 and request_retries >= 0")


@dataclasses.dataclass(frozen=True)
class Sample:
    """One device tick as the host received it."""

    number: int  # host-side count of samples since connect
    state: p.State
    imu: p.Imu | None  # None: this tick's IMU frame was lost, the last one is used
    t_rx: float  # time.perf_counter() at arrival


class _Unwrap:
    """A wrapping u32 device counter -> a continuous one; a jump backwards is a device restart."""

    def __init__(self, restart_step: int):
        self.restart_step, self.last, self.value = restart_step, None, 0

    def __call__(self, raw: int) -> int:
        if self.last is not None:
            d = (raw - self.last) % U32
            self.value += self.restart_step if d >= U32 // 2 else d
        self.last = raw
        return self.value


class HardwareHead(Head):
    """The DIJIT head on a serial port. Use as a context manager, or call close()."""

    def __init__(
        self,
        port: str,
        cameras: CameraSource,
        *,
        safety: SafetyLimits | MotorSafety | None = None,
        config: HardwareConfig | None = None,
        transport_config: TransportConfig | None = None,
        connect: bool = True,
    ):
        self.port = port
        self.cameras = cameras
        self.safety = safety if isinstance(safety, MotorSafety) else MotorSafety(safety)
        self.config = config or HardwareConfig()
        self.transport = SerialTransport(port, transport_config, on_frame=self._on_frame)
        self.transport.heartbeat_enabled = self.config.keepalive
        self.info: p.Info | None = None
        self.stalls = 0  # gaps between device ticks longer than stall_periods
        self.imu_lost = 0  # ticks whose IMU frame never came
        self.resends = 0  # commands sent again because the device had not taken them
        self.refused: p.Nack | None = None  # the last NACK of a command
        self._cond = threading.Condition()
        self._held: tuple[p.State, float] | None = None
        self._latest: Sample | None = None
        self._history: collections.deque[Sample] = collections.deque(maxlen=SAMPLE_HISTORY)
        self._last_imu: p.Imu | None = None
        self._number = 0
        self._returned = 0
        self._cmd_seq: int | None = None
        self._cmd_number = 0
        self._cmd_taken = False  # a tick has returned a state that reflects the last command
        self._last_sent = np.zeros(N_MOTORS, dtype=np.int64)
        self._goal = self._last_sent.copy()
        self._state: HeadState | None = None
        self.sample: Sample | None = None  # the device tick behind the state tick() returned
        self._time = _Unwrap(round(PERIOD_US))
        self._ticks = _Unwrap(1)
        self._t0 = self._tick0 = None
        self._generation = 0
        self._enabled = False
        self._closed = not connect
        if connect:
            self.connect()

    # ---- connection -------------------------------------------------------------------------
    def connect(self) -> None:
        """Open the port, handshake, and enable the servos (unless enable_on_connect=False)."""
        self._closed = False
        try:
            self.transport.open(self.config.connect_timeout_s)
            self._handshake(enable=self.config.enable_on_connect)
            self.cameras.attach(self)  # a twin source needs the device's build id
        except BaseException:
            if self.transport.connected:
                try:
                    self.transport.request(p.Relax(), self.config.request_timeout_s, 1)
                except (LinkTimeoutError, LinkLostError, DeviceNackError) as exc:
                    log.warning("could not relax the servos: %s", exc)
            self.transport.close()
            self._closed = True
            raise

    def _handshake(self, enable: bool) -> None:
        req = self._request
        reply = req(p.GetInfo())
        info = reply.message
        if info.protocol_version != p.PROTOCOL_VERSION or info.n_motors != N_MOTORS:
            raise ProtocolError(
                f"device speaks protocol v{info.protocol_version} with {info.n_motors} "
                f"motors; this host needs v{p.PROTOCOL_VERSION} with {N_MOTORS}"
            )
        self.info = info
        c = self.config
        req(p.Config(c.watchdog_hold_ms, c.watchdog_relax_ms, 1))
        lim = self.safety.limits
        req(p.SetLimits(lim.lo, lim.hi, lim.max_step))
        self._generation = self.transport.generation
        sample = self._wait_sample(lambda s: True, self.config.state_timeout_s)
        if self._cmd_seq is None:  # first connect: continue from what the device holds
            held, _ = self.safety.clamp(sample.state.target)
            self._last_sent, self._goal = held, held.copy()
        self._transmit(self._last_sent)
        if enable:
            self.enable()
        log.info(
            "connected to %s on %s (firmware %d.%d)",
            info.build_id,
            self.port,
            info.firmware_major,
            info.firmware_minor,
        )

    def _resync(self) -> None:
        """After the link came back: the device may have restarted, so tell it everything again."""
        if self.transport.generation == self._generation:
            return
        log.warning("serial link %s came back: repeating the handshake", self.port)
        self._handshake(enable=self._enabled)

    def _request(self, message: p.Message) -> p.Frame:
        return self.transport.request(message, self.config.request_timeout_s, self.config.request_retries)

    def _check_open(self) -> None:
        if self._closed:
            raise HeadNotConnectedError(f"hardware head on {self.port} is closed; create a new one")
        if self.transport.failed:
            raise LinkLostError(f"serial link {self.port} is gone")

    def close(self) -> None:
        """Relax the servos and release the port and cameras. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.transport.connected:
                self.transport.request(p.Relax(), self.config.request_timeout_s, 1)
        except (LinkTimeoutError, LinkLostError, DeviceNackError) as exc:
            log.warning("could not relax the servos on close: %s", exc)
        finally:
            self.transport.close()
            self.cameras.close()

    # ---- servo power ------------------------------------------------------------------------
    def enable(self) -> None:
        """Drive the servos (also clears an emergency stop or a watchdog relax)."""
        self._check_open()
        self._request(p.Enable())
        self._enabled = True
        self.refused = None

    def relax(self) -> None:
        self._check_open()
        self._request(p.Relax())
        self._enabled = False

    def emergency_stop(self) -> None:
        """Relax now and refuse targets until enable()."""
        self.transport.send(p.EmergencyStop())  # first, unacknowledged: no wait before it acts
        self._request(p.EmergencyStop())
        self._enabled = False

    def reset(self, seed: int | None = None, motor_values=None) -> HeadState:
        """Move to `motor_values` (home by default), settle, and restart the head's clock and tick
        count from zero, as SimHead.reset does. `seed` is accepted for the same call and ignored:
        a real head has no noise stream to seed."""
        self.move(MOTOR_HOME if motor_values is None else motor_values)
        self._t0 = self._tick0 = None
        self._state = self._head_state(self.latest_sample)
        return self._state

    # ---- Head interface ---------------------------------------------------------------------
    @property
    def image_size(self) -> tuple[int, int]:
        return self.cameras.image_size

    @property
    def build_id(self) -> str:
        if self.info is None:
            raise HeadNotConnectedError("not connected: the build id comes from the device")
        return self.info.build_id

    def emulator_simulation(self):
        """The emulator's simulation access when the cameras render an emulated head (the virtual
        Teensy's, or the host's twin of `dijit emulator`) and offer it, else None. `simulation()`
        stays None: this head never is a simulation, and a real one offers neither."""
        return self.cameras.emulator_simulation()

    @property
    def state(self) -> HeadState:
        if self._state is None:
            with self._cond:
                sample = self._latest
            if sample is None:
                raise HeadNotConnectedError("no state from the device yet")
            self._state = self._head_state(sample)
        return self._state

    @property
    def flags(self) -> p.StateFlag:
        """The device's flags in the latest state (clamped, watchdog, stop, I2C, IMU)."""
        with self._cond:
            return self._latest.state.flags if self._latest else p.StateFlag(0)

    @property
    def latest_sample(self) -> Sample | None:
        with self._cond:
            return self._latest

    def samples_since(self, number: int) -> list[Sample]:
        """The samples received after sample `number`, oldest first, as far back as the last
        `SAMPLE_HISTORY` go (the first one's number says whether some were dropped)."""
        with self._cond:
            if self._latest is None or self._latest.number <= number:
                return []
            skip = max(0, len(self._history) - (self._latest.number - number))
            return list(self._history)[skip:]

    def send_motor_command(self, values) -> np.ndarray:
        """Check, clamp and cap `values` (MotorSafety), send them; returns what was sent. A
        request held back by the step cap continues on the next ticks towards its target."""
        self._check_open()
        self._resync()
        decision = self.safety.check(values, self._last_sent)
        self._goal = decision.target
        self._transmit(decision.sent)
        return decision.sent.copy()

    def tick(self) -> HeadState:
        """Wait for the device's next tick that reflects the last command; return its state."""
        self._check_open()
        self._resync()
        if self._cmd_taken and self.refused is None and not np.array_equal(self._goal, self._last_sent):
            self._transmit(self.safety.check(self._goal, self._last_sent).sent)  # the next capped step
        elif not self.config.keepalive:
            self.transport.send(p.Heartbeat())  # without keepalive, ticking is what feeds the watchdog
        sample = self._wait_sample(self._reflects_command, self.config.state_timeout_s, resend=True)
        self._returned = sample.number
        self._cmd_taken = True
        self.sample = sample
        self._state = self._head_state(sample)
        return self._state

    def capture(self) -> dict[str, np.ndarray]:
        self._check_open()
        return self.cameras.capture()

    def set_optics(self, camera: str, settings: OpticalSettings) -> None:
        self.cameras.set_optics(camera, settings)

    def optics(self, camera: str) -> OpticalSettings:
        return self.cameras.optics(camera)

    def locate_target(self) -> dict[str, np.ndarray | None]:
        found = self.cameras.locate_target()
        return super().locate_target() if found is None else found

    # ---- internals --------------------------------------------------------------------------
    def _transmit(self, values: np.ndarray) -> None:
        seq = self.transport.next_seq()
        with self._cond:
            self._cmd_seq, self._cmd_number, self._cmd_taken = seq, self._number, False
            self._last_sent = np.asarray(values, dtype=np.int64).copy()
        self.transport.send(p.SetTargets(tuple(int(v) for v in values)), seq)

    def _reflects_command(self, sample: Sample) -> bool:
        seq = self._cmd_seq
        return seq is None or not p.seq_newer(seq, sample.state.last_cmd_seq)

    def _wait_sample(self, accept, timeout_s: float, resend: bool = False) -> Sample:
        """The newest sample after the last one returned that `accept`s; resends the command
        when the device ignored it; LinkTimeoutError after timeout_s without one."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                sample = self._latest
                if sample is not None and sample.number > self._returned:
                    if accept(sample):
                        return sample
                    if self.refused is not None:
                        raise DeviceNackError(
                            self.refused.code,
                            self.refused.seq,
                            self.refused.msg_type,
                            ": call enable() after an emergency stop",
                        )
                    if resend and self._states_since_command() >= self.config.resend_after_states:
                        self.resends += 1
                        self._cond.release()
                        try:
                            self._transmit(self._last_sent)
                        finally:
                            self._cond.acquire()
                        continue
                left = deadline - time.monotonic()
                if left <= 0:
                    if self.transport.failed:
                        raise LinkLostError(f"serial link {self.port} is gone")
                    raise LinkTimeoutError(f"no state from the device on {self.port} for {timeout_s:.2f} s")
                self._cond.wait(left)

    def _states_since_command(self) -> int:
        """Samples that arrived after the command was sent (the caller holds the lock)."""
        return self._number - self._cmd_number

    def _on_frame(self, frame: p.Frame, t_rx: float) -> None:
        """Reader thread: pair each STATE with its IMU and publish the sample."""
        msg = frame.message
        with self._cond:
            if isinstance(msg, p.State):
                if self._held is not None:  # its IMU frame never came
                    self.imu_lost += 1
                    self._publish(*self._held, None)
                self._held = (msg, t_rx)
            elif isinstance(msg, p.Imu):
                if self._held is not None and self._held[0].tick == msg.tick:
                    state, t_state = self._held
                    self._held = None
                    self._publish(state, t_state, msg)
                self._last_imu = msg
            elif isinstance(msg, p.Nack) and msg.msg_type == p.MsgType.SET_TARGETS:
                if msg.code == p.NackCode.ESTOPPED and msg.seq == self._cmd_seq:
                    self.refused = msg
                    self._cond.notify_all()

    def _publish(self, state: p.State, t_rx: float, imu: p.Imu | None) -> None:
        prev = self._latest
        if prev is not None:
            gap_us = (state.time_us - prev.state.time_us) % U32
            if gap_us > self.config.stall_periods * PERIOD_US and gap_us < U32 // 2:
                self.stalls += 1
        self._number += 1
        self._latest = Sample(self._number, state, imu if imu is not None else self._last_imu, t_rx)
        self._history.append(self._latest)
        self._cond.notify_all()

    def _head_state(self, sample: Sample) -> HeadState:
        st, imu = sample.state, sample.imu
        t_us, tick = self._time(st.time_us), self._ticks(st.tick)
        if self._t0 is None:
            self._t0, self._tick0 = t_us, tick
        time_s = (t_us - self._t0) / 1e6
        if imu is None:
            euler, imu_time = np.zeros((len(CAMERAS), 3)), time_s
        else:
            euler = np.asarray(imu.euler_deg, dtype=np.float64).reshape(len(CAMERAS), 3)
            age = ((st.time_us - imu.sensor_time_us + U32 // 2) % U32) - U32 // 2
            imu_time = time_s - age / 1e6
        return HeadState(
            time_s=time_s,
            tick=int(tick - self._tick0),
            motor_command=np.asarray(st.target, dtype=np.int64),
            motor_applied=np.asarray(st.applied, dtype=np.int64),
            imu_euler_deg=euler,
            imu_time_s=imu_time,
        )
