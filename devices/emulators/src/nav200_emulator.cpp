#include "agv/devices/emulators/nav200_emulator.hpp"

#include <cmath>
#include <numbers>
#include <thread>

#include "agv/devices/io/serial_stream.hpp"

namespace agv::devices::emulators {

using namespace agv::devices::nav200;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

namespace {

constexpr std::uint8_t kClassUser = 1;
constexpr std::uint8_t kGroupTraffic = 1, kGroupUpload = 5, kGroupPositioning = 7, kGroupStandby = 2,
                       kGroupDownload = 4, kGroupReference = 3;
constexpr std::uint8_t kSpecUnknown = 1, kSpecWrongCommand = 3, kSpecNotAvailable = 4, kSpecInvalidLayer = 8,
                       kSpecNoReflectors = 9, kSpecAllTransferred = 10, kSpecWrongData = 6;

double uniform(std::uint64_t& s) {
  s ^= s << 13;
  s ^= s >> 7;
  s ^= s << 17;
  return static_cast<double>(s >> 11) * 0x1.0p-53;
}

/// Standard normal by Box-Muller.
double gaussian(std::uint64_t& s) {
  const double u1 = std::max(uniform(s), 1e-300), u2 = uniform(s);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

std::int32_t read32(const std::vector<std::uint8_t>& d, std::size_t at) {
  return static_cast<std::int32_t>(std::uint32_t{d[at]} | (std::uint32_t{d[at + 1]} << 8) |
                                   (std::uint32_t{d[at + 2]} << 16) | (std::uint32_t{d[at + 3]} << 24));
}

Frame echo(const Frame& request) { return request; }

std::uint64_t seedState(std::uint64_t seed) { return seed * 2654435761ULL + 1; }

}  // namespace

Nav200Emulator::Nav200Emulator(Nav200EmulatorConfig config, PoseSource source)
    : config_(config), source_(std::move(source)), rng_(seedState(config.seed)) {
  radii_[0] = 45;
}

Nav200Emulator::~Nav200Emulator() { stop(); }

int Nav200Emulator::startTcp(const std::string& bind_address, int port) {
  listener_ = std::make_unique<io::TcpListener>(bind_address, port);
  started_ = Clock::now();
  host_.start([this](milliseconds t) -> std::unique_ptr<io::ByteStream> { return listener_->accept(t); },
              [this](io::ByteStream& s) { runSession(s); },
              [this](bool open) { open ? listener_->resume() : listener_->suspend(); });
  return listener_->port();
}

std::string Nav200Emulator::startPty() {
  io::PtyPair pty = io::openPty();
  const std::string path = pty.slave_path;
  pty_master_ = std::move(pty.master);
  started_ = Clock::now();
  // One stream for the emulator's lifetime: a serial line does not "connect".
  host_.start(
      [this, used = false](milliseconds t) mutable -> std::unique_ptr<io::ByteStream> {
        if (used) {
          std::this_thread::sleep_for(t);
          return nullptr;
        }
        used = true;
        struct Borrowed final : io::ByteStream {
          explicit Borrowed(io::ByteStream& s) : s_(s) {}
          io::ReadResult readSome(std::span<std::uint8_t> out, milliseconds timeout) override {
            const auto r = s_.readSome(out, timeout);
            if (r.status == io::ReadStatus::Closed) {  // no process has the slave open yet
              std::this_thread::sleep_for(timeout);
              return {io::ReadStatus::Timeout, 0};
            }
            return r;
          }
          void writeAll(std::span<const std::uint8_t> b, milliseconds timeout) override { s_.writeAll(b, timeout); }
          void close() override {}
          std::string describe() const override { return s_.describe(); }
          io::ByteStream& s_;
        };
        return std::make_unique<Borrowed>(*pty_master_);
      },
      [this](io::ByteStream& s) { runSession(s); });
  return path;
}

void Nav200Emulator::stop() {
  host_.stop();
  if (listener_) listener_->close();
  if (pty_master_) pty_master_->close();
}

void Nav200Emulator::setReflectors(std::uint8_t layer, std::vector<Reflector> reflectors) {
  std::lock_guard lock(mutex_);
  layers_[layer] = std::move(reflectors);
}

std::vector<Reflector> Nav200Emulator::reflectors(std::uint8_t layer) const {
  std::lock_guard lock(mutex_);
  const auto it = layers_.find(layer);
  return it == layers_.end() ? std::vector<Reflector>{} : it->second;
}

std::uint8_t Nav200Emulator::reflectorRadius(std::uint8_t layer) const {
  std::lock_guard lock(mutex_);
  const auto it = radii_.find(layer);
  return it == radii_.end() ? 0 : it->second;
}

Frame Nav200Emulator::handle(const Frame& q) {
  const auto refuse = [&](std::uint8_t group, std::uint8_t spec) {
    return errorReply(q.mode, ErrorReply{static_cast<std::uint8_t>(q.function), kClassUser, group, spec});
  };
  const auto need = [&](std::size_t n) { return q.data.size() == n; };
  const std::string key{q.mode, q.function};
  if (key == "SA") {
    mode_ = 'S';
    return echo(q);
  }
  if (key == "SV") return Frame{'S', 'V', {1, 4, 2}};
  if (key == "SS") return Frame{'S', 'S', {static_cast<std::uint8_t>(config_.serial_number), static_cast<std::uint8_t>(config_.serial_number >> 8)}};
  if (key == "SR") {
    if (!need(2)) return refuse(kGroupReference, kSpecWrongData);
    const auto layer = reflectors(q.data[0]);
    for (const Reflector& r : layer) {
      if (r.number == q.data[1]) return reflectorReply('S', 'R', r);
    }
    return refuse(kGroupReference, kSpecNotAvailable);
  }
  if (key == "RS" || key == "RG") {
    if (q.data.empty() || (key == "RS" && !need(2))) return refuse(kGroupStandby, kSpecWrongData);
    std::lock_guard lock(mutex_);
    if (key == "RS") radii_[q.data[0]] = q.data[1];
    return Frame{'R', q.function, {q.data[0], radii_[q.data[0]]}};
  }
  if (key == "PA" || key == "PN") {
    mode_ = 'P';
    return Frame{'P', 'A', {}};
  }
  if (q.mode == 'P' && (q.function == 'C' || q.function == 'O' || q.function == 'L' || q.function == 'M')) {
    if (mode_ != 'P') return refuse(kGroupPositioning, kSpecWrongCommand);
    return echo(q);
  }
  if (q.mode == 'P' && (q.function == 'P' || q.function == 'v' || q.function == 'w' || q.function == 'V')) {
    if (mode_ != 'P') return refuse(kGroupPositioning, kSpecWrongCommand);
    if (q.data.size() >= 2) last_vx_ = static_cast<std::int16_t>(q.data[0] | (q.data[1] << 8));
    const double t = std::chrono::duration<double>(Clock::now() - started_).count();
    if (reseed_pending_.exchange(false)) rng_ = seedState(reseed_value_);
    const PoseSample truth = source_ ? source_(t) : PoseSample{};
    Pose p;
    p.reflectors = static_cast<std::uint8_t>(std::clamp(truth.visible_reflectors, 0, 255));
    if (truth.visible_reflectors < config_.min_reflectors || uniform(rng_) < config_.dropout_probability) {
      p.quality = 0xFF;
    } else {
      p.x_mm = static_cast<std::int32_t>(std::lround((truth.x_m + config_.position_noise_m * gaussian(rng_)) * 1000.0));
      p.y_mm = static_cast<std::int32_t>(std::lround((truth.y_m + config_.position_noise_m * gaussian(rng_)) * 1000.0));
      p.orientation = orientationFromRad(truth.heading_rad + config_.heading_noise_rad * gaussian(rng_));
      p.quality = static_cast<std::uint8_t>(std::clamp(40 + 10 * truth.visible_reflectors, 0, 100));
    }
    ++poses_sent_;
    return poseReply(p);
  }
  if (key == "UA") {
    mode_ = 'U';
    upload_cursor_ = 0;
    return echo(q);
  }
  if (key == "UR") {
    if (mode_ != 'U') return refuse(kGroupUpload, kSpecWrongCommand);
    if (!need(1)) return refuse(kGroupUpload, kSpecWrongData);
    const auto layer = reflectors(q.data[0]);
    if (upload_cursor_ >= layer.size()) return refuse(kGroupUpload, layer.empty() ? kSpecNoReflectors : kSpecAllTransferred);
    return reflectorReply('U', 'R', layer[upload_cursor_++]);
  }
  if (key == "DA") {
    mode_ = 'D';
    download_started_ = false;
    return echo(q);
  }
  if (key == "DR") {
    if (mode_ != 'D') return refuse(kGroupDownload, kSpecWrongCommand);
    if (!need(10)) return refuse(kGroupDownload, kSpecWrongData);
    if (q.data[0] > 7) return refuse(kGroupDownload, kSpecInvalidLayer);
    std::lock_guard lock(mutex_);
    auto& layer = layers_[q.data[0]];
    if (!download_started_) layer.clear();  // a download replaces the layer
    download_started_ = true;
    layer.push_back(Reflector{q.data[0], q.data[1], read32(q.data, 2), read32(q.data, 6)});
    return Frame{'D', 'R', {q.data[0], q.data[1]}};
  }
  return refuse(kGroupTraffic, kSpecUnknown);
}

void Nav200Emulator::runSession(io::ByteStream& stream) {
  struct InSession {
    std::atomic<bool>& flag;
    explicit InSession(std::atomic<bool>& f) : flag(f) { flag = true; }
    ~InSession() { flag = false; }
  } in_session(in_session_);
  Framer framer;
  mode_ = 'S';
  std::uint8_t buf[512];
  std::uint64_t seed = config_.seed;
  bool corrupt_next = false;
  const FaultSchedule& faults = host_.schedule();
  Clock::time_point next_junk{};
  while (!host_.stopping()) {
    for (const auto& [fault, duration] : host_.takeFaults()) {
      if (fault == Fault::CloseConnection) return;
      if (fault == Fault::Garbage) stream.writeAll(EmulatorHost::garbage(23, seed), milliseconds(500));
      if (fault == Fault::CorruptChecksum) corrupt_next = true;
    }
    if (faults.down()) return;
    if (faults.garbling() && Clock::now() >= next_junk) {
      stream.writeAll(EmulatorHost::garbage(23, seed), milliseconds(500));
      next_junk = Clock::now() + milliseconds(20);
    }
    const io::ReadResult r = stream.readSome(buf, milliseconds(5));
    if (r.status == io::ReadStatus::Closed) return;
    if (r.status != io::ReadStatus::Ok) continue;
    framer.feed(std::span(buf, r.bytes));
    while (auto request = framer.next()) {
      if (faults.stalled()) continue;  // a stalled unit swallows requests
      auto reply = encode(handle(*request));
      if (corrupt_next || faults.corrupting()) {
        corrupt_next = false;
        reply.back() ^= 0x5A;
      }
      stream.writeAll(reply, milliseconds(500));
    }
  }
}

}  // namespace agv::devices::emulators
