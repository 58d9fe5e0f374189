// DIJIT device logic, portable C++: see dijit_device.h. Mirrors hw_bridge/device.py line by line.
#include "dijit_device.h"

#include <stdio.h>
#include <string.h>

namespace dijit {

const char* const kMotorNames[kNumMotors] = {
    "left_pan", "left_tilt", "left_roll", "right_pan", "right_tilt", "right_roll",
    "neck_pan", "neck_left", "neck_right"};
const int16_t kHardLo[kNumMotors] = {-66, -80, -10, -66, -80, -10, -135, -60, -60};
const int16_t kHardHi[kNumMotors] = {66, 80, 10, 66, 80, 10, 135, 60, 60};
const int16_t kHome[kNumMotors] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
// Per-tick change cap until the host sends SET_LIMITS: three ticks of each servo's no-load travel
// (hw_bridge/safety.py: MG90S 30, 20 kg 19, HS-422 15 deg).
const uint8_t kDefaultMaxStep[kNumMotors] = {30, 30, 30, 30, 30, 30, 19, 15, 15};

DeviceCore::DeviceCore(Backend* backend, FrameSink* sink, const char* build_id, uint32_t now_us)
    : backend_(backend), sink_(sink), build_id_(build_id), last_rx_us_(now_us) {
  for (size_t i = 0; i < kNumMotors; ++i) {
    lo_[i] = kHardLo[i];
    hi_[i] = kHardHi[i];
    max_step_[i] = kDefaultMaxStep[i];
    target_[i] = output_[i] = kHome[i];
  }
  memset(&imu_, 0, sizeof(imu_));
}

// ---- input ------------------------------------------------------------------------------------
void DeviceCore::receive_byte(uint8_t byte, uint32_t now_us) {
  switch (splitter_.feed(byte)) {
    case FrameSplitter::kPacket: receive_packet(splitter_.packet(), splitter_.size(), now_us); break;
    case FrameSplitter::kFramingError: ++rx_errors_; break;
    default: break;
  }
}

void DeviceCore::receive_packet(const uint8_t* data, size_t n, uint32_t now_us) {
  Packet pkt;
  if (split_packet(data, n, &pkt) != PacketStatus::kOk) {
    ++rx_errors_;
    return;
  }
  if (pkt.version != kProtocolVersion) return reject(pkt.seq, pkt.type, kBadVersion);
  if (pkt.type < kSetTargets || pkt.type > kGetInfo) return reject(pkt.seq, pkt.type, kUnknownType);
  size_t expected = pkt.type == kSetTargets ? kSetTargetsSize
                    : pkt.type == kSetLimits ? kSetLimitsSize
                    : pkt.type == kConfig    ? kConfigSize
                                             : 0;
  if (pkt.body_n != expected) return reject(pkt.seq, pkt.type, kBadLength);
  if (pkt.type != kGetInfo && have_seq_ && !seq_newer(pkt.seq, last_seq_)) {
    return nack(pkt.seq, pkt.type, pkt.seq == last_seq_ ? kDuplicateSeq : kStaleSeq);
  }
  have_seq_ = true;
  last_seq_ = pkt.seq;
  last_rx_us_ = now_us;
  wd_hold_ = false;
  handle(pkt);
}

void DeviceCore::handle(const Packet& pkt) {
  const uint16_t seq = pkt.seq;
  const uint8_t t = pkt.type;
  switch (t) {
    case kSetTargets: {
      if (estop_) return nack(seq, t, kEstopped);
      SetTargets m;
      decode_body(pkt.body, pkt.body_n, &m);
      last_cmd_seq_ = seq;
      return set_targets(m.targets);
    }
    case kSetLimits: {
      SetLimits m;
      decode_body(pkt.body, pkt.body_n, &m);
      for (size_t i = 0; i < kNumMotors; ++i) {
        if (!(kHardLo[i] <= m.lo[i] && m.lo[i] <= m.hi[i] && m.hi[i] <= kHardHi[i])) {
          return nack(seq, t, kOutOfRange);
        }
      }
      memcpy(lo_, m.lo, sizeof(lo_));
      memcpy(hi_, m.hi, sizeof(hi_));
      memcpy(max_step_, m.max_step, sizeof(max_step_));
      ack(seq, t);
      int16_t current[kNumMotors];
      memcpy(current, target_, sizeof(current));
      return set_targets(current);
    }
    case kConfig: {
      Config m;
      decode_body(pkt.body, pkt.body_n, &m);
      if (m.hold_ms < kMinHoldMs || m.relax_ms < m.hold_ms || m.divider < 1 || m.divider > kMaxDivider) {
        return nack(seq, t, kBadConfig);
      }
      hold_ms_ = m.hold_ms;
      relax_ms_ = m.relax_ms;
      divider_ = m.divider;
      return ack(seq, t);
    }
    case kEnable:
      enabled_ = true;
      estop_ = wd_relaxed_ = false;
      return ack(seq, t);
    case kRelax:
    case kEstop:
      enabled_ = false;
      backend_->relax();
      ack(seq, t);
      if (t == kEstop) {
        estop_ = true;
        log(kError, "emergency stop: servos relaxed");
      }
      return;
    case kGetInfo: {
      Info m;
      m.protocol_version = kProtocolVersion;
      m.fw_major = kFirmwareMajor;
      m.fw_minor = kFirmwareMinor;
      m.n_motors = kNumMotors;
      m.tick_period_us = kTickPeriodUs;
      m.len = strlen(build_id_);
      if (m.len > kMaxText) m.len = kMaxText;
      memcpy(m.build_id, build_id_, m.len);
      uint8_t body[kMaxBody];
      return send(kInfo, body, encode_body(m, body));
    }
    default:  // heartbeat: feeding the watchdog was all it had to do
      return;
  }
}

void DeviceCore::set_targets(const int16_t* values) {
  char line[512];
  size_t len = (size_t)snprintf(line, sizeof(line), "clamped ");
  bool any = false;
  for (size_t i = 0; i < kNumMotors; ++i) {
    int16_t v = values[i];
    int16_t c = v < lo_[i] ? lo_[i] : (v > hi_[i] ? hi_[i] : v);
    if (c != v) {
      len += (size_t)snprintf(line + len, sizeof(line) - len, "%s%s %d->%d", any ? ", " : "",
                              kMotorNames[i], (int)v, (int)c);
      any = true;
    }
    target_[i] = c;
  }
  clamped_ = any;
  if (any) log(kWarning, line);
}

// ---- the 60 Hz tick ---------------------------------------------------------------------------
void DeviceCore::tick(uint32_t now_us, uint32_t loop_time_us) {
  ++tick_;
  uint32_t silence_us = now_us - last_rx_us_;
  char line[96];
  if (enabled_) {
    if (silence_us > static_cast<uint32_t>(relax_ms_) * 1000u) {
      enabled_ = wd_hold_ = false;
      wd_relaxed_ = true;
      backend_->relax();
      snprintf(line, sizeof(line), "watchdog: host silent %lu ms, servos relaxed",
               (unsigned long)(silence_us / 1000u));
      log(kWarning, line);
    } else if (silence_us > static_cast<uint32_t>(hold_ms_) * 1000u && !wd_hold_) {
      wd_hold_ = true;
      snprintf(line, sizeof(line), "watchdog: host silent %lu ms, holding position",
               (unsigned long)(silence_us / 1000u));
      log(kWarning, line);
    }
  }
  if (enabled_ && !wd_hold_) {
    for (size_t i = 0; i < kNumMotors; ++i) {
      int d = target_[i] - output_[i];
      int cap = max_step_[i];
      if (cap && (d > cap || d < -cap)) d = d > 0 ? cap : -cap;
      output_[i] = static_cast<int16_t>(output_[i] + d);
    }
  }
  if (enabled_) backend_->drive(output_);
  backend_->step();
  ImuSample sample;
  bool fresh = backend_->read_imu(&sample);
  if (fresh) imu_ = sample;
  uint16_t i2c = static_cast<uint16_t>(backend_->i2c_errors());
  bool i2c_failed = i2c != last_i2c_;
  last_i2c_ = i2c;
  if (tick_ % divider_) return;

  State s;
  s.tick = tick_;
  s.time_us = now_us;
  backend_->applied(s.applied);
  memcpy(s.target, target_, sizeof(s.target));
  s.flags = (enabled_ ? kFlagEnabled : 0) | (clamped_ ? kFlagClamped : 0) |
            (wd_hold_ ? kFlagWatchdogHold : 0) | (wd_relaxed_ ? kFlagWatchdogRelaxed : 0) |
            (estop_ ? kFlagEstop : 0) | (i2c_failed ? kFlagI2cError : 0) |
            (fresh ? 0 : kFlagImuStale) | (loop_time_us > kTickPeriodUs ? kFlagOverrun : 0);
  s.last_cmd_seq = last_cmd_seq_;
  s.loop_time_us = static_cast<uint16_t>(loop_time_us > 0xFFFF ? 0xFFFF : loop_time_us);
  s.i2c_errors = i2c;
  s.rx_errors = static_cast<uint16_t>(rx_errors_);
  uint8_t body[kMaxBody];
  send(kState, body, encode_body(s, body));

  Imu m;
  m.tick = tick_;
  memcpy(m.euler_deg, imu_.euler_deg, sizeof(m.euler_deg));
  m.accuracy[0] = imu_.accuracy[0];
  m.accuracy[1] = imu_.accuracy[1];
  m.sensor_time_us = imu_.sensor_time_us;
  send(kImu, body, encode_body(m, body));
}

// ---- output -----------------------------------------------------------------------------------
void DeviceCore::reject(uint16_t seq, uint8_t type, uint8_t code) {
  ++rx_errors_;
  nack(seq, type, code);
}

void DeviceCore::ack(uint16_t seq, uint8_t type) {
  Ack m{seq, type};
  uint8_t body[kAckSize];
  send(kAck, body, encode_body(m, body));
}

void DeviceCore::nack(uint16_t seq, uint8_t type, uint8_t code) {
  Nack m{seq, type, code};
  uint8_t body[kNackSize];
  send(kNack, body, encode_body(m, body));
}

void DeviceCore::log(uint8_t level, const char* text) {
  Log m;
  m.level = level;
  m.len = strlen(text);
  if (m.len > kMaxText) m.len = kMaxText;
  memcpy(m.text, text, m.len);
  uint8_t body[kMaxBody];
  send(kLog, body, encode_body(m, body));
}

void DeviceCore::send(uint8_t type, const uint8_t* body, size_t n) {
  uint8_t frame[kMaxWireFrame];
  size_t len = build_frame(type, tx_seq_++, body, n, frame);
  if (len) sink_->write(frame, len);
}

}  // namespace dijit
