"""The wire protocol as pure functions: CRC, COBS, messages, frames, the stream decoder."""

import random

import pytest

from hw_bridge import framing, vectors
from hw_bridge import protocol as p
from hw_bridge.errors import ChecksumError, FramingError, ProtocolError


def test_crc16_ccitt_false_check_value():
    assert framing.crc16(b"123456789") == 0x29B1  # the catalogue's check value
    assert framing.crc16(b"") == 0xFFFF


def bitwise_crc16_ccitt_false(data: bytes, crc: int = 0xFFFF) -> int:
    """The reference: poly 0x1021 shifted in bit by bit, MSB first (Williams' catalogue)."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def test_crc16_equals_the_bitwise_reference_on_many_inputs():
    rng = random.Random(11)
    cases = [b"", b"\x00", b"\xff" * 300, bytes(range(256))]
    cases += [rng.randbytes(rng.randint(0, 300)) for _ in range(3000)]
    for data in cases:
        assert framing.crc16(data) == bitwise_crc16_ccitt_false(data), data.hex()
    for data in cases[:200]:  # a running CRC, resumed from a partial one
        cut = len(data) // 2
        assert framing.crc16(data[cut:], framing.crc16(data[:cut])) == bitwise_crc16_ccitt_false(data)


@pytest.mark.parametrize(
    "data, encoded",
    [  # the examples of Cheshire & Baker's paper / the usual COBS table
        (b"", b"\x01"),
        (b"\x00", b"\x01\x01"),
        (b"\x00\x00", b"\x01\x01\x01"),
        (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
        (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
        (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
        (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255))),
        (bytes(range(0, 255)), b"\x01\xff" + bytes(range(1, 255))),
        (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
    ],
)
def test_cobs_known_vectors(data, encoded):
    assert framing.cobs_encode(data) == encoded
    assert framing.cobs_decode(encoded) == data


def test_cobs_round_trips_random_data_and_never_emits_zero():
    rng = random.Random(3)
    for _ in range(300):
        data = bytes(rng.choice((0, 0, rng.randint(1, 255))) for _ in range(rng.randint(0, 600)))
        enc = framing.cobs_encode(data)
        assert 0 not in enc
        assert framing.cobs_decode(enc) == data


@pytest.mark.parametrize("bad", [b"\x05\x11\x22", b"\x03\x11\x00\x22", b"\x00"])
def test_cobs_decode_rejects_broken_frames(bad):
    with pytest.raises(FramingError):
        framing.cobs_decode(bad)


def every_message():
    return [
        p.SetTargets((10, -5, 0, 12, -4, 1, 90, -30, 30)),
        p.SetLimits((-40,) * 9, (40,) * 9, (30,) * 9),
        p.Enable(),
        p.Relax(),
        p.EmergencyStop(),
        p.Heartbeat(),
        p.GetInfo(),
        p.Config(100, 500, 2),
        p.State(7, 123456, (1,) * 9, (2,) * 9, p.StateFlag.ENABLED | p.StateFlag.CLAMPED, 9, 400, 1, 2),
        p.Imu(7, tuple(vectors.f32(x) for x in (0.1, -0.2, 0.3, 1.5, -2.5, 3.5)), (3, 1), 123000),
        p.Ack(5, p.MsgType.CONFIG),
        p.Nack(6, p.MsgType.SET_TARGETS, p.NackCode.ESTOPPED),
        p.Log(p.LogLevel.WARNING, "clamped left_pan 55->40"),
        p.Info(1, 1, 0, 9, 16667, "unit-7"),
    ]


@pytest.mark.parametrize("message", every_message(), ids=lambda m: type(m).__name__)
def test_every_message_round_trips_through_a_frame(message):
    frame = p.encode_frame(message, 0xFFFE)
    assert frame[0] == frame[-1] == 0 and 0 not in frame[1:-1]  # a delimiter before and after
    decoded = p.decode_frame(frame)
    assert decoded.seq == 0xFFFE and decoded.message == message and decoded.version == p.PROTOCOL_VERSION


def test_packet_layout_is_little_endian_with_header_and_crc():
    packet = p.encode_packet(p.SetTargets((1, -1, 0, 0, 0, 0, 0, 0, 258)), 0x1234)
    assert packet[:4] == bytes([p.PROTOCOL_VERSION, 0x01, 0x34, 0x12])
    assert packet[4:8] == b"\x01\x00\xff\xff"  # int16 1, -1
    assert packet[-4:-2] == b"\x02\x01"  # int16 258
    assert int.from_bytes(packet[-2:], "little") == framing.crc16(packet[:-2])


def test_a_flipped_bit_is_a_checksum_error():
    packet = bytearray(p.encode_packet(p.Heartbeat(), 3))
    packet[2] ^= 0x01
    with pytest.raises(ChecksumError):
        p.decode_packet(bytes(packet))


@pytest.mark.parametrize(
    "packet, reason",
    [
        (bytes([9, 0x06, 0, 0]), "protocol version 9"),
        (bytes([1, 0x7F, 0, 0]), "unknown message type"),
        (bytes([1, 0x01, 0, 0, 1, 2]), "body of 2 bytes"),
    ],
)
def test_decode_names_what_is_wrong(packet, reason):
    packet += framing.crc16(packet).to_bytes(2, "little")
    with pytest.raises(ProtocolError, match=reason):
        p.decode_packet(packet)


def test_values_outside_the_wire_format_are_refused():
    with pytest.raises(ProtocolError, match="does not fit"):
        p.encode_packet(p.SetTargets((40000,) + (0,) * 8), 1)
    with pytest.raises(ProtocolError, match="9 motor values"):
        p.SetTargets((1, 2, 3))


def test_decoder_resynchronises_after_garbage_and_counts_each_bad_frame():
    good = [p.encode_frame(p.Ack(i, 1), i) for i in range(3)]
    stream = b"\x00\x00" + good[0] + b"\x13\x37\x42\x00" + good[1][:6] + b"\x00" + good[2]
    out = p.FrameDecoder().feed(stream)
    assert [type(x).__name__ for x in out] == ["Frame", "FramingError", "FramingError", "Frame"]
    assert [x.seq for x in out if isinstance(x, p.Frame)] == [0, 2]


def test_decoder_takes_frames_split_across_reads():
    frame = p.encode_frame(p.State(1, 2, (3,) * 9, (4,) * 9, 0, 5, 6, 7, 8), 77)
    dec = p.FrameDecoder()
    got = [x for i in range(len(frame)) for x in dec.feed(frame[i : i + 1])]
    assert len(got) == 1 and got[0].seq == 77


def test_decoder_drops_an_overlong_frame_once_then_recovers():
    dec = p.FrameDecoder()
    out = dec.feed(b"\x01" * 1000) + dec.feed(b"\x01" * 1000 + b"\x00" + p.encode_frame(p.Heartbeat(), 4))
    assert [type(x).__name__ for x in out] == ["FramingError", "Frame"]


@pytest.mark.parametrize("message", every_message(), ids=lambda m: type(m).__name__)
def test_line_noise_before_a_frame_spoils_only_itself(message):
    """Stray bytes (no delimiter) right before a frame end at its leading delimiter (issue 9, 3)."""
    rng = random.Random(len(p.encode_frame(message, 1)))
    noise = bytes(rng.randint(1, 255) for _ in range(rng.randint(1, 60)))
    out = p.FrameDecoder().feed(noise + p.encode_frame(message, 1))
    assert isinstance(out[-1], p.Frame) and out[-1].message == message
    assert all(isinstance(x, ProtocolError) for x in out[:-1])


def test_empty_frames_between_delimiters_are_nothing():
    dec = p.FrameDecoder()
    assert dec.feed(b"\x00" * 10) == []
    out = dec.feed(b"\x00\x00" + p.encode_frame(p.Heartbeat(), 3) + b"\x00\x00" + p.encode_frame(p.Heartbeat(), 4))
    assert [x.seq for x in out] == [3, 4]


@pytest.mark.parametrize(
    "seq, last, newer",
    [
        (1, 0, True),
        (0, 0, False),
        (0, 65535, True),
        (65535, 0, False),
        (40000, 10, False),
        (100, 60000, True),
    ],
)
def test_sequence_numbers_compare_modulo_2_16(seq, last, newer):
    assert p.seq_newer(seq, last) is newer


def test_committed_vectors_are_what_the_codec_makes_now():
    """The file the C++ core is checked against must not drift from the Python codec."""
    assert vectors.VECTORS_PATH.read_text() == "\n".join(vectors.vector_lines()) + "\n", (
        "run `python -m hw_bridge.vectors` and commit the result (and check the firmware still agrees)"
    )
