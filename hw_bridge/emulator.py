"""The virtual Teensy: a pseudo-terminal with the device logic and a simulated head behind it.

`VirtualTeensy(head).start()` opens a real pty (os.openpty), points a stable symlink at its
slave side (the `port` a host opens, like /dev/ttyACM0) and runs the firmware's logic
(`device.DeviceCore`) at 60 Hz in a thread, speaking the protocol byte for byte. The servos and
IMUs are any `Head` (normally the MuJoCo `SimHead`): each tick drives its motors, advances its
physics and reads its IMUs. `unplug()`/`replug()` emulate a USB disconnect, `stall()` a frozen
device loop, and `faults` corrupts, drops, truncates, duplicates or reorders frames.
`ServoAudit` checks every value that reaches the head's servos against the limits. A port link
left behind by an emulator that was killed (its pty gone) is replaced on the next start; a live
one, or a path that is not a link, is never replaced (PortInUseError).
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import os
import select
import tempfile
import threading
import time
import tty
import weakref

import numpy as np

from dijit_gym.head import MOTOR_HI, MOTOR_LO, TICK_HZ, Head
from hw_bridge import device
from hw_bridge import protocol as p
from hw_bridge.faults import FaultInjector, frame_type

log = logging.getLogger("hw_bridge.emulator")
_SERVED: weakref.WeakValueDictionary[str, VirtualTeensy] = weakref.WeakValueDictionary()


class PortInUseError(FileExistsError):
    """The port path exists and is not a stale link: a live emulator's port, or not a link at all."""


def served_emulator(port: str) -> VirtualTeensy | None:
    """The in-process virtual Teensy serving this port (its link or its pty), if any."""
    return _SERVED.get(port) or _SERVED.get(os.path.realpath(port))


@dataclasses.dataclass
class ServoAudit:
    """Every motor vector that reached the simulated servos, checked against the limits and the
    device's per-tick step cap. `unsafe` must stay 0."""

    commands: int = 0
    unsafe: int = 0
    last: tuple[int, ...] | None = None
    violations: list[str] = dataclasses.field(default_factory=list)

    def check(self, values: tuple[int, ...], max_step: list[int]) -> None:
        self.commands += 1
        arr = np.asarray(values, dtype=np.float64)
        problems = []
        if not np.all(np.isfinite(arr)):
            problems.append("non-finite value")
        elif np.any(arr < MOTOR_LO) or np.any(arr > MOTOR_HI):
            problems.append("outside the motor limits")
        if self.last is not None:
            step = np.abs(arr - np.asarray(self.last))
            cap = np.asarray(max_step)
            if np.any((cap > 0) & (step > cap)):
                problems.append("change per tick above the step cap")
        if problems:
            self.unsafe += 1
            self.violations.append(f"{values}: {', '.join(problems)}")
        self.last = tuple(values)


class HeadBackend:
    """`device.DeviceBackend` over any `Head`: servo output, physics and IMUs of the model."""

    def __init__(self, head: Head, audit: ServoAudit):
        self.head, self.audit = head, audit
        self.core: device.DeviceCore | None = None
        self.now_us = 0
        self.i2c_error_count = 0  # a test may raise it to emulate a failing bus
        self.relaxed = True
        self._driven: tuple[int, ...] | None = None

    def drive(self, output: tuple[int, ...]) -> None:
        self.relaxed = False
        if output != self._driven:  # the PCA9685 keeps its pulse: write only changes
            self.audit.check(output, self.core.max_step if self.core else [0] * p.N_MOTORS)
            self.head.send_motor_command(np.asarray(output, dtype=np.int64))
            self._driven = output

    def relax(self) -> None:
        # The model has no limp servo: it keeps its last pulse. The flag is what the state shows.
        self.relaxed = True
        self._driven = None

    def step(self) -> None:
        self.head.tick()

    def applied(self) -> tuple[int, ...]:
        return tuple(int(v) for v in self.head.state.motor_applied)

    def read_imu(self) -> device.ImuSample:
        st = self.head.state
        age_us = round((st.time_s - st.imu_time_s) * 1e6)
        euler = tuple(float(v) for v in np.asarray(st.imu_euler_deg, dtype=np.float64).ravel())
        return device.ImuSample(euler, (3, 3), (self.now_us - age_us) & device.U32)

    def i2c_errors(self) -> int:
        return self.i2c_error_count


@dataclasses.dataclass
class EmulatorStats:
    ticks: int = 0
    overruns: int = 0  # ticks that started more than a period late and were skipped
    frames_tx: int = 0
    frames_rx: int = 0
    bytes_tx: int = 0
    bytes_rx: int = 0
    tx_dropped: int = 0  # frames the pty could not take (host not reading)
    unplugs: int = 0
    stalls: int = 0


class VirtualTeensy:
    """A DIJIT Teensy on a pseudo-terminal, backed by a simulated head. A context manager."""

    def __init__(
        self,
        head: Head,
        *,
        build_id: str | None = None,
        tick_hz: float = TICK_HZ,
        faults: FaultInjector | None = None,
        link_dir: str | None = None,
        record: bool = False,
        realtime: bool = False,
    ):
        if not tick_hz > 0:
            raise ValueError(f"tick_hz must be > 0, got {tick_hz}")
        self.head = head
        self.lock = threading.RLock()  # held while the head ticks; camera and scene access take it
        self.audit = ServoAudit()
        self.backend = HeadBackend(head, self.audit)
        self.build_id = build_id if build_id is not None else head.build_id  # the same physical unit
        self.tick_hz = float(tick_hz)
        self.faults = faults or FaultInjector()
        self.stats = EmulatorStats()
        self.record = record  # keep timestamps for the benchmark
        self.realtime = realtime  # run the device loop under SCHED_FIFO where allowed, like a device
        self.tick_times: collections.deque[float] = collections.deque(maxlen=200_000)
        self.cmd_rx_times: dict[int, float] = {}
        self.state_tx_times: dict[int, float] = {}
        self._link_dir = link_dir
        self._own_dir = None
        self._owns_head = False
        self.port = ""
        self.pty_path = ""
        self._master: int | None = None
        self._slave: int | None = None
        self._fd_lock = threading.Lock()
        self._rx_buf = bytearray()
        self._stall_until = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.perf_counter()
        self.core = device.DeviceCore(self.backend, self.build_id, self._now_us())
        self.backend.core = self.core

    @classmethod
    def for_build(
        cls,
        build="nominal",
        image_size=(640, 432),
        seed: int = 0,
        *,
        sim_kwargs: dict | None = None,
        **kwargs,
    ) -> VirtualTeensy:
        """A started virtual Teensy over a new SimHead of `build`; stop() also closes the SimHead.
        For command lines: `DijitEnv(backend="hardware", port=VirtualTeensy.for_build(...).port)`."""
        os.environ.setdefault("MUJOCO_GL", "egl")
        from dijit_gym.sim import SimHead

        teensy = cls(SimHead(build, image_size=image_size, seed=seed, **(sim_kwargs or {})), **kwargs)
        teensy._owns_head = True
        try:
            teensy.start()
        except BaseException:
            teensy.stop()
            raise
        return teensy

    # ---- lifecycle --------------------------------------------------------------------------
    def start(self) -> str:
        """Open the pty, start the 60 Hz loop; returns the port path to give the host."""
        if self._thread is not None:
            return self.port
        if self._link_dir is None:
            self._own_dir = tempfile.mkdtemp(prefix="dijit-teensy-")
            self._link_dir = self._own_dir
        self.port = os.path.join(self._link_dir, "ttyDIJIT0")
        self._open_pty()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="virtual-teensy", daemon=True)
        self._thread.start()
        return self.port

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_pty()
        for key in [k for k, v in list(_SERVED.items()) if v is self]:
            _SERVED.pop(key, None)
        if self._own_dir is not None:
            try:
                os.rmdir(self._own_dir)
            except OSError:
                pass
        if self._owns_head:
            self.head.close()

    def __enter__(self) -> VirtualTeensy:
        self.start()
        return self

    def __exit__(self, *exc) -> bool:
        self.stop()
        return False

    # ---- emulated faults of the device and its cable ----------------------------------------
    def unplug(self) -> None:
        """The USB cable comes out: the pty closes and the port disappears. The device keeps
        running (its watchdog sees a silent host)."""
        self.stats.unplugs += 1
        self._close_pty()

    def replug(self) -> None:
        """The cable goes back in: a new pty behind the same port path."""
        self._open_pty()

    def stall(self, seconds: float) -> None:
        """The device loop freezes for `seconds` (no ticks, no input handled)."""
        self.stats.stalls += 1
        self._stall_until = time.perf_counter() + float(seconds)

    @property
    def plugged(self) -> bool:
        return self._master is not None

    # ---- pty --------------------------------------------------------------------------------
    def _claim_port(self) -> None:
        """Make way for the port link: remove a stale one (its pty is gone: the emulator that made
        it was killed), refuse to replace anything else (PortInUseError)."""
        port = self.port
        if not os.path.lexists(port):
            return
        if os.path.islink(port) and not os.path.exists(port):
            log.info("removing stale port link %s -> %s (its pty is gone)", port, os.readlink(port))
            try:
                os.unlink(port)
            except FileNotFoundError:  # removed meanwhile
                pass
            return
        what = f"a link to the live {os.readlink(port)}" if os.path.islink(port) else "not a link"
        raise PortInUseError(
            f"port {port} exists and is {what}: not replaced (another emulator serving it?); "
            "stop that one, remove the path, or choose another link folder"
        )

    def _open_pty(self) -> None:
        self._claim_port()
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: bytes pass untouched
        os.set_blocking(master, False)
        path = os.ttyname(slave)
        tmp = self.port + ".new"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(path, tmp)
        os.replace(tmp, self.port)
        with self._fd_lock:
            self._master, self._slave, self.pty_path = master, slave, path
            self._rx_buf.clear()
        _SERVED[self.port] = self
        _SERVED[path] = self

    def _close_pty(self) -> None:
        with self._fd_lock:
            fds, self._master, self._slave = (self._master, self._slave), None, None
        _SERVED.pop(self.pty_path, None)
        for fd in fds:
            if fd is not None:
                os.close(fd)
        if self.pty_path and os.path.islink(self.port) and os.readlink(self.port) == self.pty_path:
            os.unlink(self.port)  # only our own link: never another emulator's

    # ---- the device loop --------------------------------------------------------------------
    def _now_us(self) -> int:
        return int((time.perf_counter() - self._t0) * 1e6) & device.U32

    def _run(self) -> None:
        if self.realtime:
            try:  # Linux: applies to this thread only
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            except (AttributeError, OSError) as exc:
                log.warning("virtual Teensy: no real-time scheduling (%s); timing follows the host's load", exc)
        period = 1.0 / self.tick_hz
        next_tick = time.perf_counter() + period
        loop_us = 0
        while not self._stop.is_set():
            now = time.perf_counter()
            if now < self._stall_until:
                time.sleep(min(self._stall_until - now, 0.05))
                next_tick = time.perf_counter()
                continue
            fd = self._master
            wait = next_tick - now
            if wait > 0:
                if fd is None:
                    time.sleep(wait)
                else:
                    try:
                        ready, _, _ = select.select([fd], [], [], wait)
                    except (OSError, ValueError):  # closed by unplug() meanwhile
                        continue
                    if ready:
                        self._read(fd)
                continue
            if fd is not None:
                self._read(fd)  # input first: a command that arrived in time takes effect now
            t0 = time.perf_counter()
            if self.record:
                self.tick_times.append(t0)
            self.backend.now_us = now_us = self._now_us()
            with self.lock:
                frames = self.core.tick(now_us, loop_us)
            self.stats.ticks += 1
            self._write(frames)
            loop_us = int((time.perf_counter() - t0) * 1e6)
            next_tick += period
            late = time.perf_counter() - next_tick
            if late > period:
                skipped = int(late / period)
                self.stats.overruns += skipped
                next_tick += skipped * period

    def _read(self, fd: int) -> None:
        try:
            data = os.read(fd, 65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # the pty went away under us (unplug)
            return
        if not data:
            return
        now = time.perf_counter()
        self.stats.bytes_rx += len(data)
        buf = self._rx_buf
        buf += data
        end = buf.rfind(0)
        if end < 0:
            return
        chunk = bytes(buf[: end + 1])
        del buf[: end + 1]
        frames = [b"\x00" + f + b"\x00" for f in chunk.split(b"\x00")[:-1] if f]
        self.stats.frames_rx += len(frames)
        if self.record:
            for frame in frames:
                if frame_type(frame) == p.MsgType.SET_TARGETS:
                    packet = p.cobs_decode(frame.strip(b"\x00"))
                    if len(packet) >= p.HEADER.size:  # a damaged frame may be shorter
                        self.cmd_rx_times[packet[2] | packet[3] << 8] = now
        frames = self.faults.apply("rx", frames)
        now_us = self._now_us()
        out: list[bytes] = []
        for frame in frames:
            out += self.core.receive_bytes(frame, now_us)
        self._write(out)

    def _write(self, frames: list[bytes]) -> None:
        if not frames:
            return
        if self.record:
            t = time.perf_counter()
            for frame in frames:
                if frame_type(frame) == p.MsgType.STATE:
                    self.state_tx_times[self.core.tick_count] = t
        frames = self.faults.apply("tx", frames)
        data = b"".join(frames)
        with self._fd_lock:
            fd = self._master
            if fd is None:
                self.stats.tx_dropped += len(frames)
                return
            try:
                n = os.write(fd, data)
            except (BlockingIOError, OSError):
                n = 0
        if n < len(data):  # the host is not reading: what did not fit is lost, like USB CDC
            self.stats.tx_dropped += len(frames)
        else:
            self.stats.frames_tx += len(frames)
        self.stats.bytes_tx += n
