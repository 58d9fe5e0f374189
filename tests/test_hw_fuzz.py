"""Property tests of every decoder and codec of the serial link: whatever bytes a peer sends, only
the project's named errors (ProtocolError and its subclasses) come out, and the device never
drives a servo outside its limits. Noise, and valid-CRC mutants of real frames (mutated inside,
then re-checksummed and re-framed, so they get past the framing to the message decoders)."""

import math
import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hw_bridge import device, framing, vectors
from hw_bridge import protocol as p
from hw_bridge.errors import FramingError, ProtocolError

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
seeds = st.integers(0, 2**32 - 1)


def mutants(seed: int, n: int = 8) -> list[bytes]:
    rng = random.Random(seed)
    return [vectors.valid_crc_mutant(vectors.random_message(rng), rng.randrange(65536), rng) for _ in range(n)]


class RecordingServos:
    """A device backend that keeps every vector the core drives the servos to."""

    def __init__(self):
        self.driven: list[tuple[int, ...]] = []
        self.out = (0,) * p.N_MOTORS

    def drive(self, output):
        self.driven.append(tuple(output))
        self.out = tuple(output)

    def relax(self):
        pass

    def step(self):
        pass

    def applied(self):
        return self.out

    def read_imu(self):
        return None

    def i2c_errors(self):
        return 0


def assert_host_items(items):
    for item in items:
        assert isinstance(item, (p.Frame, ProtocolError)), item
        if isinstance(item, p.Frame):
            assert isinstance(item.message, p.Message)


# ---- host side ----------------------------------------------------------------------------------
@FUZZ
@given(st.binary(max_size=700), st.integers(1, 64))
def test_host_decoder_on_noise_yields_only_frames_and_named_errors(noise, chunk):
    dec = p.FrameDecoder()
    for i in range(0, len(noise), chunk):
        assert_host_items(dec.feed(noise[i : i + chunk]))
    # and it still takes a good frame afterwards
    (last,) = [x for x in dec.feed(b"\x00" + p.encode_frame(p.Heartbeat(), 9)) if isinstance(x, p.Frame)]
    assert last.seq == 9


@FUZZ
@given(seeds)
def test_host_decoder_on_valid_crc_mutants_yields_only_frames_and_named_errors(seed):
    dec = p.FrameDecoder()
    for frame in mutants(seed):
        assert_host_items(dec.feed(frame))


@FUZZ
@given(st.integers(0, 255), st.binary(max_size=p.MAX_TEXT + 60))
def test_decode_body_of_any_type_and_bytes_raises_only_protocol_errors(msg_type, body):
    try:
        msg = p.decode_body(msg_type, body)
    except ProtocolError:
        return
    assert isinstance(msg, p.Message) and msg.TYPE == msg_type


def test_every_log_level_byte_decodes_or_is_a_protocol_error():
    """The issue's reproduction, for all 256 level bytes."""
    for level in range(256):
        packet = p.HEADER.pack(1, p.MsgType.LOG, 0) + bytes([level]) + b"x"
        (item,) = p.FrameDecoder().feed(framing.cobs_encode(packet + p.CRC.pack(framing.crc16(packet))) + b"\x00")
        assert isinstance(item, p.Frame) == (level in set(p.LogLevel)), (level, item)


@FUZZ
@given(st.binary(min_size=1, max_size=300).map(lambda b: b.replace(b"\x00", b"\x01")), seeds)
def test_noise_before_a_frame_never_costs_the_frame(noise, seed):
    message = vectors.random_message(random.Random(seed))
    out = p.FrameDecoder().feed(noise + p.encode_frame(message, 5))
    assert isinstance(out[-1], p.Frame) and out[-1].seq == 5, out


# ---- codecs -------------------------------------------------------------------------------------
@FUZZ
@given(st.binary(max_size=600))
def test_cobs_decode_of_noise_is_bytes_or_a_framing_error(data):
    try:
        out = framing.cobs_decode(data.replace(b"\x00", b""))
    except FramingError:
        return
    assert isinstance(out, bytes) and len(out) <= len(data)


@FUZZ
@given(st.binary(max_size=600))
def test_cobs_round_trips(data):
    enc = framing.cobs_encode(data)
    assert 0 not in enc and framing.cobs_decode(enc) == data


@FUZZ
@given(st.binary(max_size=300))
def test_decode_packet_raises_only_protocol_errors(packet):
    with_crc = packet[:-2] + p.CRC.pack(framing.crc16(packet[:-2]))  # the CRC right: the body decides
    for candidate in (packet, with_crc):
        try:
            frame = p.decode_packet(candidate)
        except ProtocolError:
            continue
        assert isinstance(frame, p.Frame)


extreme = st.one_of(
    st.integers(-(2**70), 2**70),
    st.sampled_from([2**63, -(2**63) - 1, 2**15, -(2**15) - 1, 2**16, 2**32]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, 1e300, -1e300, 5.5]),
    st.text(max_size=3),
    st.binary(max_size=3),
    st.complex_numbers(max_magnitude=10),
    st.none(),
)


@FUZZ
@given(st.lists(extreme, min_size=0, max_size=12), st.integers(0, 13))
def test_messages_with_extreme_fields_are_built_and_encoded_or_refused_by_name(values, which):
    """Every message type with extreme values: ProtocolError, or a frame that decodes back."""
    builders = [
        lambda v: p.SetTargets(v[:9]),
        lambda v: p.SetLimits(v[:9], v[:9], v[:9]),
        lambda v: p.Config(*v[:3]),
        lambda v: p.State(*v[:2], v[:9], v[:9], *v[:5]),
        lambda v: p.Imu(v[0] if v else 0, v[:6], v[:2], v[-1] if v else 0),
        lambda v: p.Ack(*v[:2]),
        lambda v: p.Nack(*v[:3]),
        lambda v: p.Log(v[0] if v else 0, v[-1] if v else ""),
        lambda v: p.Info(*v[:5], v[-1] if v else ""),
    ]
    try:
        msg = builders[which % len(builders)](values)
        frame = p.encode_frame(msg, 1)
    except (ProtocolError, TypeError) as exc:  # TypeError: a wrong number of arguments, a caller bug
        if isinstance(exc, TypeError):
            assert "argument" in str(exc), exc
        return
    assert isinstance(p.decode_frame(frame), p.Frame)


# ---- device side (the Python twin of the firmware) -------------------------------------------------
def run_device(stream: list[bytes]) -> tuple[device.DeviceCore, RecordingServos, list[bytes]]:
    servos = RecordingServos()
    core = device.DeviceCore(servos, "fuzz", 0)
    out, now = [], 0
    enable = [p.encode_frame(p.GetInfo(), 0), p.encode_frame(p.Enable(), 1)]
    for data in enable + stream:
        now += 3000
        out += core.receive_bytes(data, now)
        out += core.tick(now, 500)
    return core, servos, out


def assert_device_sane(core, servos, out):
    for frame in out:  # the device only ever sends frames the host can read
        decoded = p.decode_frame(frame)
        assert decoded.msg_type in p.MESSAGES and decoded.msg_type >= 0x81
    for values in servos.driven:
        for i, v in enumerate(values):
            assert device.HARD_LO[i] <= v <= device.HARD_HI[i], values


@FUZZ
@given(st.lists(st.binary(max_size=300), max_size=6))
def test_device_core_on_noise_answers_sanely_and_keeps_the_servos_in_limits(noise):
    assert_device_sane(*run_device(noise))


@FUZZ
@given(st.binary(min_size=1, max_size=300).map(lambda b: b.replace(b"\x00", b"\x01")))
def test_device_takes_a_command_right_after_line_noise(noise):
    core, servos, out = run_device([noise + p.encode_frame(p.Config(100, 500, 1), 7)])
    acks = [f.message for f in map(p.decode_frame, out) if isinstance(f.message, p.Ack)]
    assert p.Ack(7, p.MsgType.CONFIG) in acks


@FUZZ
@given(seeds)
def test_device_core_on_valid_crc_mutants_answers_sanely_and_keeps_the_servos_in_limits(seed):
    assert_device_sane(*run_device(mutants(seed)))
