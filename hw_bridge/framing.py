"""Byte-level framing of the DIJIT serial link: CRC-16/CCITT-FALSE and COBS, pure functions.

COBS (consistent overhead byte stuffing) removes every zero byte from a packet, so a single
zero can delimit frames and a receiver resynchronises at the next zero after any corruption.
Senders put a zero before each frame as well as after it, so stray bytes on the line end at that
zero instead of joining the frame; the splitter skips the empty frame between two zeros.
"""

from __future__ import annotations

import binascii

from hw_bridge.errors import FramingError

MAX_PACKET = 254  # header + body + CRC; COBS adds one byte and the two delimiters: 257 on the wire


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor):
    crc16(b"123456789") == 0x29B1. The standard library's CRC-CCITT, in C."""
    return binascii.crc_hqx(data, crc)


def cobs_encode(data: bytes) -> bytes:
    """Consistent overhead byte stuffing: the result has no zero byte (delimiter not added).

    Canonical form: a final run of exactly 254 non-zero bytes ends without a 0x01 block."""
    out = bytearray()
    blocks = bytes(data).split(b"\x00")
    last = len(blocks) - 1
    for i, block in enumerate(blocks):
        while len(block) >= 254:
            out.append(0xFF)
            out += block[:254]
            block = block[254:]
            if not block and i == last:
                return bytes(out)
        out.append(len(block) + 1)
        out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of `cobs_encode` (delimiter already removed); raises FramingError."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        end = i + code
        if code == 0:
            raise FramingError("zero byte inside a COBS frame")
        if end > n:
            raise FramingError(f"COBS block of {code - 1} bytes overruns the frame ({n - i - 1} left)")
        block = data[i + 1 : end]
        if 0 in block:
            raise FramingError("zero byte inside a COBS block")
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


class FrameSplitter:
    """Splits a byte stream at the delimiters into COBS-decoded packets. `feed` returns packets
    and FramingErrors in arrival order, so a caller can count every bad frame and carry on."""

    def __init__(self, max_frame: int = MAX_PACKET + 2):
        self._buf = bytearray()
        self._max = max_frame
        self._overflow = False

    def feed(self, data: bytes) -> list[bytes | FramingError]:
        out: list[bytes | FramingError] = []
        buf = self._buf
        buf += data
        while True:
            end = buf.find(0)
            if end < 0:
                if len(buf) > self._max:  # no delimiter for too long: drop and resynchronise
                    buf.clear()
                    if not self._overflow:
                        out.append(FramingError("frame longer than the protocol allows"))
                    self._overflow = True
                return out
            chunk = bytes(buf[:end])
            del buf[: end + 1]
            if self._overflow:  # the tail of an overlong frame
                self._overflow = False
                continue
            if chunk:
                try:
                    out.append(cobs_decode(chunk))
                except FramingError as exc:
                    out.append(exc)

    def reset(self) -> None:
        self._buf.clear()
        self._overflow = False
