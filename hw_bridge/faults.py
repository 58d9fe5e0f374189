"""Link faults the virtual Teensy can inject, frame by frame, in either direction.

"tx" is device -> host, "rx" is host -> device. A plan applies a fault to the next `count`
frames (optionally only frames of one message type): corrupt a byte, drop, truncate, duplicate,
deliver out of order (hold one frame back behind the next), or insert line noise. Every fault
applied is counted in `injected`, so a test can check that each one was detected.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import random
import threading

from hw_bridge import framing


class Fault(str, enum.Enum):
    CORRUPT = "corrupt"
    DROP = "drop"
    TRUNCATE = "truncate"
    DUPLICATE = "duplicate"
    REORDER = "reorder"
    NOISE = "noise"


DIRECTIONS = ("tx", "rx")


@dataclasses.dataclass
class _Plan:
    fault: Fault
    remaining: int
    msg_type: int | None


def frame_type(frame: bytes) -> int | None:
    """The message type of an encoded frame, None when it cannot be read."""
    try:
        packet = framing.cobs_decode(frame.strip(b"\x00"))
    except framing.FramingError:
        return None
    return packet[1] if len(packet) > 1 else None


class FaultInjector:
    """Thread-safe: tests plan faults while the emulator's loop applies them."""

    def __init__(self, seed: int = 0):
        self._rng = random.Random(seed)
        self._plans: dict[str, list[_Plan]] = {d: [] for d in DIRECTIONS}
        self._held: dict[str, bytes | None] = {d: None for d in DIRECTIONS}
        self._lock = threading.Lock()
        self.injected: collections.Counter[tuple[str, Fault]] = collections.Counter()

    def plan(self, direction: str, fault: Fault | str, count: int = 1, msg_type: int | None = None) -> None:
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
        if count < 1:
            raise ValueError(f"count must be >= 1, got {count}")
        with self._lock:
            self._plans[direction].append(_Plan(Fault(fault), int(count), msg_type))

    def pending(self, direction: str | None = None) -> int:
        """Faults planned but not applied yet."""
        with self._lock:
            dirs = DIRECTIONS if direction is None else (direction,)
            return sum(pl.remaining for d in dirs for pl in self._plans[d]) + sum(
                self._held[d] is not None for d in dirs
            )

    def total(self, direction: str | None = None, fault: Fault | None = None) -> int:
        return sum(
            n
            for (d, f), n in self.injected.items()
            if (direction is None or d == direction) and (fault is None or f == fault)
        )

    def apply(self, direction: str, frames: list[bytes]) -> list[bytes]:
        """The frames to deliver instead of `frames` (each between its delimiters)."""
        with self._lock:
            if not self._plans[direction] and self._held[direction] is None:
                return frames
            out: list[bytes] = []
            for frame in frames:
                out += self._one(direction, frame)
            return out

    def _one(self, direction: str, frame: bytes) -> list[bytes]:
        held, self._held[direction] = self._held[direction], None
        plan = self._match(direction, frame)
        out: list[bytes]
        if plan is None:
            out = [frame]
        else:
            plan.remaining -= 1
            if plan.remaining == 0:
                self._plans[direction].remove(plan)
            self.injected[(direction, plan.fault)] += 1
            out = self._mangle(direction, plan.fault, frame)
        if held is not None:
            out.append(held)  # the held-back frame arrives after this one: out of order
        return out

    def _match(self, direction: str, frame: bytes) -> _Plan | None:
        for plan in self._plans[direction]:
            if plan.msg_type is None or plan.msg_type == frame_type(frame):
                return plan
        return None

    def _mangle(self, direction: str, fault: Fault, frame: bytes) -> list[bytes]:
        rng = self._rng
        body = bytearray(frame.strip(b"\x00"))  # the COBS bytes between the delimiters
        if fault is Fault.DROP:
            return []
        if fault is Fault.DUPLICATE:
            return [frame, frame]
        if fault is Fault.REORDER:
            self._held[direction] = frame
            return []
        if fault is Fault.TRUNCATE:
            return [b"\x00" + bytes(body[: rng.randint(1, max(1, len(body) - 2))]) + b"\x00"]
        if fault is Fault.NOISE:  # stray bytes before the frame, not delimited
            return [bytes(rng.randint(1, 255) for _ in range(rng.randint(3, 40))), frame]
        i = rng.randrange(len(body))  # CORRUPT: one byte changed, never to the delimiter
        body[i] ^= rng.choice([m for m in (1, 2, 4, 8, 16, 32, 64, 128) if body[i] ^ m])
        return [b"\x00" + bytes(body) + b"\x00"]
