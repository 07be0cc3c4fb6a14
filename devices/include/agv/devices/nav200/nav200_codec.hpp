#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace agv::devices::nav200 {

/// A NAV200 frame: STX, LEN (whole frame, STX and BCC included), MODE, FUNCTION, data, BCC (XOR
/// of all bytes before it). Multi-byte data little-endian (PROTOCOLS.md section 2; the layout
/// follows Player's sicknav200 driver, not a SICK manual).
struct Frame {
  char mode = 'S';
  char function = 'A';
  std::vector<std::uint8_t> data;
  friend bool operator==(const Frame&, const Frame&) = default;
};

inline constexpr std::uint8_t kStx = 0x02;
inline constexpr std::size_t kMaxData = 250;  ///< LEN is one byte: data + 5 <= 255

/// Encodes a frame; data longer than kMaxData is a programming error (assert) and is truncated.
std::vector<std::uint8_t> encode(const Frame& frame);

enum class FrameStatus { Ok, NeedMore, Error };

struct DecodeResult {
  FrameStatus status = FrameStatus::NeedMore;
  Frame frame;
  std::size_t consumed = 0;  ///< bytes of the frame (Ok) or to drop (Error)
  std::string error;
  std::size_t error_offset = 0;
};

/// Decodes the frame at the start of `bytes`. Never throws on wire input.
DecodeResult decodeFrame(std::span<const std::uint8_t> bytes);

/// Re-assembles frames from a byte stream; after garbage or a bad BCC it resynchronises at the
/// next STX. Errors are counted, the last kept.
class Framer {
 public:
  void feed(std::span<const std::uint8_t> bytes);
  std::optional<Frame> next();
  std::size_t errors() const { return errors_; }
  const std::string& lastError() const { return last_error_; }
  void clear() { buffer_.clear(); }

 private:
  std::vector<std::uint8_t> buffer_;
  std::size_t errors_ = 0;
  std::string last_error_;
};

// --- Commands (host -> NAV200) ------------------------------------------------------------------

Frame enterStandby();                                        // S A
Frame requestVersion();                                      // S V
Frame requestSerialNumber();                                 // S S
Frame setRotationDirection(std::uint8_t direction);          // S U
Frame getReflector(std::uint8_t layer, std::uint8_t number); // S R
Frame changeReflector(std::uint8_t layer, std::uint8_t number, std::int32_t x_mm, std::int32_t y_mm);  // S C
Frame insertReflector(std::uint8_t layer, std::uint8_t number, std::int32_t x_mm, std::int32_t y_mm);  // S I
Frame deleteReflector(std::uint8_t layer, std::uint8_t number);  // S D
Frame getReflectorRadius(std::uint8_t layer);                // R G
Frame setReflectorRadius(std::uint8_t layer, std::uint8_t radius);  // R S
Frame enterPositioning();                                    // P A
Frame enterPositioningWithInput(std::uint8_t measurements);  // P N (sliding mean)
Frame getPosition();                                         // P P
/// P v: position with the vehicle's speed (mm/s, vehicle frame).
Frame getPositionWithSpeed(std::int16_t vx_mm_s, std::int16_t vy_mm_s);
/// P w: relative speed and angular speed (65536 units per turn, per second).
Frame getPositionWithSpeedRelative(std::int16_t vx_mm_s, std::int16_t vy_mm_s, std::int16_t omega);
/// P V: speed and angular speed in the world frame.
Frame getPositionWithSpeedAbsolute(std::int16_t vx_mm_s, std::int16_t vy_mm_s, std::int16_t omega);
Frame changeLayer(std::uint8_t layer);                       // P L
Frame changeLayerWithPosition(std::uint8_t layer, std::int32_t x_mm, std::int32_t y_mm, std::uint16_t orientation);  // P M
Frame setActionRadii(std::int32_t min_mm, std::int32_t max_mm);  // P O
Frame selectNearestReflectors(std::uint8_t count);           // P C
Frame enterUpload();                                         // U A
Frame uploadNextReflector(std::uint8_t layer);               // U R
Frame enterDownload();                                       // D A
Frame downloadReflector(std::uint8_t layer, std::uint8_t number, std::int32_t x_mm, std::int32_t y_mm);  // D R
Frame enterMapping();                                        // M A

// --- Replies (NAV200 -> host) -------------------------------------------------------------------

/// A position fix (reply to P P / P v / P w / P V, LEN 17).
struct Pose {
  std::int32_t x_mm = 0;
  std::int32_t y_mm = 0;
  std::uint16_t orientation = 0;  ///< 65536 units per 360 deg
  std::uint8_t quality = 0;       ///< 0xFE and 0xFF: no valid position
  std::uint8_t reflectors = 0;    ///< reflectors used
  bool valid() const { return quality < 0xFE; }
  double headingRad() const;
  friend bool operator==(const Pose&, const Pose&) = default;
};

struct Reflector {
  std::uint8_t layer = 0;
  std::uint8_t number = 0;
  std::int32_t x_mm = 0;
  std::int32_t y_mm = 0;
  friend bool operator==(const Reflector&, const Reflector&) = default;
};

/// An error reply: FUNCTION 'E', data: failed function, class, group, specification.
struct ErrorReply {
  std::uint8_t function = 0;
  std::uint8_t error_class = 0;
  std::uint8_t group = 0;
  std::uint8_t specification = 0;
  /// e.g. "class 1 (user software error), group 7 (positioning), 9 (no reflectors in layer)"
  std::string describe() const;
};

struct Version {
  std::uint8_t major = 0, minor = 0, patch = 0;
};

std::optional<Pose> decodePose(const Frame& reply, std::string& error);
std::optional<Reflector> decodeReflector(const Frame& reply, std::string& error);
std::optional<ErrorReply> decodeError(const Frame& reply);
std::optional<Version> decodeVersion(const Frame& reply, std::string& error);
/// Reflector radius reply (R G / R S): layer and radius.
std::optional<std::pair<std::uint8_t, std::uint8_t>> decodeRadius(const Frame& reply, std::string& error);

Frame poseReply(const Pose& pose);
Frame reflectorReply(char mode, char function, const Reflector& r);
Frame errorReply(char mode, const ErrorReply& e);
std::uint16_t orientationFromRad(double heading_rad);

}  // namespace agv::devices::nav200
