"""The firmware's portable C++ core, compiled with g++, against the Python codec and device logic."""

import random
import shutil
import struct
import subprocess
from pathlib import Path

import pytest

from hw_bridge import device, framing, vectors
from hw_bridge import protocol as p
from hw_bridge.safety import default_max_step

FIRMWARE = Path(vectors.__file__).parent / "firmware"
SKETCH = FIRMWARE / "dijit_teensy"
pytestmark = pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++")


SANITIZERS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]


@pytest.fixture(scope="module")
def harness(tmp_path_factory) -> Path:
    """The harness, built with AddressSanitizer and UBSan where this g++ has them (a memory or
    undefined-behaviour error then fails the run), else without."""
    exe = tmp_path_factory.mktemp("firmware") / "harness"
    cmd = [
        "g++",
        "-std=c++11",
        "-O1",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-o",
        str(exe),
        str(FIRMWARE / "test" / "harness.cpp"),
        str(SKETCH / "dijit_protocol.cpp"),
        str(SKETCH / "dijit_device.cpp"),
    ]
    if subprocess.run(cmd[:1] + SANITIZERS + cmd[1:], capture_output=True, text=True).returncode != 0:
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def run_vectors(harness: Path, path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(harness), "vectors", str(path)], capture_output=True, text=True, timeout=60)


def test_cpp_codec_agrees_with_the_committed_vectors(harness):
    out = run_vectors(harness, vectors.VECTORS_PATH)
    assert out.returncode == 0, out.stdout[-3000:]
    n = int(out.stdout.split("checked ")[1].split()[0])
    assert n == sum(1 for line in vectors.VECTORS_PATH.read_text().splitlines() if not line.startswith("#"))


def test_cpp_codec_agrees_with_fresh_random_vectors(harness, tmp_path):
    path = vectors.write_vectors(tmp_path / "random.txt", seed=2024, n_random=800)
    out = run_vectors(harness, path)
    assert out.returncode == 0, out.stdout[-3000:]


def test_the_vector_check_catches_a_wrong_byte(harness, tmp_path):
    lines = vectors.vector_lines(n_random=0)
    i = next(k for k, line in enumerate(lines) if line.startswith("msg 81"))
    kind, t, seq, frame, *fields = lines[i].split()
    fields[0] = str(int(fields[0]) + 1)  # the State's tick no longer matches its frame
    lines[i] = " ".join([kind, t, seq, frame, *fields])
    (tmp_path / "bad.txt").write_text("\n".join(lines) + "\n")
    out = run_vectors(harness, tmp_path / "bad.txt")
    assert out.returncode == 1 and "1 mismatches" in out.stdout


def test_sketch_compiles_against_the_library_signatures():
    """dijit_teensy.ino with the Arduino/Adafruit declarations it relies on (no Teensy here)."""
    cmd = [
        "g++",
        "-std=gnu++14",
        "-fsyntax-only",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-I",
        str(FIRMWARE / "test" / "arduino_stubs"),
        "-I",
        str(SKETCH),
        "-x",
        "c++",
        str(SKETCH / "dijit_teensy.ino"),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_firmware_tables_match_the_motor_model():
    src = (SKETCH / "dijit_device.cpp").read_text()

    def table(name):
        body = src.split(name + "[kNumMotors] = {")[1].split("}")[0]
        return tuple(int(x) for x in body.replace("\n", " ").split(","))

    assert table("kHardLo") == device.HARD_LO and table("kHardHi") == device.HARD_HI
    assert table("kDefaultMaxStep") == default_max_step()


# ---- the device logic: one script through both cores ----------------------------------------
class ScriptBackend:
    """The Python twin of the harness's ScriptBackend: records what the core does to the servos."""

    def __init__(self):
        self.out = tuple(0 for _ in range(p.N_MOTORS))
        self.calls: list[str] = []
        self.sample = device.ImuSample((0.0,) * 6, (0, 0), 0)
        self.fresh = False
        self.i2c = 0

    def drive(self, output):
        self.out = tuple(output)
        self.calls.append("drive " + " ".join(str(v) for v in output))

    def relax(self):
        self.calls.append("relax")

    def step(self):
        pass

    def applied(self):
        return self.out

    def read_imu(self):
        return self.sample if self.fresh else None

    def i2c_errors(self):
        return self.i2c


def device_script() -> list[str]:
    """Host frames, ticks, IMU samples and faults, covering every branch of the device logic."""
    lines: list[str] = []
    t = [0]
    seq = [0]

    def rx(msg, seq_=None, version=p.PROTOCOL_VERSION, dt=1000):
        s = seq[0] if seq_ is None else seq_
        if seq_ is None:
            seq[0] += 1
        t[0] += dt
        lines.append(f"rx {t[0] % 2**32} {p.encode_frame(msg, s, version).hex()}")

    def raw(data: bytes, dt=500):
        t[0] += dt
        lines.append(f"rx {t[0] % 2**32} {data.hex()}")

    def tick(n=1, loop=800, dt=16667):
        for _ in range(n):
            t[0] += dt
            lines.append(f"tick {t[0] % 2**32} {loop}")

    def imu(fresh, angles=(0.5, -1.25, 3.0, 0.25, 2.5, -7.75), acc=(3, 2)):
        floats = " ".join(vectors.float_field(a) for a in angles)
        lines.append(f"imu {int(fresh)} {floats} {acc[0]} {acc[1]} {t[0] % 2**32}")

    imu(True)
    tick(2)  # not enabled yet
    rx(p.GetInfo())
    rx(p.Config(100, 300, 1))
    rx(
        p.SetLimits(
            (-30, -46, -10, -40, -46, -10, -135, -60, -60),
            (30, 46, 10, 40, 46, 10, 135, 60, 60),
            (5, 5, 5, 30, 30, 30, 19, 15, 15),
        )
    )
    rx(p.SetTargets((55, 10, 0, -45, 3, 0, -200, 20, -20)))  # clamped: left_pan, right_pan, neck_pan
    rx(p.Enable())
    tick(4)  # slewing at the step caps
    rx(p.Heartbeat(), seq_=seq[0] - 1)  # duplicate
    rx(p.Heartbeat(), seq_=seq[0] - 3)  # stale
    frame = bytearray(p.encode_frame(p.SetTargets((1,) * 9), seq[0]))
    frame[6] ^= 0x10
    raw(bytes(frame))  # corrupted: counted, not answered
    rx(p.Heartbeat(), version=2)
    rx(p.Ack(1, 1))  # a device message sent by a host: unknown type
    raw(p.encode_frame(p.Heartbeat(), 500)[:3] + b"\x00")
    bad_len = p.encode_packet(p.Heartbeat(), seq[0])
    bad_len = bad_len[:4] + b"\x07" + bad_len[4:-2]
    bad_len += framing.crc16(bad_len).to_bytes(2, "little")
    raw(framing.cobs_encode(bad_len) + b"\x00")
    seq[0] += 1
    raw(b"\x01" * 300 + b"\x00")  # overlong, no delimiter for too long
    raw(b"\x7f\x13\x00")
    imu(False)
    lines.append("i2c 3")
    tick(1, loop=20000)  # stale IMU, I2C error, overrun
    imu(True, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), (1, 1))
    tick(8)  # host silent: hold at 100 ms, relax at 300 ms
    tick(12)
    rx(p.SetTargets((0, 0, 0, 0, 0, 0, 0, 0, 0)))  # while relaxed: stored
    rx(p.Enable())
    tick(3)
    rx(p.Config(5, 300, 1))  # bad: hold below the minimum
    rx(p.Config(100, 50, 1))  # bad: relax before hold
    rx(p.Config(100, 300, 0))  # bad divider
    rx(p.SetLimits((10,) * 9, (-10,) * 9, (1,) * 9))  # lo > hi
    rx(p.SetLimits((-99,) + (-10,) * 8, (10,) * 9, (1,) * 9))  # wider than the hard limits
    rx(p.EmergencyStop())
    rx(p.SetTargets((5,) * 9))  # refused
    tick(2)
    rx(p.Enable())
    rx(p.SetTargets((5, 5, 5, 5, 5, 5, 5, 5, 5)))
    rx(p.Config(100, 300, 2))
    tick(4)  # state every other tick
    rx(p.Relax())
    tick(1)
    rx(p.GetInfo(), seq_=3)  # a new host session restarts sequence tracking
    rx(p.Enable(), seq_=4)
    t[0] = 2**32 - 30000  # the u32 microsecond clock wraps
    rx(p.Heartbeat(), seq_=5)
    tick(3)
    rx(p.Heartbeat(), seq_=6)
    tick(2)
    return lines


def python_transcript(script: list[str]) -> list[tuple[list[str], list[str]]]:
    backend = ScriptBackend()
    core = device.DeviceCore(backend, "harness", 0)
    steps = []
    for line in script:
        cmd, *args = line.split()
        frames: list[bytes] = []
        backend.calls = []
        if cmd == "rx":
            frames = core.receive_bytes(bytes.fromhex(args[0 + 1]), int(args[0]))
        elif cmd == "tick":
            frames = core.tick(int(args[0]), int(args[1]))
        elif cmd == "imu":
            angles = tuple(struct.unpack("<f", struct.pack("<I", int(a[1:], 16)))[0] for a in args[1:7])
            backend.sample = device.ImuSample(angles, (int(args[7]), int(args[8])), int(args[9]))
            backend.fresh = args[0] == "1"
        elif cmd == "i2c":
            backend.i2c = int(args[0])
        steps.append((list(backend.calls), ["frame " + f.hex() for f in frames]))
    return steps


def cpp_transcript(harness: Path, script: list[str]) -> list[tuple[list[str], list[str]]]:
    out = subprocess.run(
        [str(harness), "device"],
        input="\n".join(script) + "\n",
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    steps, calls, frames = [], [], []
    for line in out.splitlines():
        if line == "step":
            steps.append((calls, frames))
            calls, frames = [], []
        elif line.startswith("frame "):
            frames.append(line)
        else:
            calls.append(line)
    return steps


def both_cores_answer_alike(harness, script):
    """Run `script` through the Python and the C++ device cores; assert every answer is the same.
    Returns the Python transcript and the frames it sent, decoded."""
    py, cpp = python_transcript(script), cpp_transcript(harness, script)
    assert len(py) == len(cpp) == len(script)
    for line, a, b in zip(script, py, cpp, strict=True):
        assert a == b, f"after `{line[:60]}`:\n python {a}\n c++    {b}"
    return py, [p.decode_frame(bytes.fromhex(f.split()[1])) for _, fs in py for f in fs]


def test_cpp_device_core_does_what_the_python_twin_does_byte_for_byte(harness):
    script = device_script()
    py, frames = both_cores_answer_alike(harness, script)
    # and the script did exercise what it claims to
    nacks = {f.message.code for f in frames if isinstance(f.message, p.Nack)}
    assert nacks == set(p.NackCode)
    logs = " | ".join(f.message.message for f in frames if isinstance(f.message, p.Log))
    for text in (
        "clamped left_pan 55->30, right_pan -45->-40, neck_pan -200->-135",
        "holding position",
        "servos relaxed",
        "emergency stop",
    ):
        assert text in logs
    flags = p.StateFlag(0)
    for f in frames:
        if isinstance(f.message, p.State):
            flags |= f.message.flags
    assert flags == p.StateFlag(0xFF)  # every flag was raised at least once
    assert any(c.startswith("drive 5 5 0") for calls, _ in py for c in calls)  # step cap of 5


def fuzz_script(seed: int, n: int = 1500) -> list[str]:
    """A session opened properly, then valid-CRC mutants of host and device frames, raw noise and
    good commands, with ticks between: the input a broken or hostile host could send."""
    rng = random.Random(seed)
    t, lines = 0, []

    def rx(data: bytes):
        nonlocal t
        t += rng.randint(100, 20000)
        lines.append(f"rx {t % 2**32} {data.hex()}")

    rx(p.encode_frame(p.GetInfo(), 0))
    rx(p.encode_frame(p.Enable(), 1))
    seq = 2
    for _ in range(n):
        kind = rng.random()
        if kind < 0.6:
            rx(vectors.valid_crc_mutant(vectors.random_message(rng), rng.randrange(65536), rng))
        elif kind < 0.75:
            rx(bytes(rng.randrange(256) for _ in range(rng.randint(1, 300))))
        elif kind < 0.9:
            rx(p.encode_frame(p.SetTargets(tuple(rng.randint(-32768, 32767) for _ in range(9))), seq))
            seq = (seq + 1) & 0xFFFF
        else:
            t += 16667
            lines.append(f"tick {t % 2**32} {rng.randint(0, 70000)}")
    return lines


def test_cpp_device_core_survives_mutants_and_noise_exactly_like_the_python_twin(harness):
    """Fuzzing the firmware: no crash (the sanitizers watch memory), and every answer, servo
    output and counter the same as the Python core's, whose outputs the host can decode."""
    script = fuzz_script(seed=9)
    py, frames = both_cores_answer_alike(harness, script)
    nacks = {f.message.code for f in frames if isinstance(f.message, p.Nack)}
    assert {p.NackCode.BAD_LENGTH, p.NackCode.UNKNOWN_TYPE, p.NackCode.BAD_VERSION} <= nacks
    for calls, _ in py:
        for c in calls:
            if c.startswith("drive"):
                values = [int(v) for v in c.split()[1:]]
                assert all(device.HARD_LO[i] <= v <= device.HARD_HI[i] for i, v in enumerate(values)), c


def test_cpp_device_core_takes_a_command_right_after_line_noise(harness):
    """Stray bytes before a frame end at its leading delimiter in the firmware too (issue 9, 3)."""
    rng = random.Random(5)
    script = [f"rx 1000 {p.encode_frame(p.GetInfo(), 0).hex()}"]
    for seq in range(1, 30):
        noise = bytes(rng.randint(1, 255) for _ in range(rng.randint(1, 60)))
        script.append(f"rx {1000 + 1000 * seq} {(noise + p.encode_frame(p.Config(100, 500, 1), seq)).hex()}")
    py, cpp = python_transcript(script), cpp_transcript(harness, script)
    assert py == cpp
    acks = [p.decode_frame(bytes.fromhex(f.split()[1])).message for _, fs in cpp for f in fs]
    assert [a.seq for a in acks if isinstance(a, p.Ack)] == list(range(1, 30))
