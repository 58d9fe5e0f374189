"""Serial transport to the Teensy: pyserial, a reader thread, heartbeats, reconnection.

The reader thread decodes frames (a frame that breaks the protocol in any way is counted and
dropped, never raised), checks the device's sequence numbers (gaps, duplicates,
out-of-order frames are counted; the last two are dropped), matches ACK/NACK/INFO to pending
requests, forwards LOG lines to the `hw_bridge.device` logger and hands everything else to
`on_frame`. It also sends a HEARTBEAT when the host has sent nothing for `heartbeat_s`, so the
device's watchdog only fires when the host process or the link is gone. When the port fails it
reopens it until `reconnect_timeout_s` has passed; an unexpected error in the reader is handled
the same way (link down, reopened), and a reader that ends for good marks the link failed. All
timeouts use time.monotonic().
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import threading
import time
from collections.abc import Callable

from hw_bridge import protocol as p
from hw_bridge.errors import ChecksumError, DeviceNackError, FramingError, LinkLostError, LinkTimeoutError

log = logging.getLogger("hw_bridge.transport")
device_log = logging.getLogger("hw_bridge.device")
_LOG_LEVELS = {
    p.LogLevel.DEBUG: logging.DEBUG,
    p.LogLevel.INFO: logging.INFO,
    p.LogLevel.WARNING: logging.WARNING,
    p.LogLevel.ERROR: logging.ERROR,
}
REORDER_WINDOW = 64  # a frame at most this far behind is out of order; further: the device restarted


@dataclasses.dataclass(frozen=True)
class TransportConfig:
    baudrate: int = 1_000_000  # USB CDC on the Teensy ignores it; a UART bridge would not
    read_timeout_s: float = 0.01
    heartbeat_s: float = 0.1  # 0 disables the heartbeat
    reconnect_timeout_s: float = 5.0
    reconnect_interval_s: float = 0.05

    def __post_init__(self):
        if not (self.read_timeout_s > 0 and self.reconnect_timeout_s >= 0 and self.reconnect_interval_s > 0):
            raise ValueError("read_timeout_s and reconnect_interval_s must be > 0, reconnect_timeout_s >= 0")
        if self.heartbeat_s < 0:
            raise ValueError(f"heartbeat_s must be >= 0, got {self.heartbeat_s}")


@dataclasses.dataclass
class LinkStats:
    """Counters since open; every fault the link can see lands in one of them."""

    frames_tx: int = 0
    frames_rx: int = 0
    bytes_tx: int = 0
    bytes_rx: int = 0
    heartbeats_tx: int = 0
    crc_errors: int = 0
    framing_errors: int = 0
    protocol_errors: int = 0
    seq_gaps: int = 0  # device frames missing (dropped on the way)
    seq_duplicates: int = 0
    seq_out_of_order: int = 0
    seq_resyncs: int = 0
    nacks: int = 0
    disconnects: int = 0
    reconnects: int = 0
    dropped_tx: int = 0  # frames not written because the link was down
    handler_errors: int = 0  # on_frame raised (logged; the frame is lost to the handler only)
    reader_errors: int = 0  # the reader itself failed and the link was reopened

    @property
    def rx_faults(self) -> int:
        return (
            self.crc_errors
            + self.framing_errors
            + self.protocol_errors
            + self.seq_gaps
            + self.seq_duplicates
            + self.seq_out_of_order
        )


class _Pending:
    def __init__(self):
        self.event = threading.Event()
        self.frame: p.Frame | None = None


class SerialTransport:
    """A framed, sequenced link over one serial port. Thread-safe `send` and `request`."""

    def __init__(
        self,
        port: str,
        config: TransportConfig | None = None,
        on_frame: Callable[[p.Frame, float], None] | None = None,
    ):
        self.port = port
        self.config = config or TransportConfig()
        self.on_frame = on_frame
        self.stats = LinkStats()
        self.device_log: collections.deque[p.Log] = collections.deque(maxlen=200)
        self.generation = 0  # increments on every successful (re)open
        self.heartbeat_enabled = True
        self._serial = None
        self._write_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._link_up = threading.Condition(self._state_lock)
        self._pending: dict[object, _Pending] = {}
        self._tx_seq = 0
        self._rx_seq: int | None = None
        self._behind_last, self._behind_run = -1, 0
        self._last_tx = 0.0
        self._down_since: float | None = None
        self._failed = False
        self._reopen_attempts, self._reopen_error = 0, None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._decoder = p.FrameDecoder()

    # ---- lifecycle --------------------------------------------------------------------------
    def open(self, timeout_s: float | None = None) -> None:
        """Open the port (retrying until timeout_s) and start the reader thread."""
        deadline = time.monotonic() + (self.config.reconnect_timeout_s if timeout_s is None else timeout_s)
        while True:
            try:
                self._open_port()
                break
            except OSError as exc:
                if time.monotonic() >= deadline:
                    raise LinkLostError(f"cannot open serial port {self.port}: {exc}") from exc
                time.sleep(self.config.reconnect_interval_s)
        self._stop.clear()
        self._failed = False
        self._reopen_attempts, self._reopen_error = 0, None
        self._thread = threading.Thread(target=self._reader, name=f"serial-reader {self.port}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._mark_failed()

    def _mark_failed(self) -> None:
        """Close the port for good and wake every caller waiting on the link."""
        with self._state_lock:
            self._close_port()
            self._failed = True
            self._link_up.notify_all()
        for slot in list(self._pending.values()):
            slot.event.set()

    @property
    def connected(self) -> bool:
        return self._serial is not None

    @property
    def failed(self) -> bool:
        """True once the link is closed or could not be reopened in time."""
        return self._failed

    def _open_port(self) -> None:
        import serial  # pyserial: the `hardware` extra

        try:
            ser = serial.Serial(self.port, self.config.baudrate, timeout=self.config.read_timeout_s, write_timeout=0.5)
        except serial.SerialException as exc:
            raise OSError(str(exc)) from exc
        ser.reset_input_buffer()  # whatever the device sent before we listened is stale
        with self._state_lock:
            self._serial = ser
            self._rx_seq = None
            self._decoder.reset()
            self._down_since = None
            self.generation += 1
            self._link_up.notify_all()

    def _close_port(self) -> None:
        if self._serial is not None:
            try:
                self._serial.close()
            except OSError:
                pass
            self._serial = None

    def wait_connected(self, timeout_s: float) -> None:
        """Block until the link is up; LinkLostError when it failed for good or on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._link_up:
            while self._serial is None:
                left = deadline - time.monotonic()
                if self._failed or left <= 0:
                    raise LinkLostError(f"serial link {self.port} is down")
                self._link_up.wait(left)

    # ---- sending ----------------------------------------------------------------------------
    def next_seq(self) -> int:
        with self._write_lock:
            seq, self._tx_seq = self._tx_seq, (self._tx_seq + 1) & 0xFFFF
            return seq

    def send(self, message: p.Message, seq: int | None = None) -> int:
        """Frame and write one message; returns its seq. A frame for a link that is down is
        dropped and counted: the head resends state when the link comes back."""
        if seq is None:
            seq = self.next_seq()
        self.write_raw(p.encode_frame(message, seq), frames=1, heartbeat=isinstance(message, p.Heartbeat))
        return seq

    def write_raw(self, data: bytes, frames: int = 0, heartbeat: bool = False) -> bool:
        """Write bytes as they are (fault tests use it to send malformed frames)."""
        with self._write_lock:
            ser = self._serial
            if ser is None:
                self.stats.dropped_tx += frames
                return False
            try:
                ser.write(data)
            except OSError as exc:  # pyserial's SerialException and SerialTimeoutException are OSErrors
                self.stats.dropped_tx += frames
                log.debug("write to %s failed: %s", self.port, exc)
                return False
            self._last_tx = time.monotonic()
            self.stats.frames_tx += frames
            self.stats.heartbeats_tx += int(heartbeat)
            self.stats.bytes_tx += len(data)
            return True

    def request(self, message: p.Message, timeout_s: float = 0.2, retries: int = 3) -> p.Frame:
        """Send and wait for the answer: ACK (or INFO for GET_INFO). Each retry is a new frame
        with a new seq (every request is idempotent). NACK raises DeviceNackError."""
        for attempt in range(retries + 1):
            self.wait_connected(timeout_s if attempt else max(timeout_s, self.config.reconnect_timeout_s))
            seq = self.next_seq()
            key = "info" if isinstance(message, p.GetInfo) else seq
            slot = self._pending[key] = _Pending()
            try:
                self.send(message, seq)
                slot.event.wait(timeout_s)
            finally:
                self._pending.pop(key, None)
            reply = slot.frame
            if reply is None:
                if self._failed:
                    raise LinkLostError(f"serial link {self.port} closed")
                log.info("no answer to %s (seq %d), attempt %d", type(message).__name__, seq, attempt + 1)
                continue
            if isinstance(reply.message, p.Nack):
                raise DeviceNackError(reply.message.code, reply.message.seq, reply.message.msg_type)
            return reply
        raise LinkTimeoutError(
            f"device did not answer {type(message).__name__} in {retries + 1} tries of {timeout_s:.3f} s"
        )

    # ---- receiving --------------------------------------------------------------------------
    def _reader(self) -> None:
        """The reader thread. Nothing a peer sends ends it: bad frames are counted, a handler's
        error is logged and counted. Any other error marks the link down and reopens it; and if
        the thread ends for good (not by close()) the link is marked failed, so no caller waits
        on a link that nobody reads."""
        try:
            while not self._stop.is_set() and not self._failed:
                try:
                    self._pump()
                except Exception as exc:  # a bug, not a fault of the peer: reconnect, as for a lost link
                    self.stats.reader_errors += 1
                    log.error("serial reader %s failed (%r): reopening the link", self.port, exc, exc_info=True)
                    self._lost(exc)
                    self._stop.wait(self.config.reconnect_interval_s)
        finally:
            if not self._stop.is_set() and not self._failed:
                log.error("serial reader %s ended: the link is marked failed", self.port)
                self._mark_failed()

    def _pump(self) -> None:
        """One pass of the reader: reopen or read, decode, dispatch, heartbeat."""
        import serial

        ser = self._serial
        if ser is None:
            self._try_reopen()
            return
        try:
            data = ser.read(max(1, ser.in_waiting))
        except (serial.SerialException, OSError, TypeError) as exc:
            self._lost(exc)
            return
        if data:
            now = time.perf_counter()
            self.stats.bytes_rx += len(data)
            for item in self._decoder.feed(data):
                self._dispatch(item, now)
        self._maybe_heartbeat()

    def _maybe_heartbeat(self) -> None:
        hb = self.config.heartbeat_s
        if hb and self.heartbeat_enabled and time.monotonic() - self._last_tx >= hb:
            self.send(p.Heartbeat())

    def _lost(self, exc: Exception) -> None:
        log.warning("serial link %s lost: %s", self.port, exc)
        with self._state_lock:
            self._close_port()
            self._down_since = time.monotonic()
            self.stats.disconnects += 1

    def _try_reopen(self) -> None:
        """One attempt to reopen the port; past reconnect_timeout_s the link fails for good, said
        once (with how often it was tried), and the reader ends."""
        down = self._down_since
        if down is not None and time.monotonic() - down > self.config.reconnect_timeout_s:
            with self._state_lock:
                self._failed = True
                self._link_up.notify_all()
            log.error(
                "serial link %s did not come back in %.1f s (%d attempts to reopen it, last: %s); giving up",
                self.port,
                self.config.reconnect_timeout_s,
                self._reopen_attempts,
                self._reopen_error,
            )
            return
        self._reopen_attempts += 1
        try:
            self._open_port()
        except OSError as exc:
            self._reopen_error = exc
            self._stop.wait(self.config.reconnect_interval_s)
            return
        self._reopen_attempts, self._reopen_error = 0, None
        self.stats.reconnects += 1
        log.info("serial link %s reopened", self.port)

    def _dispatch(self, item: p.Frame | p.ProtocolError, t_rx: float) -> None:
        if isinstance(item, ChecksumError):
            self.stats.crc_errors += 1
            return
        if isinstance(item, FramingError):
            self.stats.framing_errors += 1
            return
        if isinstance(item, p.ProtocolError):
            self.stats.protocol_errors += 1
            return
        if not self._accept_seq(item.seq):
            return
        self.stats.frames_rx += 1
        msg = item.message
        if isinstance(msg, (p.Ack, p.Nack)):
            self.stats.nacks += isinstance(msg, p.Nack)
            self._resolve(msg.seq, item)
        elif isinstance(msg, p.Info):
            self._resolve("info", item)
        elif isinstance(msg, p.Log):
            self.device_log.append(msg)
            device_log.log(_LOG_LEVELS[msg.level], "%s: %s", self.port, msg.message)
        if self.on_frame is not None:
            try:
                self.on_frame(item, t_rx)
            except Exception as exc:  # the handler's bug must not end the reader
                self.stats.handler_errors += 1
                log.error("frame handler failed on %s: %r", type(msg).__name__, exc, exc_info=True)

    def _resolve(self, key, frame: p.Frame) -> None:
        slot = self._pending.get(key)
        if slot is not None:
            slot.frame = frame
            slot.event.set()
        elif isinstance(frame.message, p.Nack):
            log.warning("device refused seq %d: %s", frame.message.seq, frame.message.code.name)

    def _accept_seq(self, seq: int) -> bool:
        """Track the device's sequence numbers; False for a duplicate or out-of-order frame.

        A frame far behind, or three consecutive ones a little behind, mean the device restarted
        its numbering: the tracking follows it."""
        last = self._rx_seq
        if last is None:
            self._rx_seq = seq
            return True
        d = (seq - last) & 0xFFFF
        if d == 0:
            self.stats.seq_duplicates += 1
            return False
        if d >= 0x8000:
            behind_run = self._behind_run + 1 if seq == (self._behind_last + 1) & 0xFFFF else 1
            self._behind_last, self._behind_run = seq, behind_run
            if 0x10000 - d <= REORDER_WINDOW and behind_run < 3:
                self.stats.seq_out_of_order += 1
                return False
            self.stats.seq_resyncs += 1
        elif d > 1:
            self.stats.seq_gaps += d - 1
        self._rx_seq = seq
        return True
