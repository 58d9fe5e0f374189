"""The pyserial transport over a real pseudo-terminal, the far end played by the test."""

import logging
import os
import select
import time
import tty

import pytest

from hw_bridge import protocol as p
from hw_bridge.errors import DeviceNackError, LinkLostError, LinkTimeoutError
from hw_bridge.transport import SerialTransport, TransportConfig


class FarEnd:
    """The device side of a pty: reads the host's frames, writes raw bytes back."""

    def __init__(self, link: str):
        self.link = link
        self.decoder = p.FrameDecoder()
        self.plug()

    def plug(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        if os.path.lexists(self.link):
            os.unlink(self.link)
        os.symlink(os.ttyname(self.slave), self.link)

    def unplug(self):
        os.close(self.master)
        os.close(self.slave)
        os.unlink(self.link)

    def frames(self, timeout=0.3, want=1) -> list[p.Frame]:
        out, deadline = [], time.monotonic() + timeout
        while len(out) < want and time.monotonic() < deadline:
            ready, _, _ = select.select([self.master], [], [], max(0.0, deadline - time.monotonic()))
            if ready:
                out += [f for f in self.decoder.feed(os.read(self.master, 4096)) if isinstance(f, p.Frame)]
        return out

    def send(self, message, seq):
        os.write(self.master, p.encode_frame(message, seq))


@pytest.fixture
def far(tmp_path):
    end = FarEnd(str(tmp_path / "ttyTEST"))
    yield end
    if os.path.lexists(end.link):
        end.unplug()


@pytest.fixture
def transport(far):
    t = SerialTransport(far.link, TransportConfig(heartbeat_s=0, reconnect_timeout_s=1.0))
    t.open()
    yield t
    t.close()


def answer_next(far, reply):
    (frame,) = far.frames()
    far.send(reply(frame), 0)
    return frame


def test_request_gets_its_ack(far, transport):
    import threading

    got = {}
    th = threading.Thread(target=lambda: got.update(f=answer_next(far, lambda f: p.Ack(f.seq, f.msg_type))))
    th.start()
    reply = transport.request(p.Config(100, 500, 1))
    th.join()
    assert isinstance(reply.message, p.Ack) and reply.message.seq == got["f"].seq
    assert got["f"].message == p.Config(100, 500, 1)


def test_nack_raises_a_named_error(far, transport):
    import threading

    th = threading.Thread(target=lambda: answer_next(far, lambda f: p.Nack(f.seq, f.msg_type, p.NackCode.BAD_CONFIG)))
    th.start()
    with pytest.raises(DeviceNackError, match="BAD_CONFIG") as info:
        transport.request(p.Config(1, 1, 1))
    th.join()
    assert info.value.code is p.NackCode.BAD_CONFIG


def test_unanswered_request_is_retried_with_new_seqs_then_times_out(far, transport):
    t0 = time.monotonic()
    with pytest.raises(LinkTimeoutError, match="3 tries"):
        transport.request(p.Enable(), timeout_s=0.05, retries=2)
    assert time.monotonic() - t0 >= 0.15  # each try waited its timeout (how much longer is the host's load)
    seqs = [f.seq for f in far.frames(want=3)]
    assert len(set(seqs)) == 3 and all(isinstance(f.message, p.Enable) for f in far.frames(timeout=0.05, want=0))


def test_device_sequence_faults_are_counted_and_stale_frames_dropped(far, transport):
    seen = []
    transport.on_frame = lambda frame, t: seen.append(frame.seq)
    # a duplicate, 2 lost, one out of order; then the device restarts its numbering at 0
    for seq in (10, 11, 11, 14, 13, 15, 0, 1, 2, 3, 40000, 40001):
        far.send(p.Heartbeat(), seq)
    time.sleep(0.2)
    s = transport.stats
    assert seen == [10, 11, 14, 15, 2, 3, 40000, 40001]
    assert (s.seq_duplicates, s.seq_gaps, s.seq_out_of_order, s.seq_resyncs) == (1, 2, 3, 2)


def test_corrupted_frames_are_counted(far, transport):
    frame = bytearray(p.encode_frame(p.Heartbeat(), 1))
    frame[3] ^= 0x20
    os.write(far.master, bytes(frame) + b"\x05\x01\x02\x00" + p.encode_frame(p.Heartbeat(), 2))
    time.sleep(0.2)
    s = transport.stats
    assert s.crc_errors + s.framing_errors == 2 and s.frames_rx == 1


def test_device_log_lines_reach_python_logging(far, transport, caplog):
    with caplog.at_level(logging.WARNING, logger="hw_bridge.device"):
        far.send(p.Log(p.LogLevel.WARNING, "watchdog: host silent 300 ms"), 1)
        time.sleep(0.2)
    assert "watchdog: host silent 300 ms" in caplog.text
    assert transport.device_log[-1].message == "watchdog: host silent 300 ms"


def test_heartbeat_when_idle(far):
    t = SerialTransport(far.link, TransportConfig(heartbeat_s=0.05))
    t.open()
    try:
        frames = far.frames(timeout=0.5, want=100)
    finally:
        t.close()
    # at most one a period (a loaded host sends fewer, never more); the rate itself is a benchmark's
    assert 2 <= len(frames) <= 12 and all(isinstance(f.message, p.Heartbeat) for f in frames)


def test_reconnects_when_the_port_comes_back(far, transport):
    gen = transport.generation
    far.unplug()
    time.sleep(0.15)
    assert not transport.connected and transport.stats.disconnects == 1
    assert not transport.write_raw(p.encode_frame(p.Heartbeat(), 1), frames=1)
    assert transport.stats.dropped_tx == 1
    far.plug()
    transport.wait_connected(1.0)
    assert transport.generation == gen + 1 and transport.stats.reconnects == 1
    transport.send(p.Heartbeat())
    assert isinstance(far.frames()[0].message, p.Heartbeat)


def test_gives_up_when_the_port_stays_away(far, transport):
    far.unplug()
    time.sleep(1.4)
    assert transport.failed
    with pytest.raises(LinkLostError):
        transport.request(p.Enable(), timeout_s=0.05)


def test_open_fails_with_a_named_error_for_a_missing_port(tmp_path):
    t = SerialTransport(str(tmp_path / "nothing"))
    with pytest.raises(LinkLostError, match="cannot open"):
        t.open(timeout_s=0.1)


# ---- the reader thread survives the peer, and a reader failure is never silent ----------------
def bad_log_frame(level: int = 9, seq: int = 1) -> bytes:
    """A CRC-valid LOG frame with a log level the protocol does not have (issue 9, defect 1)."""
    packet = p.HEADER.pack(p.PROTOCOL_VERSION, p.MsgType.LOG, seq) + bytes([level]) + b"x"
    return p.cobs_encode(packet + p.CRC.pack(p.crc16(packet))) + b"\x00"


def wait_for(predicate, timeout=1.0):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.01)
    return predicate()


def test_a_frame_with_an_unknown_log_level_is_counted_and_the_link_lives_on(far, transport):
    seen = []
    transport.on_frame = lambda frame, t: seen.append(frame.seq)
    os.write(far.master, bad_log_frame(9, 1))
    far.send(p.Log(p.LogLevel.INFO, "still here"), 2)
    assert wait_for(lambda: seen == [2])
    assert transport.stats.protocol_errors == 1 and transport.connected and not transport.failed
    assert transport._thread.is_alive()


def test_a_failing_frame_handler_is_counted_and_the_reader_goes_on(far, transport):
    seen = []

    def handler(frame, t):
        if frame.seq == 1:
            raise RuntimeError("handler bug")
        seen.append(frame.seq)

    transport.on_frame = handler
    far.send(p.Heartbeat(), 1)
    far.send(p.Heartbeat(), 2)
    assert wait_for(lambda: seen == [2])
    assert transport.stats.handler_errors == 1 and transport.connected


class _FailingDecoder:
    """Wraps the transport's decoder and raises once: a bug inside the reader thread itself."""

    def __init__(self, inner, error: BaseException):
        self.inner, self.error, self.raised = inner, error, False

    def feed(self, data):
        if not self.raised:
            self.raised = True
            raise self.error
        return self.inner.feed(data)

    def reset(self):
        self.inner.reset()


def test_an_error_inside_the_reader_takes_the_link_down_and_it_reconnects(far, transport, caplog):
    gen = transport.generation
    transport._decoder = _FailingDecoder(transport._decoder, RuntimeError("injected reader bug"))
    with caplog.at_level(logging.ERROR, logger="hw_bridge.transport"):
        far.send(p.Heartbeat(), 1)
        assert wait_for(lambda: transport.generation == gen + 1)
    assert "injected reader bug" in caplog.text
    s = transport.stats
    assert (s.reader_errors, s.disconnects, s.reconnects) == (1, 1, 1)
    seen = []
    transport.on_frame = lambda frame, t: seen.append(frame.seq)
    far.send(p.Heartbeat(), 7)  # the reopened link reads again
    assert wait_for(lambda: seen == [7])
    transport.send(p.Heartbeat())
    assert isinstance(far.frames()[0].message, p.Heartbeat)


class _ReaderKilled(BaseException):
    """Not an Exception: it ends the reader thread, as nothing the reader catches would."""


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_reader_thread_that_dies_marks_the_link_failed(far, transport):
    transport._decoder = _FailingDecoder(transport._decoder, _ReaderKilled())
    far.send(p.Heartbeat(), 1)
    transport._thread.join(1.0)
    assert not transport._thread.is_alive()
    assert transport.failed and not transport.connected
    sent = transport.stats.frames_tx
    with pytest.raises(LinkLostError):  # before sending: no caller waits on a link nobody reads
        transport.request(p.Enable(), timeout_s=0.05)
    assert transport.stats.frames_tx == sent


@pytest.fixture(scope="module")
def emulated():
    """A HardwareHead on a virtual Teensy (SimHead behind a real pty)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from dijit_gym.sim import SimHead
    from hw_bridge.cameras import NoCameras
    from hw_bridge.emulator import VirtualTeensy
    from hw_bridge.head import HardwareHead

    sim = SimHead("nominal")
    with VirtualTeensy(sim) as teensy, HardwareHead(teensy.port, NoCameras(sim.image_size)) as head:
        yield head, teensy
    sim.close()


def test_the_head_rides_out_a_bad_log_frame_from_the_virtual_teensy(emulated):
    head, teensy = emulated
    head.tick()
    errors = head.transport.stats.protocol_errors
    teensy._write([bad_log_frame(9, 60000)])  # the device sends it, as a faulty firmware would
    for k in range(10):
        head.send_motor_command([k, 0, 0, k, 0, 0, 0, 0, 0])
        assert head.tick().motor_applied[0] == k
    assert head.transport.stats.protocol_errors == errors + 1 and teensy.audit.unsafe == 0


def test_the_head_rides_out_a_reader_failure_over_the_virtual_teensy(emulated):
    head, teensy = emulated
    head.tick()
    gen, errors = head.transport.generation, head.transport.stats.reader_errors
    head.transport._decoder = _FailingDecoder(head.transport._decoder, RuntimeError("injected reader bug"))
    assert wait_for(lambda: head.transport.generation == gen + 1, timeout=2.0)
    for k in range(5):  # the head repeats its handshake on the reopened link, then goes on
        head.send_motor_command([-k, 0, 0, -k, 0, 0, 0, 0, 0])
        assert head.tick().motor_applied[0] == -k
    assert head.transport.stats.reader_errors == errors + 1 and teensy.audit.unsafe == 0


def test_a_link_that_stays_away_is_reported_once_and_the_reader_ends(far, caplog):
    t = SerialTransport(far.link, TransportConfig(heartbeat_s=0, reconnect_timeout_s=0.3, reconnect_interval_s=0.02))
    t.open()
    try:
        with caplog.at_level(logging.INFO, logger="hw_bridge.transport"):
            far.unplug()
            assert wait_for(lambda: t.failed, timeout=2.0)
            time.sleep(0.5)  # the old reader logged again every reconnect interval from here on
        t._thread.join(1.0)
        assert not t._thread.is_alive()
    finally:
        t.close()
    gave_up = [r for r in caplog.records if "did not come back" in r.getMessage()]
    assert len(gave_up) == 1 and "attempts to reopen it" in gave_up[0].getMessage()
    assert gave_up[0].levelno == logging.ERROR
