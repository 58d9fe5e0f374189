// DIJIT serial protocol, portable C++: see dijit_protocol.h.
#include "dijit_protocol.h"

#include <string.h>

namespace dijit {
namespace {

// Little-endian field writer/reader, independent of the host's byte order.
struct Writer {
  explicit Writer(uint8_t* buf) : p(buf) {}
  uint8_t* p;
  size_t n = 0;
  void u8(uint8_t v) { p[n++] = v; }
  void u16(uint16_t v) { u8(v & 0xFF); u8(v >> 8); }
  void i16(int16_t v) { u16(static_cast<uint16_t>(v)); }
  void u32(uint32_t v) { u16(v & 0xFFFF); u16(v >> 16); }
  void f32(float v) { uint32_t bits; memcpy(&bits, &v, 4); u32(bits); }
  void text(const char* s, size_t len) {
    if (len > kMaxText) len = kMaxText;
    memcpy(p + n, s, len);
    n += len;
  }
};

struct Reader {
  explicit Reader(const uint8_t* buf) : p(buf) {}
  const uint8_t* p;
  size_t n = 0;
  uint8_t u8() { return p[n++]; }
  uint16_t u16() { uint16_t lo = u8(); return static_cast<uint16_t>(lo | (u8() << 8)); }
  int16_t i16() { return static_cast<int16_t>(u16()); }
  uint32_t u32() { uint32_t lo = u16(); return lo | (static_cast<uint32_t>(u16()) << 16); }
  float f32() { uint32_t bits = u32(); float v; memcpy(&v, &bits, 4); return v; }
};

void read_text(const uint8_t* src, size_t len, char* dst, size_t* out_len) {
  if (len > kMaxText) len = kMaxText;
  memcpy(dst, src, len);
  dst[len] = '\0';
  *out_len = len;
}

}  // namespace

// ---- bodies -----------------------------------------------------------------------------------
size_t encode_body(const SetTargets& m, uint8_t* body) {
  Writer w{body};
  for (size_t i = 0; i < kNumMotors; ++i) w.i16(m.targets[i]);
  return w.n;
}

size_t encode_body(const SetLimits& m, uint8_t* body) {
  Writer w{body};
  for (size_t i = 0; i < kNumMotors; ++i) w.i16(m.lo[i]);
  for (size_t i = 0; i < kNumMotors; ++i) w.i16(m.hi[i]);
  for (size_t i = 0; i < kNumMotors; ++i) w.u8(m.max_step[i]);
  return w.n;
}

size_t encode_body(const Config& m, uint8_t* body) {
  Writer w{body};
  w.u16(m.hold_ms); w.u16(m.relax_ms); w.u8(m.divider);
  return w.n;
}

size_t encode_body(const State& m, uint8_t* body) {
  Writer w{body};
  w.u32(m.tick); w.u32(m.time_us);
  for (size_t i = 0; i < kNumMotors; ++i) w.i16(m.applied[i]);
  for (size_t i = 0; i < kNumMotors; ++i) w.i16(m.target[i]);
  w.u16(m.flags); w.u16(m.last_cmd_seq); w.u16(m.loop_time_us); w.u16(m.i2c_errors);
  w.u16(m.rx_errors);
  return w.n;
}

size_t encode_body(const Imu& m, uint8_t* body) {
  Writer w{body};
  w.u32(m.tick);
  for (int i = 0; i < 6; ++i) w.f32(m.euler_deg[i]);
  w.u8(m.accuracy[0]); w.u8(m.accuracy[1]);
  w.u32(m.sensor_time_us);
  return w.n;
}

size_t encode_body(const Ack& m, uint8_t* body) {
  Writer w{body};
  w.u16(m.seq); w.u8(m.msg_type);
  return w.n;
}

size_t encode_body(const Nack& m, uint8_t* body) {
  Writer w{body};
  w.u16(m.seq); w.u8(m.msg_type); w.u8(m.code);
  return w.n;
}

size_t encode_body(const Log& m, uint8_t* body) {
  Writer w{body};
  w.u8(m.level); w.text(m.text, m.len);
  return w.n;
}

size_t encode_body(const Info& m, uint8_t* body) {
  Writer w{body};
  w.u8(m.protocol_version); w.u8(m.fw_major); w.u8(m.fw_minor); w.u8(m.n_motors);
  w.u16(m.tick_period_us); w.text(m.build_id, m.len);
  return w.n;
}

bool decode_body(const uint8_t* body, size_t n, SetTargets* m) {
  if (n != kSetTargetsSize) return false;
  Reader r{body};
  for (size_t i = 0; i < kNumMotors; ++i) m->targets[i] = r.i16();
  return true;
}

bool decode_body(const uint8_t* body, size_t n, SetLimits* m) {
  if (n != kSetLimitsSize) return false;
  Reader r{body};
  for (size_t i = 0; i < kNumMotors; ++i) m->lo[i] = r.i16();
  for (size_t i = 0; i < kNumMotors; ++i) m->hi[i] = r.i16();
  for (size_t i = 0; i < kNumMotors; ++i) m->max_step[i] = r.u8();
  return true;
}

bool decode_body(const uint8_t* body, size_t n, Config* m) {
  if (n != kConfigSize) return false;
  Reader r{body};
  m->hold_ms = r.u16(); m->relax_ms = r.u16(); m->divider = r.u8();
  return true;
}

bool decode_body(const uint8_t* body, size_t n, State* m) {
  if (n != kStateSize) return false;
  Reader r{body};
  m->tick = r.u32(); m->time_us = r.u32();
  for (size_t i = 0; i < kNumMotors; ++i) m->applied[i] = r.i16();
  for (size_t i = 0; i < kNumMotors; ++i) m->target[i] = r.i16();
  m->flags = r.u16(); m->last_cmd_seq = r.u16(); m->loop_time_us = r.u16();
  m->i2c_errors = r.u16(); m->rx_errors = r.u16();
  return true;
}

bool decode_body(const uint8_t* body, size_t n, Imu* m) {
  if (n != kImuSize) return false;
  Reader r{body};
  m->tick = r.u32();
  for (int i = 0; i < 6; ++i) m->euler_deg[i] = r.f32();
  m->accuracy[0] = r.u8(); m->accuracy[1] = r.u8();
  m->sensor_time_us = r.u32();
  return true;
}

bool decode_body(const uint8_t* body, size_t n, Ack* m) {
  if (n != kAckSize) return false;
  Reader r{body};
  m->seq = r.u16(); m->msg_type = r.u8();
  return true;
}

bool decode_body(const uint8_t* body, size_t n, Nack* m) {
  if (n != kNackSize) return false;
  Reader r{body};
  m->seq = r.u16(); m->msg_type = r.u8(); m->code = r.u8();
  return true;
}

bool decode_body(const uint8_t* body, size_t n, Log* m) {
  if (n < kLogSize) return false;
  m->level = body[0];
  read_text(body + kLogSize, n - kLogSize, m->text, &m->len);
  return true;
}

bool decode_body(const uint8_t* body, size_t n, Info* m) {
  if (n < kInfoSize) return false;
  Reader r{body};
  m->protocol_version = r.u8(); m->fw_major = r.u8(); m->fw_minor = r.u8(); m->n_motors = r.u8();
  m->tick_period_us = r.u16();
  read_text(body + kInfoSize, n - kInfoSize, m->build_id, &m->len);
  return true;
}

// ---- framing ----------------------------------------------------------------------------------
uint16_t crc16(const uint8_t* data, size_t n, uint16_t crc) {
  for (size_t i = 0; i < n; ++i) {
    crc ^= static_cast<uint16_t>(data[i]) << 8;
    for (int b = 0; b < 8; ++b) crc = (crc & 0x8000) ? static_cast<uint16_t>((crc << 1) ^ 0x1021)
                                                      : static_cast<uint16_t>(crc << 1);
  }
  return crc;
}

size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out) {
  size_t code_at = 0, o = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; ++i) {
    if (in[i] == 0) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
      continue;
    }
    out[o++] = in[i];
    if (++code == 0xFF) {
      out[code_at] = code;
      if (i + 1 == n) return o;  // canonical: a final full block needs no empty block after it
      code_at = o++;
      code = 1;
    }
  }
  out[code_at] = code;
  return o;
}

bool cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t* out_n) {
  size_t i = 0, o = 0;
  while (i < n) {
    uint8_t code = in[i];
    if (code == 0 || i + code > n) return false;
    for (size_t k = i + 1; k < i + code; ++k) {
      if (in[k] == 0) return false;
      out[o++] = in[k];
    }
    i += code;
    if (code != 0xFF && i < n) out[o++] = 0;
  }
  *out_n = o;
  return true;
}

size_t build_frame(uint8_t type, uint16_t seq, const uint8_t* body, size_t body_n, uint8_t* out,
                   uint8_t version) {
  if (body_n > kMaxBody) return 0;
  uint8_t pkt[kMaxPacket];
  pkt[0] = version; pkt[1] = type; pkt[2] = seq & 0xFF; pkt[3] = seq >> 8;
  memcpy(pkt + kHeaderSize, body, body_n);
  size_t n = kHeaderSize + body_n;
  uint16_t crc = crc16(pkt, n);
  pkt[n++] = crc & 0xFF;
  pkt[n++] = crc >> 8;
  out[0] = 0;  // a leading delimiter: stray bytes before it cannot join this frame
  size_t len = 1 + cobs_encode(pkt, n, out + 1);
  out[len++] = 0;
  return len;
}

PacketStatus split_packet(const uint8_t* pkt, size_t n, Packet* out) {
  if (n < kHeaderSize + kCrcSize) return PacketStatus::kTooShort;
  if (n > kMaxPacket) return PacketStatus::kTooLong;
  uint16_t crc = static_cast<uint16_t>(pkt[n - 2] | (pkt[n - 1] << 8));
  if (crc16(pkt, n - kCrcSize) != crc) return PacketStatus::kBadCrc;
  out->version = pkt[0];
  out->type = pkt[1];
  out->seq = static_cast<uint16_t>(pkt[2] | (pkt[3] << 8));
  out->body = pkt + kHeaderSize;
  out->body_n = n - kHeaderSize - kCrcSize;
  return PacketStatus::kOk;
}

FrameSplitter::Event FrameSplitter::feed(uint8_t byte) {
  if (byte != 0) {
    if (overflow_) return kNone;
    if (n_ == kMaxFrame) {  // no delimiter for too long: drop until the next one
      overflow_ = true;
      n_ = 0;
      return kFramingError;
    }
    buf_[n_++] = byte;
    return kNone;
  }
  size_t n = n_;
  n_ = 0;
  if (overflow_) {
    overflow_ = false;
    return kNone;
  }
  if (n == 0) return kNone;
  if (!cobs_decode(buf_, n, decoded_, &decoded_n_)) return kFramingError;
  return kPacket;
}

}  // namespace dijit
