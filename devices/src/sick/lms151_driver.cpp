#include "agv/devices/sick/lms151_driver.hpp"

#include <cmath>
#include <limits>
#include <numbers>
#include <thread>

#include "agv/devices/io/endpoint.hpp"

namespace agv::devices::sick {

namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

constexpr double kDegToRad = std::numbers::pi / 180.0;

}  // namespace

std::optional<LaserScan> toLaserScan(const ScanData& data, std::string& error) {
  const ScanChannel* dist = data.channel("DIST1");
  if (dist == nullptr) {
    error = "scan without a DIST1 channel";
    return std::nullopt;
  }
  LaserScan s;
  s.angle_min_rad = (dist->startAngleDeg() - 90.0) * kDegToRad;
  s.angle_increment_rad = dist->stepDeg() * kDegToRad;
  s.scan_period_s = data.scan_frequency > 0 ? 100.0 / data.scan_frequency : 0.0;
  s.device_time_us = data.time_since_startup_us;
  s.scan_counter = data.scan_counter;
  s.telegram_counter = data.telegram_counter;
  s.ranges_m.reserve(dist->values.size());
  for (std::uint16_t v : dist->values) {
    s.ranges_m.push_back(v == 0 ? std::numeric_limits<float>::infinity()
                                : (static_cast<float>(v) * dist->scale + dist->offset) / 1000.0f);
  }
  if (const ScanChannel* rssi = data.channel("RSSI1")) {
    s.intensities.reserve(rssi->values.size());
    for (std::uint16_t v : rssi->values) s.intensities.push_back(static_cast<float>(v) * rssi->scale + rssi->offset);
  }
  return s;
}

Lms151Driver::Lms151Driver(Lms151Config config)
    : Lms151Driver(config, [endpoint = io::parseEndpoint(config.endpoint), timeout = config.connect_timeout] {
        return io::openEndpoint(endpoint, timeout);
      }) {}

Lms151Driver::Lms151Driver(Lms151Config config, StreamFactory factory)
    : config_(std::move(config)), factory_(std::move(factory)), backoff_(config_.backoff_min, config_.backoff_max) {}

Lms151Driver::~Lms151Driver() {
  if (stream_) stream_->close();
}

milliseconds Lms151Driver::scanPeriod() const {
  return milliseconds(static_cast<long>(std::lround(1000.0 / std::max(1.0, config_.frequency_hz))));
}

void Lms151Driver::fail(const std::string& why) {
  last_error_ = why;
  ++stats_.failures;
  if (stream_) stream_->close();
  stream_.reset();
  framer_.clear();
  state_ = LinkState::Down;
  next_attempt_ = linkNow(config_.clock) + backoff_.next();
}

std::optional<Telegram> Lms151Driver::readTelegram(Clock::time_point deadline) {
  std::uint8_t buf[4096];
  return readFramed(*stream_, framer_, deadline, buf);
}

Telegram Lms151Driver::transact(const Telegram& request, const char* reply_type) {
  stream_->writeAll(encodeFrame(request), config_.reply_timeout);
  const auto deadline = Clock::now() + config_.reply_timeout;
  while (true) {
    auto t = readTelegram(deadline);
    if (!t) {
      throw ProtocolError("no reply to '" + request.type + " " + request.name + "' within " +
                          std::to_string(config_.reply_timeout.count()) + " ms");
    }
    if (t->type == "sFA") {
      const auto code = sopasErrorCode(*t);
      throw ProtocolError("'" + request.type + " " + request.name + "' refused: sFA " +
                          (code ? std::to_string(*code) + " " + std::string(sopasErrorName(*code)) : "?"));
    }
    if (t->type == reply_type && t->name == request.name) return *t;
    // Anything else (a scan still streaming from an earlier session) is skipped.
  }
}

void Lms151Driver::connectAndStart() {
  state_ = LinkState::Connecting;
  framer_.clear();
  stream_ = factory_();
  ++stats_.connects;
  const Dialect d = config_.dialect;
  std::string error;

  const Telegram login = transact(setAccessMode(d, 3, config_.password), "sAN");
  const auto granted = parseResultCode(login, error);
  if (!granted) throw ProtocolError("SetAccessMode: " + error);
  if (*granted != 1) throw ProtocolError("SetAccessMode refused: wrong password for user level 3");

  ScanConfig wanted;
  wanted.frequency = static_cast<std::uint32_t>(std::lround(config_.frequency_hz * 100.0));
  wanted.resolution = static_cast<std::uint32_t>(std::lround(config_.resolution_deg * 10000.0));
  const auto cfg = parseSetScanConfigReply(transact(setScanConfig(d, wanted), "sAN"), error);
  if (!cfg) throw ProtocolError("mLMPsetscancfg: " + error);
  if (cfg->error != 0) {
    throw ProtocolError("mLMPsetscancfg refused: " + describeScanConfigError(cfg->error) + " (" +
                        std::to_string(config_.frequency_hz) + " Hz, " + std::to_string(config_.resolution_deg) + " deg)");
  }
  if (cfg->applied.frequency != wanted.frequency || cfg->applied.resolution != wanted.resolution) {
    throw ProtocolError("mLMPsetscancfg: the device applied " + std::to_string(cfg->applied.frequency / 100.0) +
                        " Hz / " + std::to_string(cfg->applied.resolution / 10000.0) + " deg instead of the requested values");
  }
  applied_ = cfg->applied;

  ScanDataConfig content;
  content.remission = config_.rssi;
  content.time = true;
  transact(setScanDataConfig(d, content), "sWA");

  const auto started = parseResultCode(transact(startMeasurement(d), "sAN"), error);
  if (!started || *started != 0) throw ProtocolError("LMCstartmeas refused (status change not permitted)");

  const auto ready_deadline = Clock::now() + config_.ready_timeout;
  while (true) {
    const auto status = parseStatus(transact(readStatus(d), "sRA"), error);
    if (!status) throw ProtocolError("STlms: " + error);
    if (*status == LmsStatus::Measurement) break;
    if (Clock::now() > ready_deadline) {
      throw ProtocolError("the scanner did not become ready within " + std::to_string(config_.ready_timeout.count()) +
                          " ms (STlms status " + std::to_string(static_cast<int>(*status)) + ")");
    }
    std::this_thread::sleep_for(milliseconds(20));
  }

  const auto ran = parseResultCode(transact(run(d), "sAN"), error);
  if (!ran || *ran != 1) throw ProtocolError("Run refused");
  transact(enableScanStream(d, true), "sEA");

  state_ = LinkState::Up;
  backoff_.reset();
  last_scan_ = linkNow(config_.clock);
}

std::optional<LaserScan> Lms151Driver::poll(milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  while (true) {
    if (!stream_) {
      if (!waitUntilBefore(config_.clock, next_attempt_, deadline)) return std::nullopt;
      try {
        connectAndStart();
      } catch (const io::DeviceError& e) {
        fail(e.what());
      }
      if (Clock::now() >= deadline) return std::nullopt;
      continue;
    }
    try {
      const auto wait_until = std::min(deadline, Clock::now() + milliseconds(20));
      if (auto t = readTelegram(wait_until)) {
        if (t->type == "sSN" && t->name == "LMDscandata") {
          DecodeError derr;
          std::string error;
          const auto data = decodeScanData(*t, derr);
          std::optional<LaserScan> scan;
          if (data) scan = toLaserScan(*data, error);
          if (!scan) {
            ++stats_.decode_errors;
            last_error_ = data ? error : derr.message;
            continue;
          }
          scan->received = Clock::now();
          last_scan_ = linkNow(config_.clock);
          state_ = LinkState::Up;
          ++stats_.scans;
          return scan;
        }
        continue;  // other telegrams are not for us
      }
      stats_.decode_errors = std::max<std::uint64_t>(stats_.decode_errors, framer_.errors());
    } catch (const io::DeviceError& e) {
      fail(e.what());
      continue;
    }
    const auto gap = linkNow(config_.clock) - last_scan_;
    const auto period = scanPeriod();
    if (gap > period * config_.stall_periods && state_ == LinkState::Up) {
      state_ = LinkState::Stalled;
      last_error_ = "no scan for " + std::to_string(std::chrono::duration_cast<milliseconds>(gap).count()) + " ms";
    }
    if (gap > period * config_.reconnect_periods) {
      fail("stalled: no scan for " + std::to_string(std::chrono::duration_cast<milliseconds>(gap).count()) +
           " ms; reconnecting");
      continue;
    }
    if (Clock::now() >= deadline) return std::nullopt;
  }
}

void Lms151Driver::shutdown() {
  if (!stream_) return;
  try {
    stream_->writeAll(encodeFrame(enableScanStream(config_.dialect, false)), config_.reply_timeout);
  } catch (const io::DeviceError&) {
  }
  stream_->close();
  stream_.reset();
  state_ = LinkState::Down;
}

}  // namespace agv::devices::sick
