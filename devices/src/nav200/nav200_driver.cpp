#include "agv/devices/nav200/nav200_driver.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <thread>

#include "agv/devices/io/endpoint.hpp"

namespace agv::devices::nav200 {

namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

std::int16_t clamp16(double v) {
  return static_cast<std::int16_t>(std::clamp(std::lround(v), -32768L, 32767L));
}

}  // namespace

Nav200Driver::Nav200Driver(Nav200Config config)
    : Nav200Driver(config, [endpoint = io::parseEndpoint(config.endpoint, io::SerialOptions{19200, io::Parity::Even, 8, 1}),
                            timeout = config.connect_timeout] { return io::openEndpoint(endpoint, timeout); }) {}

Nav200Driver::Nav200Driver(Nav200Config config, StreamFactory factory)
    : config_(std::move(config)), factory_(std::move(factory)), backoff_(config_.backoff_min, config_.backoff_max) {}

Nav200Driver::~Nav200Driver() {
  if (stream_) stream_->close();
}

void Nav200Driver::setVehicleSpeed(double vx, double vy, double omega) {
  vx_mm_s_ = clamp16(vx * 1000.0);
  vy_mm_s_ = clamp16(vy * 1000.0);
  omega_ = clamp16(omega * 32768.0 / std::numbers::pi);
}

void Nav200Driver::fail(const std::string& why) {
  last_error_ = why;
  ++stats_.failures;
  if (stream_) stream_->close();
  stream_.reset();
  framer_.clear();
  state_ = LinkState::Down;
  in_flight_ = false;
  next_attempt_ = linkNow(config_.clock) + backoff_.next();
}

std::optional<Frame> Nav200Driver::readFrame(Clock::time_point deadline) {
  std::uint8_t buf[512];
  return readFramed(*stream_, framer_, deadline, buf);
}

Frame Nav200Driver::transact(const Frame& request, char expected_mode) {
  stream_->writeAll(encode(request), config_.reply_timeout);
  const auto deadline = Clock::now() + config_.reply_timeout;
  while (auto reply = readFrame(deadline)) {
    if (const auto err = decodeError(*reply)) {
      throw ProtocolError(std::string("NAV200 refused '") + request.mode + " " + request.function + "': " + err->describe());
    }
    if (reply->mode == expected_mode) return *reply;
    // A late reply to an earlier request: skip it.
  }
  throw ProtocolError(std::string("no reply to '") + request.mode + " " + request.function + "' within " +
                      std::to_string(config_.reply_timeout.count()) + " ms");
}

void Nav200Driver::enterPositioningMode() {
  transact(enterPositioningWithInput(config_.sliding_mean), 'P');
  transact(selectNearestReflectors(config_.nearest_reflectors), 'P');
  transact(setActionRadii(config_.min_radius_mm, config_.max_radius_mm), 'P');
}

void Nav200Driver::connectAndStart() {
  state_ = LinkState::Connecting;
  framer_.clear();
  stream_ = factory_();
  ++stats_.connects;
  transact(enterStandby(), 'S');
  transact(setReflectorRadius(config_.layer, config_.reflector_radius), 'R');
  enterPositioningMode();
  state_ = LinkState::Up;
  backoff_.reset();
  missed_in_row_ = 0;
  in_flight_ = false;
  next_request_ = linkNow(config_.clock);
}

void Nav200Driver::ensureConnected() {
  if (stream_) return;
  if (linkNow(config_.clock) < next_attempt_) throw io::DeviceError("NAV200 link down: " + last_error_);
  try {
    connectAndStart();
  } catch (const io::DeviceError& e) {
    fail(e.what());
    throw;
  }
}

std::optional<Nav200Pose> Nav200Driver::poll(milliseconds timeout) {
  // A position request in flight is a state: poll(0) sends one when the rate allows and returns;
  // a later poll takes the reply, or counts it missed once its reply timeout has passed.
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
      if (!in_flight_) {
        // Rate limit: at most rate_hz requests per second.
        if (!waitUntilBefore(config_.clock, next_request_, deadline)) return std::nullopt;
        const auto sent = linkNow(config_.clock);
        next_request_ = sent + std::chrono::duration_cast<Clock::duration>(
                                   std::chrono::duration<double>(1.0 / std::max(0.1, config_.rate_hz)));
        const Frame request = omega_ != 0 ? getPositionWithSpeedRelative(vx_mm_s_, vy_mm_s_, omega_)
                                          : getPositionWithSpeed(vx_mm_s_, vy_mm_s_);
        stream_->writeAll(encode(request), config_.reply_timeout);
        in_flight_ = true;
        reply_deadline_ = sent + config_.reply_timeout;
      }
      std::optional<Frame> reply;
      // Bytes are waited for on the steady clock: until the caller's deadline, and with the
      // steady clock as the link's, not past the reply's either.
      const auto read_until = config_.clock ? deadline : std::min(deadline, reply_deadline_);
      while ((reply = readFrame(read_until))) {
        if (reply->mode == 'P' && (reply->function == 'P' || reply->function == 'E')) break;
      }
      if (!reply) {
        if (linkNow(config_.clock) < reply_deadline_) return std::nullopt;  // still in flight
        in_flight_ = false;
        ++stats_.missed_replies;
        state_ = LinkState::Stalled;
        if (++missed_in_row_ >= config_.max_missed_replies) {
          fail("no position reply " + std::to_string(missed_in_row_) + " times in a row; reconnecting");
        } else {
          last_error_ = "no reply to a position request within " + std::to_string(config_.reply_timeout.count()) + " ms";
        }
        if (Clock::now() >= deadline) return std::nullopt;
        continue;
      }
      in_flight_ = false;
      missed_in_row_ = 0;
      if (const auto err = decodeError(*reply)) {
        // The unit is up but cannot position (e.g. no reflectors in the layer): no fix.
        last_error_ = "position request refused: " + err->describe();
        state_ = LinkState::Up;
        Nav200Pose none;
        none.quality = 0xFF;
        none.received = Clock::now();
        ++stats_.invalid_poses;
        return none;
      }
      std::string error;
      const auto p = decodePose(*reply, error);
      if (!p) {
        last_error_ = error;
        continue;
      }
      Nav200Pose pose;
      pose.x_m = p->x_mm / 1000.0;
      pose.y_m = p->y_mm / 1000.0;
      pose.heading_rad = std::remainder(p->headingRad(), 2.0 * std::numbers::pi);
      pose.quality = p->quality;
      pose.reflectors = p->reflectors;
      pose.valid = p->valid();
      pose.received = Clock::now();
      state_ = LinkState::Up;
      ++stats_.poses;
      if (!pose.valid) ++stats_.invalid_poses;
      return pose;
    } catch (const io::DeviceError& e) {
      fail(e.what());
    }
    if (Clock::now() >= deadline) return std::nullopt;
  }
}

std::vector<Reflector> Nav200Driver::uploadReflectors(std::uint8_t layer) {
  ensureConnected();
  in_flight_ = false;  // its late reply is skipped like any other
  std::vector<Reflector> out;
  try {
    transact(enterUpload(), 'U');
    for (int i = 0; i < 256; ++i) {
      stream_->writeAll(encode(uploadNextReflector(layer)), config_.reply_timeout);
      const auto reply = readFrame(Clock::now() + config_.reply_timeout);
      if (!reply) throw ProtocolError("no reply to 'U R' during upload");
      if (decodeError(*reply)) break;  // all reflectors transferred
      std::string error;
      const auto r = decodeReflector(*reply, error);
      if (!r) throw ProtocolError("upload: " + error);
      out.push_back(*r);
    }
    enterPositioningMode();
  } catch (const io::DeviceError& e) {
    fail(e.what());
    throw;
  }
  return out;
}

void Nav200Driver::downloadReflectors(std::uint8_t layer, const std::vector<Reflector>& reflectors) {
  ensureConnected();
  in_flight_ = false;
  try {
    transact(enterDownload(), 'D');
    for (const Reflector& r : reflectors) transact(downloadReflector(layer, r.number, r.x_mm, r.y_mm), 'D');
    enterPositioningMode();
  } catch (const io::DeviceError& e) {
    fail(e.what());
    throw;
  }
}

void Nav200Driver::shutdown() {
  if (!stream_) return;
  try {
    stream_->writeAll(encode(enterStandby()), config_.reply_timeout);
  } catch (const io::DeviceError&) {
  }
  stream_->close();
  stream_.reset();
  state_ = LinkState::Down;
}

}  // namespace agv::devices::nav200
