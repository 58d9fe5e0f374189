"""Shared test vectors: the Python codec writes them, the firmware's C++ core must agree.

`python -m hw_bridge.vectors` rewrites hw_bridge/firmware/test/vectors.txt (the committed set);
tests/test_hw_firmware.py checks that file is what the codec makes now, runs the C++ harness over
it, and over a fresh random set. Line format: see firmware/test/harness.cpp.
"""

from __future__ import annotations

import random
import struct
import sys
from pathlib import Path

from hw_bridge import framing
from hw_bridge import protocol as p

VECTORS_PATH = Path(__file__).parent / "firmware" / "test" / "vectors.txt"


def f32(x: float) -> float:
    """x rounded to the nearest float32, as the wire carries it."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def float_field(x: float) -> str:
    """A float32 as the vectors write it: its bits in hex after an "f"."""
    return "f{:08x}".format(*struct.unpack("<I", struct.pack("<f", x)))


def _field(v) -> str:
    return float_field(v) if isinstance(v, float) else str(int(v))


def msg_line(message: p.Message, seq: int) -> str:
    frame = p.encode_frame(message, seq)
    fields = [_field(v) for v in message.fields()]
    if message.TEXT_TAIL:
        fields.append("t" + message.text().encode("utf-8")[: p.MAX_TEXT].hex())
    return " ".join(["msg", f"{message.TYPE:02x}", str(seq), frame.hex(), *fields])


def reject_reason(frame: bytes) -> str:
    """Why the receive path refuses a frame: framing | short | long | crc | ok."""
    try:
        packet = framing.cobs_decode(frame.strip(b"\x00"))
    except p.ProtocolError:
        return "framing"
    if len(packet) < p.HEADER.size + p.CRC.size:
        return "short"
    if len(packet) > framing.MAX_PACKET:
        return "long"
    (crc,) = p.CRC.unpack_from(packet, len(packet) - 2)
    return "ok" if framing.crc16(packet[:-2]) == crc else "crc"


def random_message(rng: random.Random) -> p.Message:
    i16 = lambda: rng.randint(-32768, 32767)
    u8, u16 = (lambda: rng.randint(0, 255)), (lambda: rng.randint(0, 65535))
    u32 = lambda: rng.getrandbits(32)
    nine = lambda: tuple(i16() for _ in range(9))
    text = lambda: "".join(rng.choice("abcXYZ 0123456789_:->,.") for _ in range(rng.randint(0, p.MAX_TEXT)))
    makers = (
        lambda: p.SetTargets(nine()),
        lambda: p.SetLimits(nine(), nine(), tuple(u8() for _ in range(9))),
        p.Enable,
        p.Relax,
        p.EmergencyStop,
        p.Heartbeat,
        p.GetInfo,
        lambda: p.Config(u16(), u16(), u8()),
        lambda: p.State(u32(), u32(), nine(), nine(), u16(), u16(), u16(), u16(), u16()),
        lambda: p.Imu(u32(), tuple(f32(rng.uniform(-180, 180)) for _ in range(6)), (u8(), u8()), u32()),
        lambda: p.Ack(u16(), u8()),
        lambda: p.Nack(u16(), u8(), rng.choice(list(p.NackCode))),
        lambda: p.Log(rng.choice(list(p.LogLevel)), text()),
        lambda: p.Info(u8(), u8(), u8(), u8(), u16(), text()),
    )
    return rng.choice(makers)()


def reframe(packet: bytes) -> bytes:
    """A packet (CRC included, maybe wrong) with its CRC recomputed, COBS-encoded and delimited:
    whatever the packet says, it passes the framing and CRC checks."""
    inner = packet[: -p.CRC.size] if len(packet) >= p.CRC.size else packet
    return b"\x00" + framing.cobs_encode(inner + p.CRC.pack(framing.crc16(inner))) + b"\x00"


def valid_crc_mutant(message: p.Message, seq: int, rng: random.Random) -> bytes:
    """A real frame of `message` with its inner bytes mutated (flips, replacements, insertions,
    deletions, truncation), then re-checksummed and re-framed, so the mutant reaches the decoders."""
    packet = bytearray(p.encode_packet(message, seq)[: -p.CRC.size])
    for _ in range(rng.randint(1, 4)):
        op = rng.choice(("flip", "set", "insert", "delete", "truncate", "type", "level"))
        i = rng.randrange(len(packet) + 1)
        if op == "flip" and i < len(packet):
            packet[i] ^= 1 << rng.randrange(8)
        elif op == "set" and i < len(packet):
            packet[i] = rng.choice((0x00, 0xFF, 0x7F, 0x80, rng.randrange(256)))
        elif op == "insert":
            packet[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        elif op == "delete" and i < len(packet):
            del packet[i : i + rng.randint(1, 4)]
        elif op == "truncate":
            del packet[i:]
        elif op == "type" and len(packet) > 1:
            packet[1] = rng.choice(list(p.MsgType) + [0x00, 0x09, 0x80, 0x87, 0xFF])
        elif op == "level" and len(packet) > p.HEADER.size:  # the first body byte: LOG's level
            packet[p.HEADER.size] = rng.randrange(256)
    return reframe(bytes(packet) + b"\x00\x00")


def vector_lines(seed: int = 0, n_random: int = 300) -> list[str]:
    rng = random.Random(seed)
    lines = [f"# DIJIT protocol v{p.PROTOCOL_VERSION} test vectors from hw_bridge/vectors.py (seed {seed})"]
    # CRC-16/CCITT-FALSE check value and edge cases
    for data in (b"123456789", b"", b"\x00", b"\xff" * 32, bytes(range(256))):
        lines.append(f"crc {data.hex() or '-'} {framing.crc16(data):04x}")
    # COBS edge cases around the 254-byte block
    cases = [
        b"",
        b"\x00",
        b"\x00\x00",
        b"\x11\x22\x00\x33",
        b"\x11\x00\x00\x00",
        bytes(range(1, 255)),
        bytes(range(0, 255)),
        bytes(range(1, 256)),
        bytes(range(2, 256)) + b"\x00",
        bytes(range(3, 256)) + b"\x00\x01",
        bytes(range(1, 255)) + b"\x00",
    ]
    for _ in range(20):
        cases.append(bytes(rng.choice((0, rng.randint(1, 255))) for _ in range(rng.randint(0, 300))))
    for data in cases:
        lines.append(f"cobs {data.hex() or '-'} {framing.cobs_encode(data).hex()}")
    # One of each message with typical values, then random ones
    typical = [
        p.SetTargets((10, -5, 0, 12, -4, 1, 90, -30, 30)),
        p.SetLimits((-40, -46, -10, -40, -46, -10, -135, -60, -60), (40, 46, 10, 40, 46, 10, 135, 60, 60), (30,) * 9),
        p.Enable(),
        p.Relax(),
        p.EmergencyStop(),
        p.Heartbeat(),
        p.GetInfo(),
        p.Config(250, 2000, 1),
        p.State(1234, 20567000, (1,) * 9, (2,) * 9, 0x0003, 77, 850, 0, 3),
        p.Imu(1234, tuple(f32(x) for x in (0.5, -12.25, 3.0, 0.0, 7.125, -1.5)), (3, 2), 20566000),
        p.Ack(77, p.MsgType.CONFIG),
        p.Nack(78, p.MsgType.SET_TARGETS, p.NackCode.STALE_SEQ),
        p.Log(p.LogLevel.WARNING, "clamped left_pan 55->40"),
        p.Info(1, 1, 0, 9, 16667, "dijit-unit-01"),
    ]
    for seq, msg in enumerate(typical):
        lines.append(msg_line(msg, seq * 4099 % 65536))
    for _ in range(n_random):
        lines.append(msg_line(random_message(rng), rng.randint(0, 65535)))

    # Frames the receiver must refuse
    def framed(cobs: bytes) -> bytes:
        return b"\x00" + bytes(cobs) + b"\x00"

    good = p.encode_frame(p.SetTargets((1,) * 9), 5)[1:-1]  # the COBS bytes between the delimiters
    bad = [framed(good[:-5]), framed(good[:3]), framed(bytes([good[0] ^ 0x01]) + good[1:])]
    flipped = bytearray(good)
    flipped[7] ^= 0x40
    bad.append(framed(flipped))
    bad.append(framed(framing.cobs_encode(b"\x01\x02\x03")))  # shorter than header + CRC
    bad.append(framed(framing.cobs_encode(b"\x00" + bytes(range(1, 255)))))  # 255-byte packet
    for _ in range(30):
        noisy = bytearray(p.encode_frame(random_message(rng), rng.randint(0, 65535))[1:-1])
        noisy[rng.randrange(len(noisy))] = rng.randint(1, 255)
        bad.append(framed(noisy))
    for frame in bad:
        reason = reject_reason(frame)
        if reason != "ok":
            lines.append(f"bad {frame.hex()} {reason}")
    return lines


def write_vectors(path: Path = VECTORS_PATH, **kwargs) -> Path:
    path.write_text("\n".join(vector_lines(**kwargs)) + "\n")
    return path


if __name__ == "__main__":
    print(write_vectors(Path(sys.argv[1]) if len(sys.argv) > 1 else VECTORS_PATH))
