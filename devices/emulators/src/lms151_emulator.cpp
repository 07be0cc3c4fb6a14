#include "agv/devices/emulators/lms151_emulator.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>

#include "agv/devices/io/tcp_stream.hpp"
#include "agv/devices/sick/lms_scan.hpp"

namespace agv::devices::emulators {

using namespace agv::devices::sick;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

namespace {

constexpr std::uint16_t kErrMethodAccessDenied = 1;
constexpr std::uint16_t kErrMethodUnknown = 2;
constexpr std::uint16_t kErrVariableUnknown = 3;
constexpr std::uint16_t kErrWriteAccessDenied = 10;
constexpr std::uint16_t kErrUnknownColaCommand = 12;
constexpr std::uint16_t kErrEventUnknown = 15;
constexpr std::uint16_t kErrInvalidData = 5;

bool supported(const ScanConfig& c, std::uint8_t& error) {
  const bool freq_ok = c.frequency == 2500 || c.frequency == 5000;
  const bool res_ok = c.resolution == 2500 || c.resolution == 5000;
  if (!freq_ok) {
    error = 1;
  } else if (!res_ok) {
    error = 2;
  } else if (c.frequency == 5000 && c.resolution == 2500) {
    error = 3;  // 50 Hz needs 0.5 deg
  } else if (c.sectors != 1 || c.start_angle < kLms1xxStartAngle || c.stop_angle > kLms1xxStopAngle ||
             c.start_angle >= c.stop_angle) {
    error = 4;
  } else {
    error = 0;
  }
  return error == 0;
}

}  // namespace

namespace {

/// The state of one client's connection, as the device keeps it.
struct Session {
  io::ByteStream* stream = nullptr;
  SopasFramer framer;
  int access_level = 0;
  ScanConfig config;
  ScanDataConfig content;
  bool measuring = false;
  Clock::time_point ready_at{};
  bool running = false;  // after sMN Run
  bool streaming = false;
  Dialect stream_dialect = Dialect::ColaA;
  Clock::time_point next_scan{};
  std::uint16_t telegram_counter = 0;
  std::uint16_t scan_counter = 0;
  bool corrupt_next = false;
  bool poll_pending = false;
  Dialect poll_dialect = Dialect::ColaA;
};

}  // namespace

Lms151Emulator::Lms151Emulator(Lms151EmulatorConfig config, ScanSource source)
    : config_(std::move(config)), source_(std::move(source)) {}

Lms151Emulator::~Lms151Emulator() { stop(); }

int Lms151Emulator::start() {
  listener_ = std::make_unique<io::TcpListener>(config_.bind_address, config_.port);
  port_ = listener_->port();
  started_ = Clock::now();
  host_.start([this](milliseconds timeout) -> std::unique_ptr<io::ByteStream> { return listener_->accept(timeout); },
              [this](io::ByteStream& stream) {
                runSession(stream);
                streaming_ = false;
              },
              [this](bool open) { open ? listener_->resume() : listener_->suspend(); });
  return port_;
}

void Lms151Emulator::stop() {
  host_.stop();
  if (listener_) listener_->close();
}

Clock::time_point Lms151Emulator::turnEnd(Clock::time_point t, double frequency, bool after) const {
  if (!(frequency > 0.0)) return t;
  // In whole nanoseconds: a turn's end computed twice is the same instant, so that a scan sent
  // at its turn's end is never taken for the turn before.
  const auto period = static_cast<std::int64_t>(std::llround(100.0 / frequency * 1e9));
  const auto first = static_cast<std::int64_t>(std::llround(std::clamp(config_.phase, 0.0, 1.0) * static_cast<double>(period)));
  const std::int64_t since = std::chrono::duration_cast<std::chrono::nanoseconds>(t - started_).count() - first;
  std::int64_t turns = since >= 0 ? since / period : -((-since + period - 1) / period);  // floor
  if (after && turns * period < since) ++turns;
  return started_ + std::chrono::nanoseconds(first + std::max<std::int64_t>(turns, 0) * period);
}

void Lms151Emulator::runSession(io::ByteStream& stream) {
  Session s;
  s.stream = &stream;
  std::uint8_t buf[4096];
  std::uint64_t garbage_seed = 0x9E3779B97F4A7C15ULL;
  const FaultSchedule& faults = host_.schedule();
  Clock::time_point next_junk{};
  while (!host_.stopping()) {
    for (const auto& [fault, duration] : host_.takeFaults()) {
      if (fault == Fault::CloseConnection) return;
      if (fault == Fault::Garbage) s.stream->writeAll(EmulatorHost::garbage(37, garbage_seed), milliseconds(500));
      if (fault == Fault::CorruptChecksum) s.corrupt_next = true;
    }
    if (faults.down()) return;
    if (faults.garbling() && Clock::now() >= next_junk) {
      s.stream->writeAll(EmulatorHost::garbage(37, garbage_seed), milliseconds(500));
      next_junk = Clock::now() + milliseconds(20);
    }
    if (faults.stalled()) {
      // Silent: requests are swallowed, and the mirror's turns in lockstep go unsent.
      const io::ReadResult r = s.stream->readSome(buf, milliseconds(2));
      if (r.status == io::ReadStatus::Closed) return;
      trigger_pending_ = false;
      s.poll_pending = false;
      continue;
    }
    {
      const io::ReadResult r = s.stream->readSome(buf, milliseconds(2));
      if (r.status == io::ReadStatus::Closed) return;
      if (r.status == io::ReadStatus::Ok) s.framer.feed(std::span(buf, r.bytes));
    }
    while (auto req = s.framer.next()) {
      const Dialect d = req->dialect;
      auto send = [&](Telegram t) {
        t.dialect = d;
        s.stream->writeAll(encodeFrame(t), milliseconds(500));
      };
      const std::string& type = req->type;
      const std::string& name = req->name;
      std::string error;
      if (type == "sMN" && name == "SetAccessMode") {
        std::uint8_t level = 0;
        std::uint32_t password = 0;
        bool ok = false;
        if (d == Dialect::ColaB) {
          BinaryReader r(req->args);
          ok = r.u8(level) && r.u32(password);
        } else {
          AsciiReader r(req->args);
          ok = r.u8(level) && r.u32(password);
        }
        if (!ok) {
          send(errorReply(d, kErrInvalidData));
          continue;
        }
        const bool granted = level == 3 && password == config_.password;
        s.access_level = granted ? 3 : 0;
        if (granted) s.measuring = false;  // logging in stops measurement
        send(replyCode(d, "sAN", name, granted ? 1 : 0));
      } else if (type == "sWN" && name == "EIHstCola") {
        send(reply(d, "sWA", name));
      } else if (type == "sRN" && name == "SCdevicestate") {
        send(replyCode(d, "sRA", name, s.access_level == 3 ? 0 : 1));
      } else if (type == "sRN" && name == "FirmwareVersion") {
        Telegram t;
        t.type = "sRA";
        t.name = name;
        if (d == Dialect::ColaB) {
          BinaryWriter w;
          w.string16("agvd-emu 1.0");
          t.args = w.bytes();
        } else {
          AsciiWriter w;
          w.string16("agvd-emu 1.0");
          t.args = w.bytes();
        }
        send(t);
      } else if (type == "sRN" && name == "LMPscancfg") {
        send(scanConfigReply(d, s.config));
      } else if (type == "sMN" && name == "mLMPsetscancfg") {
        if (s.access_level < 3) {
          send(errorReply(d, kErrMethodAccessDenied));
          continue;
        }
        const auto wanted = parseSetScanConfigRequest(*req, error);
        if (!wanted) {
          send(errorReply(d, kErrInvalidData));
          continue;
        }
        ScanConfigReply rep;
        if (supported(*wanted, rep.error)) s.config = *wanted;
        rep.applied = s.config;
        send(setScanConfigReply(d, rep));
      } else if (type == "sWN" && name == "LMDscandatacfg") {
        if (s.access_level < 3) {
          send(errorReply(d, kErrWriteAccessDenied));
          continue;
        }
        const auto content = parseScanDataConfigRequest(*req, error);
        if (!content) {
          send(errorReply(d, kErrInvalidData));
          continue;
        }
        s.content = *content;
        send(reply(d, "sWA", name));
      } else if (type == "sMN" && name == "LMCstartmeas") {
        if (s.access_level < 3) {
          send(errorReply(d, kErrMethodAccessDenied));
          continue;
        }
        s.measuring = true;
        s.ready_at = Clock::now() + config_.ready_delay;
        send(replyCode(d, "sAN", name, 0));
      } else if (type == "sMN" && name == "LMCstopmeas") {
        s.measuring = false;
        send(replyCode(d, "sAN", name, 0));
      } else if (type == "sRN" && name == "STlms") {
        LmsStatus st = LmsStatus::Idle;
        if (s.measuring) st = Clock::now() >= s.ready_at ? LmsStatus::Measurement : LmsStatus::InPreparation;
        send(statusReply(d, st));
      } else if (type == "sMN" && name == "Run") {
        s.access_level = 0;
        s.running = true;
        send(replyCode(d, "sAN", name, 1));
      } else if (type == "sEN" && name == "LMDscandata") {
        std::uint8_t on = 0;
        bool ok = false;
        if (d == Dialect::ColaB) {
          BinaryReader r(req->args);
          ok = r.u8(on);
        } else {
          AsciiReader r(req->args);
          ok = r.u8(on);
        }
        if (!ok) {
          send(errorReply(d, kErrInvalidData));
          continue;
        }
        s.streaming = on != 0;
        s.stream_dialect = d;
        s.next_scan = turnEnd(Clock::now(), s.config.frequency, true);
        streaming_ = s.streaming;
        send(replyCode(d, "sEA", name, on));
      } else if (type == "sRN" && name == "LMDscandata") {
        s.poll_dialect = d;
        s.poll_pending = true;  // answered below with the next scan, as sRA
      } else if (type == "sRN" || type == "sWN") {
        send(errorReply(d, kErrVariableUnknown));
      } else if (type == "sMN") {
        send(errorReply(d, kErrMethodUnknown));
      } else if (type == "sEN") {
        send(errorReply(d, kErrEventUnknown));
      } else {
        send(errorReply(d, kErrUnknownColaCommand));
      }
    }
    // Stream scans when measuring, logged out (Run) and the event is registered.
    const auto t_now = Clock::now();
    const bool running = s.streaming && s.measuring && t_now >= s.ready_at;
    const bool stream_due = running && (config_.triggered ? trigger_pending_.exchange(false) : t_now >= s.next_scan);
    if (stream_due || s.poll_pending) {
      const auto beams = static_cast<std::size_t>((s.config.stop_angle - s.config.start_angle) / s.config.resolution) + 1;
      ScanRequest request;
      // Streamed, a scan is the last whole turn of the mirror (the turn's end its time, however
      // late the emulator gets to send it); polled, the time of the request.
      const Clock::time_point turn = stream_due ? turnEnd(t_now, s.config.frequency, false) : t_now;
      request.time_s = config_.triggered ? trigger_time_s_.load() : std::chrono::duration<double>(turn - started_).count();
      request.angle_min_rad = (s.config.start_angle / 10000.0 - 90.0) * std::numbers::pi / 180.0;
      request.angle_increment_rad = s.config.resolution / 10000.0 * std::numbers::pi / 180.0;
      request.beams = beams;
      std::vector<float> ranges(beams, 0.0f), intensities;
      if (source_) source_(request, ranges, intensities);
      ScanData data;
      data.serial_number = config_.serial_number;
      data.telegram_counter = ++s.telegram_counter;
      data.scan_counter = ++s.scan_counter;
      data.time_since_startup_us = static_cast<std::uint32_t>(request.time_s * 1e6);
      data.time_of_transmission_us = data.time_since_startup_us + 3000;
      data.scan_frequency = s.config.frequency;
      data.measurement_frequency = 360;
      ScanChannel dist{"DIST1", 1.0f, 0.0f, s.config.start_angle, static_cast<std::uint16_t>(s.config.resolution), {}};
      dist.values.reserve(beams);
      for (float r : ranges) {
        const bool echo = std::isfinite(r) && r > 0.0f && r <= config_.max_range_m;
        dist.values.push_back(echo ? static_cast<std::uint16_t>(std::lround(std::min(r * 1000.0f, 65535.0f))) : 0);
      }
      data.channels16.push_back(std::move(dist));
      if (s.content.remission) {
        ScanChannel rssi{"RSSI1", 1.0f, 0.0f, s.config.start_angle, static_cast<std::uint16_t>(s.config.resolution), {}};
        for (std::size_t i = 0; i < beams; ++i) {
          const float v = i < intensities.size() ? intensities[i] : (data.channels16[0].values[i] ? 200.0f : 0.0f);
          rssi.values.push_back(static_cast<std::uint16_t>(std::clamp(v, 0.0f, 255.0f)));
        }
        data.channels8.push_back(std::move(rssi));
      }
      if (s.content.time) data.time = ScanTime{};
      const bool polled = !stream_due;
      const Dialect out_dialect = polled ? s.poll_dialect : s.stream_dialect;
      s.poll_pending = false;
      auto frame = encodeFrame(makeScanTelegram(data, out_dialect, polled ? "sRA" : "sSN"));
      if (s.corrupt_next || faults.corrupting()) {
        s.corrupt_next = false;
        if (out_dialect == Dialect::ColaB) {
          frame.back() ^= 0x5A;
        } else {
          frame[frame.size() / 2] = 0x01;
        }
      }
      s.stream->writeAll(frame, milliseconds(500));
      ++scans_sent_;
      if (polled) continue;
      // The next turn's end: late (a stall, a slow source), the turns missed are skipped, not burst.
      s.next_scan = turnEnd(turn + std::chrono::nanoseconds(1), s.config.frequency, true);
    }
  }
}

}  // namespace agv::devices::emulators
