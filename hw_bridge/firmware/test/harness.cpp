// Host-side harness for the firmware's protocol core, built with g++ by tests/test_hw_firmware.py.
//
//   harness vectors FILE   check every vector (crc, cobs, msg, bad) against the C++ codec
//   harness device         run DeviceCore on a script from stdin, print its transcript
//   harness bench N        ns per State frame encoded (build_frame) and received (splitter + CRC)
//
// Vector lines (see hw_bridge/vectors.py, which writes them from the Python codec):
//   crc  DATA_HEX CRC_HEX
//   cobs DATA_HEX ENCODED_HEX
//   msg  TYPE SEQ FRAME_HEX FIELD...     fields: decimal ints, fXXXXXXXX float bits, tHEX text
//   bad  FRAME_HEX REASON                REASON: framing | short | long | crc
// Device script lines:
//   rx NOW_US HEX       bytes from the host     tick NOW_US LOOP_US
//   imu FRESH F0..F5 ACC0 ACC1 TIME_US (floats as bits)     i2c COUNT
// Transcript: "frame HEX", "drive V0..V8", "relax", one per line, in order; "step" after each
// script line.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <chrono>
#include <sstream>
#include <string>
#include <vector>

#include "../dijit_teensy/dijit_device.h"
#include "../dijit_teensy/dijit_protocol.h"

using namespace dijit;

namespace {

std::vector<uint8_t> unhex(const std::string& s) {
  std::vector<uint8_t> out;
  for (size_t i = 0; i + 1 < s.size(); i += 2) out.push_back((uint8_t)strtoul(s.substr(i, 2).c_str(), nullptr, 16));
  return out;
}

std::string hex(const uint8_t* p, size_t n) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (size_t i = 0; i < n; ++i) { s += d[p[i] >> 4]; s += d[p[i] & 15]; }
  return s;
}

float bits_to_float(const std::string& s) {
  uint32_t b = (uint32_t)strtoul(s.c_str() + 1, nullptr, 16);
  float f;
  memcpy(&f, &b, 4);
  return f;
}

std::string float_field(float f) {
  uint32_t b;
  memcpy(&b, &f, 4);
  char buf[16];
  snprintf(buf, sizeof(buf), "f%08x", (unsigned)b);
  return buf;
}

// Fields of one message as strings, in wire order, from a decoded body (generic over the types).
struct Fields {
  std::vector<std::string> v;
  void i(long long x) { v.push_back(std::to_string(x)); }
  void f(float x) { v.push_back(float_field(x)); }
  void t(const char* s, size_t n) { v.push_back("t" + hex((const uint8_t*)s, n)); }
};

// Decodes body by type into fields; false on a wrong length.
bool body_fields(uint8_t type, const uint8_t* body, size_t n, Fields* out) {
  switch (type) {
    case kSetTargets: { SetTargets m; if (!decode_body(body, n, &m)) return false;
      for (auto x : m.targets) { out->i(x); } return true; }
    case kSetLimits: { SetLimits m; if (!decode_body(body, n, &m)) return false;
      for (auto x : m.lo) { out->i(x); } for (auto x : m.hi) { out->i(x); } for (auto x : m.max_step) { out->i(x); } return true; }
    case kConfig: { Config m; if (!decode_body(body, n, &m)) return false;
      out->i(m.hold_ms); out->i(m.relax_ms); out->i(m.divider); return true; }
    case kState: { State m; if (!decode_body(body, n, &m)) return false;
      out->i(m.tick); out->i(m.time_us); for (auto x : m.applied) { out->i(x); } for (auto x : m.target) { out->i(x); }
      out->i(m.flags); out->i(m.last_cmd_seq); out->i(m.loop_time_us); out->i(m.i2c_errors); out->i(m.rx_errors);
      return true; }
    case kImu: { Imu m; if (!decode_body(body, n, &m)) return false;
      out->i(m.tick); for (auto x : m.euler_deg) { out->f(x); } out->i(m.accuracy[0]); out->i(m.accuracy[1]);
      out->i(m.sensor_time_us); return true; }
    case kAck: { Ack m; if (!decode_body(body, n, &m)) return false; out->i(m.seq); out->i(m.msg_type); return true; }
    case kNack: { Nack m; if (!decode_body(body, n, &m)) return false;
      out->i(m.seq); out->i(m.msg_type); out->i(m.code); return true; }
    case kLog: { Log m; if (!decode_body(body, n, &m)) return false; out->i(m.level); out->t(m.text, m.len); return true; }
    case kInfo: { Info m; if (!decode_body(body, n, &m)) return false;
      out->i(m.protocol_version); out->i(m.fw_major); out->i(m.fw_minor); out->i(m.n_motors);
      out->i(m.tick_period_us); out->t(m.build_id, m.len); return true; }
    default: return empty_body(n);
  }
}

long long num(const std::vector<std::string>& f, size_t& k) { return strtoll(f[k++].c_str(), nullptr, 10); }

// Encodes fields (strings) of a type into a body; returns its length.
size_t fields_body(uint8_t type, const std::vector<std::string>& f, uint8_t* body) {
  size_t k = 0;
  switch (type) {
    case kSetTargets: { SetTargets m; for (auto& x : m.targets) { x = (int16_t)num(f, k); } return encode_body(m, body); }
    case kSetLimits: { SetLimits m; for (auto& x : m.lo) { x = (int16_t)num(f, k); } for (auto& x : m.hi) { x = (int16_t)num(f, k); }
      for (auto& x : m.max_step) { x = (uint8_t)num(f, k); } return encode_body(m, body); }
    case kConfig: { Config m; m.hold_ms = (uint16_t)num(f, k); m.relax_ms = (uint16_t)num(f, k);
      m.divider = (uint8_t)num(f, k); return encode_body(m, body); }
    case kState: { State m; m.tick = (uint32_t)num(f, k); m.time_us = (uint32_t)num(f, k);
      for (auto& x : m.applied) { x = (int16_t)num(f, k); } for (auto& x : m.target) { x = (int16_t)num(f, k); }
      m.flags = (uint16_t)num(f, k); m.last_cmd_seq = (uint16_t)num(f, k); m.loop_time_us = (uint16_t)num(f, k);
      m.i2c_errors = (uint16_t)num(f, k); m.rx_errors = (uint16_t)num(f, k); return encode_body(m, body); }
    case kImu: { Imu m; m.tick = (uint32_t)num(f, k); for (auto& x : m.euler_deg) { x = bits_to_float(f[k++]); }
      m.accuracy[0] = (uint8_t)num(f, k); m.accuracy[1] = (uint8_t)num(f, k); m.sensor_time_us = (uint32_t)num(f, k);
      return encode_body(m, body); }
    case kAck: { Ack m; m.seq = (uint16_t)num(f, k); m.msg_type = (uint8_t)num(f, k); return encode_body(m, body); }
    case kNack: { Nack m; m.seq = (uint16_t)num(f, k); m.msg_type = (uint8_t)num(f, k); m.code = (uint8_t)num(f, k);
      return encode_body(m, body); }
    case kLog: { Log m; m.level = (uint8_t)num(f, k); auto t = unhex(f[k].substr(1)); m.len = t.size();
      if (!t.empty()) { memcpy(m.text, t.data(), t.size()); } return encode_body(m, body); }
    case kInfo: { Info m; m.protocol_version = (uint8_t)num(f, k); m.fw_major = (uint8_t)num(f, k);
      m.fw_minor = (uint8_t)num(f, k); m.n_motors = (uint8_t)num(f, k); m.tick_period_us = (uint16_t)num(f, k);
      auto t = unhex(f[k].substr(1)); m.len = t.size(); if (!t.empty()) { memcpy(m.build_id, t.data(), t.size()); }
      return encode_body(m, body); }
    default: return 0;
  }
}

// One frame through the whole receive path: the reason it is refused, or "ok".
std::string frame_status(const std::vector<uint8_t>& frame, Packet* pkt, uint8_t* decoded) {
  FrameSplitter sp;
  FrameSplitter::Event ev = FrameSplitter::kNone;
  for (uint8_t b : frame) {
    ev = sp.feed(b);
    if (ev != FrameSplitter::kNone) break;
  }
  if (ev == FrameSplitter::kFramingError) return "framing";
  if (ev != FrameSplitter::kPacket) return "framing";
  memcpy(decoded, sp.packet(), sp.size());
  switch (split_packet(decoded, sp.size(), pkt)) {
    case PacketStatus::kTooShort: return "short";
    case PacketStatus::kTooLong: return "long";
    case PacketStatus::kBadCrc: return "crc";
    default: return "ok";
  }
}

int check_vectors(const char* path) {
  FILE* fp = fopen(path, "r");
  if (!fp) { fprintf(stderr, "cannot open %s\n", path); return 2; }
  char buf[8192];
  int n = 0, failed = 0;
  while (fgets(buf, sizeof(buf), fp)) {
    std::istringstream in(buf);
    std::string kind;
    if (!(in >> kind) || kind[0] == '#') continue;
    std::vector<std::string> f;
    for (std::string s; in >> s;) { f.push_back(s); }
    ++n;
    std::string got, want;
    if (kind == "crc") {
      auto d = unhex(f[0]);
      char c[8];
      snprintf(c, sizeof(c), "%04x", crc16(d.data(), d.size()));
      got = c; want = f[1];
    } else if (kind == "cobs") {
      auto d = unhex(f[0]);
      std::vector<uint8_t> enc(d.size() + d.size() / 254 + 2), dec(enc.size() + 1);
      size_t len = cobs_encode(d.data(), d.size(), enc.data()), dn = 0;
      bool ok = cobs_decode(enc.data(), len, dec.data(), &dn) && dn == d.size() && (dn == 0 || !memcmp(dec.data(), d.data(), dn));
      got = hex(enc.data(), len) + (ok ? "" : " roundtrip-failed"); want = f[1];
    } else if (kind == "msg") {
      uint8_t type = (uint8_t)strtoul(f[0].c_str(), nullptr, 16);
      uint16_t seq = (uint16_t)strtoul(f[1].c_str(), nullptr, 10);
      std::vector<std::string> fields(f.begin() + 3, f.end());
      uint8_t body[kMaxBody], frame[kMaxWireFrame], decoded[kMaxFrame];
      size_t len = build_frame(type, seq, body, fields_body(type, fields, body), frame);
      std::string enc = hex(frame, len);
      Packet pkt;
      Fields back;
      std::string st = frame_status(unhex(f[2]), &pkt, decoded);
      if (st != "ok" || pkt.type != type || pkt.seq != seq || !body_fields(type, pkt.body, pkt.body_n, &back)) {
        got = "decode-failed:" + st;
      } else {
        got = enc;
        for (auto& s : back.v) { got += " " + s; }
      }
      want = f[2];
      for (auto& s : fields) { want += " " + s; }
    } else if (kind == "bad") {
      Packet pkt;
      uint8_t decoded[kMaxFrame];
      got = frame_status(unhex(f[0]), &pkt, decoded); want = f[1];
    } else {
      got = "unknown kind " + kind;
    }
    if (got != want) {
      ++failed;
      printf("MISMATCH %s\n  c++:    %s\n  python: %s\n", kind.c_str(), got.c_str(), want.c_str());
    }
  }
  fclose(fp);
  printf("checked %d vectors, %d mismatches\n", n, failed);
  return failed ? 1 : 0;
}

// ---- device transcript --------------------------------------------------------------------------
class ScriptBackend : public Backend {
 public:
  ScriptBackend() { memcpy(out_, kHome, sizeof(out_)); memset(&imu_, 0, sizeof(imu_)); }
  void drive(const int16_t* v) override {
    memcpy(out_, v, sizeof(out_));
    printf("drive");
    for (size_t i = 0; i < kNumMotors; ++i) { printf(" %d", v[i]); }
    printf("\n");
  }
  void relax() override { printf("relax\n"); }
  void applied(int16_t* o) override { memcpy(o, out_, sizeof(out_)); }
  bool read_imu(ImuSample* s) override { *s = imu_; return fresh_; }
  uint32_t i2c_errors() override { return i2c_; }
  int16_t out_[kNumMotors];
  ImuSample imu_;
  bool fresh_ = false;
  uint32_t i2c_ = 0;
};

class PrintSink : public FrameSink {
 public:
  void write(const uint8_t* frame, size_t n) override { printf("frame %s\n", hex(frame, n).c_str()); }
};

int run_device() {
  ScriptBackend backend;
  PrintSink sink;
  DeviceCore core(&backend, &sink, "harness");
  char buf[8192];
  while (fgets(buf, sizeof(buf), stdin)) {
    std::istringstream in(buf);
    std::string cmd;
    if (!(in >> cmd)) continue;
    if (cmd == "rx") {
      unsigned long now; std::string h;
      in >> now >> h;
      for (uint8_t b : unhex(h)) core.receive_byte(b, (uint32_t)now);
    } else if (cmd == "tick") {
      unsigned long now, loop;
      in >> now >> loop;
      core.tick((uint32_t)now, (uint32_t)loop);
    } else if (cmd == "imu") {
      int fresh; std::string s;
      in >> fresh;
      for (auto& x : backend.imu_.euler_deg) { in >> s; x = bits_to_float(s); }
      unsigned a0, a1; unsigned long t;
      in >> a0 >> a1 >> t;
      backend.imu_.accuracy[0] = (uint8_t)a0; backend.imu_.accuracy[1] = (uint8_t)a1;
      backend.imu_.sensor_time_us = (uint32_t)t;
      backend.fresh_ = fresh != 0;
    } else if (cmd == "i2c") {
      in >> backend.i2c_;
    }
    printf("step\n");
  }
  return 0;
}

int run_bench(long n) {
  State s;
  memset(&s, 0, sizeof(s));
  uint8_t body[kMaxBody], frame[kMaxWireFrame];
  size_t len = 0;
  volatile uint32_t sink = 0;
  auto t0 = std::chrono::steady_clock::now();
  for (long i = 0; i < n; ++i) {
    s.tick = (uint32_t)i;
    s.applied[i % kNumMotors] = (int16_t)i;
    len = build_frame(kState, (uint16_t)i, body, encode_body(s, body), frame);
    sink += frame[len / 2];
  }
  auto t1 = std::chrono::steady_clock::now();
  FrameSplitter sp;
  Packet pkt;
  State back;
  for (long i = 0; i < n; ++i) {
    for (size_t k = 0; k < len; ++k) {
      if (sp.feed(frame[k]) == FrameSplitter::kPacket && split_packet(sp.packet(), sp.size(), &pkt) == PacketStatus::kOk) {
        decode_body(pkt.body, pkt.body_n, &back);
        sink += back.tick;
      }
    }
  }
  auto t2 = std::chrono::steady_clock::now();
  double enc = std::chrono::duration<double, std::nano>(t1 - t0).count() / n;
  double dec = std::chrono::duration<double, std::nano>(t2 - t1).count() / n;
  printf("{\"frame_bytes\": %zu, \"encode_ns\": %.1f, \"decode_ns\": %.1f, \"check\": %u}\n", len, enc, dec,
         (unsigned)sink);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 3 && !strcmp(argv[1], "vectors")) return check_vectors(argv[2]);
  if (argc >= 2 && !strcmp(argv[1], "device")) return run_device();
  if (argc >= 3 && !strcmp(argv[1], "bench")) return run_bench(atol(argv[2]));
  fprintf(stderr, "usage: harness vectors FILE | harness device < script | harness bench N\n");
  return 2;
}
