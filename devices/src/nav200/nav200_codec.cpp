#include "agv/devices/nav200/nav200_codec.hpp"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <numbers>

namespace agv::devices::nav200 {

namespace {

constexpr std::size_t kOverhead = 5;  // STX, LEN, MODE, FUNCTION, BCC

void put16(std::vector<std::uint8_t>& d, std::uint16_t v) {
  d.push_back(static_cast<std::uint8_t>(v));
  d.push_back(static_cast<std::uint8_t>(v >> 8));
}
void put32(std::vector<std::uint8_t>& d, std::uint32_t v) {
  for (int shift = 0; shift < 32; shift += 8) d.push_back(static_cast<std::uint8_t>(v >> shift));
}
std::uint16_t get16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
std::uint32_t get32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | (std::uint32_t{p[1]} << 8) | (std::uint32_t{p[2]} << 16) | (std::uint32_t{p[3]} << 24);
}

Frame make(char mode, char function, std::vector<std::uint8_t> data = {}) {
  return Frame{mode, function, std::move(data)};
}

Frame withReflector(char mode, char function, std::uint8_t layer, std::uint8_t number, std::int32_t x,
                    std::int32_t y) {
  std::vector<std::uint8_t> d{layer, number};
  put32(d, static_cast<std::uint32_t>(x));
  put32(d, static_cast<std::uint32_t>(y));
  return make(mode, function, std::move(d));
}

Frame withSpeeds(char function, std::initializer_list<std::int16_t> values) {
  std::vector<std::uint8_t> d;
  for (std::int16_t v : values) put16(d, static_cast<std::uint16_t>(v));
  return make('P', function, std::move(d));
}

bool expectLength(const Frame& f, std::size_t n, const char* what, std::string& error) {
  if (f.function == 'E') {
    error = std::string(what) + ": the NAV200 answered with an error";
    return false;
  }
  if (f.data.size() != n) {
    error = std::string(what) + ": expected " + std::to_string(n) + " data bytes, got " + std::to_string(f.data.size());
    return false;
  }
  return true;
}

constexpr std::array<const char*, 8> kClasses = {
    "", "user software error", "transputer", "TPU-sensor connection", "spurious measurement",
    "spurious angular measurement", "reflector memory connection", "user computer-TPU (RS-232)"};
constexpr std::array<const char*, 10> kGroups = {
    "", "I/O telegram traffic", "standby", "reference reflectors", "download", "upload", "mapping",
    "positioning", "test", "navigation general"};
constexpr std::array<const char*, 16> kSpecs = {
    "", "unknown command", "not implemented", "wrong command", "reflector not available",
    "wrong reflector number", "wrong data block", "input not possible", "invalid layer",
    "no reflectors in layer", "all reflectors transferred", "communication error",
    "reference-reflector initialisation error", "wrong radii for effective range",
    "flash EPROM not functional", "wrong reflector radius"};

template <std::size_t N>
std::string named(const std::array<const char*, N>& names, std::uint8_t v) {
  const std::string n = std::to_string(v);
  return v > 0 && v < N ? n + " (" + names[v] + ")" : n + " (unknown)";
}

}  // namespace

std::vector<std::uint8_t> encode(const Frame& frame) {
  assert(frame.data.size() <= kMaxData && "NAV200 frame data too long");
  const std::size_t n = std::min(frame.data.size(), kMaxData);
  std::vector<std::uint8_t> out;
  out.reserve(n + kOverhead);
  out.push_back(kStx);
  out.push_back(static_cast<std::uint8_t>(n + kOverhead));
  out.push_back(static_cast<std::uint8_t>(frame.mode));
  out.push_back(static_cast<std::uint8_t>(frame.function));
  out.insert(out.end(), frame.data.begin(), frame.data.begin() + static_cast<std::ptrdiff_t>(n));
  std::uint8_t bcc = 0;
  for (std::uint8_t b : out) bcc ^= b;
  out.push_back(bcc);
  return out;
}

DecodeResult decodeFrame(std::span<const std::uint8_t> bytes) {
  DecodeResult r;
  if (bytes.empty()) return r;
  if (bytes[0] != kStx) {
    r.status = FrameStatus::Error;
    r.consumed = 1;
    r.error = "expected STX (0x02)";
    return r;
  }
  if (bytes.size() < 2) return r;
  const std::size_t len = bytes[1];
  if (len < kOverhead) {
    r.status = FrameStatus::Error;
    r.consumed = 1;
    r.error = "frame length " + std::to_string(len) + " is below the minimum of 5";
    r.error_offset = 1;
    return r;
  }
  if (bytes.size() < len) return r;
  std::uint8_t bcc = 0;
  for (std::size_t i = 0; i + 1 < len; ++i) bcc ^= bytes[i];
  if (bcc != bytes[len - 1]) {
    r.status = FrameStatus::Error;
    r.consumed = 1;
    char buf[64];
    std::snprintf(buf, sizeof buf, "BCC 0x%02X, expected 0x%02X", bytes[len - 1], bcc);
    r.error = buf;
    r.error_offset = len - 1;
    return r;
  }
  r.status = FrameStatus::Ok;
  r.consumed = len;
  r.frame.mode = static_cast<char>(bytes[2]);
  r.frame.function = static_cast<char>(bytes[3]);
  r.frame.data.assign(bytes.begin() + 4, bytes.begin() + static_cast<std::ptrdiff_t>(len - 1));
  return r;
}

void Framer::feed(std::span<const std::uint8_t> bytes) { buffer_.insert(buffer_.end(), bytes.begin(), bytes.end()); }

std::optional<Frame> Framer::next() {
  std::size_t at = 0;
  std::optional<Frame> out;
  while (at < buffer_.size()) {
    const DecodeResult r = decodeFrame(std::span<const std::uint8_t>(buffer_).subspan(at));
    if (r.status == FrameStatus::NeedMore) break;
    if (r.status == FrameStatus::Error) {
      ++errors_;
      last_error_ = r.error;
      at += r.consumed;
      // Skip to the next STX.
      while (at < buffer_.size() && buffer_[at] != kStx) ++at;
      continue;
    }
    at += r.consumed;
    out = r.frame;
    break;
  }
  buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(at));
  return out;
}

Frame enterStandby() { return make('S', 'A'); }
Frame requestVersion() { return make('S', 'V'); }
Frame requestSerialNumber() { return make('S', 'S'); }
Frame setRotationDirection(std::uint8_t direction) { return make('S', 'U', {direction}); }
Frame getReflector(std::uint8_t layer, std::uint8_t number) { return make('S', 'R', {layer, number}); }
Frame changeReflector(std::uint8_t layer, std::uint8_t number, std::int32_t x, std::int32_t y) {
  return withReflector('S', 'C', layer, number, x, y);
}
Frame insertReflector(std::uint8_t layer, std::uint8_t number, std::int32_t x, std::int32_t y) {
  return withReflector('S', 'I', layer, number, x, y);
}
Frame deleteReflector(std::uint8_t layer, std::uint8_t number) { return make('S', 'D', {layer, number}); }
Frame getReflectorRadius(std::uint8_t layer) { return make('R', 'G', {layer}); }
Frame setReflectorRadius(std::uint8_t layer, std::uint8_t radius) { return make('R', 'S', {layer, radius}); }
Frame enterPositioning() { return make('P', 'A'); }
Frame enterPositioningWithInput(std::uint8_t measurements) { return make('P', 'N', {measurements}); }
Frame getPosition() { return make('P', 'P'); }
Frame getPositionWithSpeed(std::int16_t vx, std::int16_t vy) { return withSpeeds('v', {vx, vy}); }
Frame getPositionWithSpeedRelative(std::int16_t vx, std::int16_t vy, std::int16_t w) { return withSpeeds('w', {vx, vy, w}); }
Frame getPositionWithSpeedAbsolute(std::int16_t vx, std::int16_t vy, std::int16_t w) { return withSpeeds('V', {vx, vy, w}); }
Frame changeLayer(std::uint8_t layer) { return make('P', 'L', {layer}); }
Frame changeLayerWithPosition(std::uint8_t layer, std::int32_t x, std::int32_t y, std::uint16_t orientation) {
  std::vector<std::uint8_t> d{layer};
  put32(d, static_cast<std::uint32_t>(x));
  put32(d, static_cast<std::uint32_t>(y));
  put16(d, orientation);
  return make('P', 'M', std::move(d));
}
Frame setActionRadii(std::int32_t min_mm, std::int32_t max_mm) {
  std::vector<std::uint8_t> d;
  put32(d, static_cast<std::uint32_t>(min_mm));
  put32(d, static_cast<std::uint32_t>(max_mm));
  return make('P', 'O', std::move(d));
}
Frame selectNearestReflectors(std::uint8_t count) { return make('P', 'C', {count}); }
Frame enterUpload() { return make('U', 'A'); }
Frame uploadNextReflector(std::uint8_t layer) { return make('U', 'R', {layer}); }
Frame enterDownload() { return make('D', 'A'); }
Frame downloadReflector(std::uint8_t layer, std::uint8_t number, std::int32_t x, std::int32_t y) {
  return withReflector('D', 'R', layer, number, x, y);
}
Frame enterMapping() { return make('M', 'A'); }

double Pose::headingRad() const { return orientation / 32768.0 * std::numbers::pi; }

std::uint16_t orientationFromRad(double heading_rad) {
  double turns = heading_rad / (2.0 * std::numbers::pi);
  turns -= std::floor(turns);
  return static_cast<std::uint16_t>(std::lround(turns * 65536.0) & 0xFFFF);
}

std::string ErrorReply::describe() const {
  return "class " + named(kClasses, error_class) + ", group " + named(kGroups, group) + ", " +
         named(kSpecs, specification) + " for function '" + std::string(1, static_cast<char>(function)) + "'";
}

std::optional<Pose> decodePose(const Frame& f, std::string& error) {
  if (!expectLength(f, 12, "position reply", error)) return std::nullopt;
  Pose p;
  p.x_mm = static_cast<std::int32_t>(get32(f.data.data()));
  p.y_mm = static_cast<std::int32_t>(get32(f.data.data() + 4));
  p.orientation = get16(f.data.data() + 8);
  p.quality = f.data[10];
  p.reflectors = f.data[11];
  return p;
}

std::optional<Reflector> decodeReflector(const Frame& f, std::string& error) {
  if (!expectLength(f, 10, "reflector reply", error)) return std::nullopt;
  return Reflector{f.data[0], f.data[1], static_cast<std::int32_t>(get32(f.data.data() + 2)),
                   static_cast<std::int32_t>(get32(f.data.data() + 6))};
}

std::optional<ErrorReply> decodeError(const Frame& f) {
  if (f.function != 'E' || f.data.size() < 4) return std::nullopt;
  return ErrorReply{f.data[0], f.data[1], f.data[2], f.data[3]};
}

std::optional<Version> decodeVersion(const Frame& f, std::string& error) {
  if (!expectLength(f, 3, "version reply", error)) return std::nullopt;
  return Version{f.data[0], f.data[1], f.data[2]};
}

std::optional<std::pair<std::uint8_t, std::uint8_t>> decodeRadius(const Frame& f, std::string& error) {
  if (!expectLength(f, 2, "reflector radius reply", error)) return std::nullopt;
  return std::make_pair(f.data[0], f.data[1]);
}

Frame poseReply(const Pose& p) {
  std::vector<std::uint8_t> d;
  put32(d, static_cast<std::uint32_t>(p.x_mm));
  put32(d, static_cast<std::uint32_t>(p.y_mm));
  put16(d, p.orientation);
  d.push_back(p.quality);
  d.push_back(p.reflectors);
  return make('P', 'P', std::move(d));
}

Frame reflectorReply(char mode, char function, const Reflector& r) {
  return withReflector(mode, function, r.layer, r.number, r.x_mm, r.y_mm);
}

Frame errorReply(char mode, const ErrorReply& e) {
  return make(mode, 'E', {e.function, e.error_class, e.group, e.specification});
}

}  // namespace agv::devices::nav200
