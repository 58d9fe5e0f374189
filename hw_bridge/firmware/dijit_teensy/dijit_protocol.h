// DIJIT serial protocol, portable C++ (no Arduino headers): the twin of hw_bridge/protocol.py.
//
// frame on the wire = 0x00 + COBS(packet) + 0x00   (the leading zero ends any line noise before
//                                                   it; empty frames between two zeros are skipped)
// packet            = version u8 | type u8 | seq u16 | body | crc16 u16   (little-endian)
// crc16             = CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over version..body
//
// Compiled on the host by tests/test_hw_firmware.py with g++ and checked against the Python
// codec with the shared vectors in ../test/vectors.txt.
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace dijit {

constexpr uint8_t kProtocolVersion = 1;
constexpr size_t kNumMotors = 9;
constexpr size_t kHeaderSize = 4;
constexpr size_t kCrcSize = 2;
constexpr size_t kMaxPacket = 254;              // header + body + crc
constexpr size_t kMaxFrame = kMaxPacket + 2;    // COBS overhead byte + one delimiter
constexpr size_t kMaxWireFrame = kMaxFrame + 1; // and the leading delimiter: what build_frame writes
constexpr size_t kMaxBody = kMaxPacket - kHeaderSize - kCrcSize;
constexpr size_t kMaxText = kMaxBody - 6;       // room for a log line or a build id

enum MsgType : uint8_t {
  kSetTargets = 0x01, kSetLimits = 0x02, kEnable = 0x03, kRelax = 0x04, kEstop = 0x05,
  kHeartbeat = 0x06, kConfig = 0x07, kGetInfo = 0x08,
  kState = 0x81, kImu = 0x82, kAck = 0x83, kNack = 0x84, kLog = 0x85, kInfo = 0x86,
};

enum NackCode : uint8_t {
  kBadVersion = 1, kUnknownType = 2, kBadLength = 3, kDuplicateSeq = 4, kStaleSeq = 5,
  kOutOfRange = 6, kEstopped = 7, kBadConfig = 8,
};

enum StateFlag : uint16_t {
  kFlagEnabled = 1u << 0, kFlagClamped = 1u << 1, kFlagWatchdogHold = 1u << 2,
  kFlagWatchdogRelaxed = 1u << 3, kFlagEstop = 1u << 4, kFlagI2cError = 1u << 5,
  kFlagImuStale = 1u << 6, kFlagOverrun = 1u << 7,
};

enum LogLevel : uint8_t { kDebug = 0, kInfoLevel = 1, kWarning = 2, kError = 3 };

// ---- messages (bodies) ----------------------------------------------------------------------
struct SetTargets { int16_t targets[kNumMotors]; };
struct SetLimits { int16_t lo[kNumMotors]; int16_t hi[kNumMotors]; uint8_t max_step[kNumMotors]; };
struct Config { uint16_t hold_ms; uint16_t relax_ms; uint8_t divider; };
struct State {
  uint32_t tick; uint32_t time_us;
  int16_t applied[kNumMotors]; int16_t target[kNumMotors];
  uint16_t flags; uint16_t last_cmd_seq; uint16_t loop_time_us; uint16_t i2c_errors; uint16_t rx_errors;
};
struct Imu { uint32_t tick; float euler_deg[6]; uint8_t accuracy[2]; uint32_t sensor_time_us; };
struct Ack { uint16_t seq; uint8_t msg_type; };
struct Nack { uint16_t seq; uint8_t msg_type; uint8_t code; };
struct Log { uint8_t level; size_t len; char text[kMaxText + 1]; };
struct Info {
  uint8_t protocol_version; uint8_t fw_major; uint8_t fw_minor; uint8_t n_motors;
  uint16_t tick_period_us; size_t len; char build_id[kMaxText + 1];
};

// Body sizes of the fixed-size messages (Log and Info add their text).
constexpr size_t kSetTargetsSize = 18, kSetLimitsSize = 45, kConfigSize = 5, kStateSize = 54,
                 kImuSize = 34, kAckSize = 3, kNackSize = 4, kLogSize = 1, kInfoSize = 6;

// Body encoders: write into body (at least kMaxBody bytes), return the body length.
size_t encode_body(const SetTargets& m, uint8_t* body);
size_t encode_body(const SetLimits& m, uint8_t* body);
size_t encode_body(const Config& m, uint8_t* body);
size_t encode_body(const State& m, uint8_t* body);
size_t encode_body(const Imu& m, uint8_t* body);
size_t encode_body(const Ack& m, uint8_t* body);
size_t encode_body(const Nack& m, uint8_t* body);
size_t encode_body(const Log& m, uint8_t* body);
size_t encode_body(const Info& m, uint8_t* body);

// Body decoders: false when the length is wrong for the type.
bool decode_body(const uint8_t* body, size_t n, SetTargets* m);
bool decode_body(const uint8_t* body, size_t n, SetLimits* m);
bool decode_body(const uint8_t* body, size_t n, Config* m);
bool decode_body(const uint8_t* body, size_t n, State* m);
bool decode_body(const uint8_t* body, size_t n, Imu* m);
bool decode_body(const uint8_t* body, size_t n, Ack* m);
bool decode_body(const uint8_t* body, size_t n, Nack* m);
bool decode_body(const uint8_t* body, size_t n, Log* m);
bool decode_body(const uint8_t* body, size_t n, Info* m);
// The empty messages (Enable, Relax, Estop, Heartbeat, GetInfo) have empty bodies.
inline bool empty_body(size_t n) { return n == 0; }

// ---- framing --------------------------------------------------------------------------------
uint16_t crc16(const uint8_t* data, size_t n, uint16_t crc = 0xFFFF);
// out needs n + n / 254 + 1 bytes; returns the encoded length (no delimiter).
size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out);
// false on a framing error; out needs n bytes.
bool cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t* out_n);

// 0x00, COBS(header + body + crc), 0x00: out needs kMaxWireFrame bytes; returns the frame length,
// 0 when the body is too long.
size_t build_frame(uint8_t type, uint16_t seq, const uint8_t* body, size_t body_n, uint8_t* out,
                   uint8_t version = kProtocolVersion);

struct Packet {
  uint8_t version; uint8_t type; uint16_t seq;
  const uint8_t* body; size_t body_n;
};
enum class PacketStatus : uint8_t { kOk, kTooShort, kTooLong, kBadCrc };
// Check length and CRC of a COBS-decoded packet; on kOk, out->body points into pkt.
PacketStatus split_packet(const uint8_t* pkt, size_t n, Packet* out);

// True when seq comes after last in modulo-2^16 serial arithmetic.
inline bool seq_newer(uint16_t seq, uint16_t last) {
  uint16_t d = static_cast<uint16_t>(seq - last);
  return d != 0 && d < 0x8000;
}

// Splits a byte stream at the delimiters; one byte at a time, no allocation.
class FrameSplitter {
 public:
  enum Event : uint8_t { kNone, kPacket, kFramingError };
  // Feed one byte; on kPacket, packet()/size() hold the COBS-decoded packet until the next feed.
  Event feed(uint8_t byte);
  const uint8_t* packet() const { return decoded_; }
  size_t size() const { return decoded_n_; }
  void reset() { n_ = 0; overflow_ = false; }

 private:
  uint8_t buf_[kMaxFrame];
  uint8_t decoded_[kMaxFrame];
  size_t n_ = 0;
  size_t decoded_n_ = 0;
  bool overflow_ = false;
};

}  // namespace dijit
