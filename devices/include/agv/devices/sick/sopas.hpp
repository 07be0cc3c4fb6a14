#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace agv::devices::sick {

/// The two SOPAS dialects: CoLa A (ASCII between STX and ETX) and CoLa B (binary, 02020202, length,
/// payload, XOR). See shared/PROTOCOLS.md section 1.3 and 1.4.
enum class Dialect { ColaA, ColaB };
std::string_view toString(Dialect d);

/// One SOPAS telegram: "<type> <name>[ <args>]".
///
/// `args` are the bytes after "<name> ": binary arguments in CoLa B, the ASCII argument text in
/// CoLa A (tokens separated by single spaces). `trailing_space` records whether a CoLa B payload
/// had the space after the name with no arguments following (device replies to writes do).
struct Telegram {
  Dialect dialect = Dialect::ColaB;
  std::string type;  ///< sRN, sRA, sWN, sWA, sMN, sAN, sEN, sEA, sSN, sFA
  std::string name;  ///< LMDscandata, SetAccessMode, ... (empty for sFA)
  std::vector<std::uint8_t> args;
  bool trailing_space = false;
};

/// A problem in received bytes: what was wrong, at which byte offset of the frame or stream.
struct DecodeError {
  std::string message;
  std::size_t offset = 0;
};

enum class FrameStatus { Ok, NeedMore, Error };

struct FrameResult {
  FrameStatus status = FrameStatus::NeedMore;
  Telegram telegram;
  std::size_t consumed = 0;  ///< bytes of the frame (Ok) or bytes to drop (Error)
  DecodeError error;
};

/// Decodes the one frame at the start of `bytes` (STX or 02020202 must be at offset 0).
/// Never throws on wire input.
FrameResult decodeFrame(std::span<const std::uint8_t> bytes);

/// Splits the payload of a frame ("sRA LMDscandata ...") into type, name and arguments.
bool parsePayload(Dialect dialect, std::span<const std::uint8_t> payload, Telegram& out,
                  DecodeError& error);

/// Encodes a telegram in its dialect, framing included.
std::vector<std::uint8_t> encodeFrame(const Telegram& telegram);
std::vector<std::uint8_t> frameColaA(std::span<const std::uint8_t> payload);
std::vector<std::uint8_t> frameColaB(std::span<const std::uint8_t> payload);
std::uint8_t xorChecksum(std::span<const std::uint8_t> bytes);

/// Re-assembles telegrams from a byte stream of either dialect. Garbage before a frame start is
/// skipped; a CoLa B frame is delimited by its length field (payloads may contain 02 02 02 02) and
/// after a checksum failure the framer resynchronises at the next start. Errors are counted and
/// the last one kept; they never stop the stream.
class SopasFramer {
 public:
  explicit SopasFramer(std::size_t max_frame_bytes = 1 << 20) : max_frame_(max_frame_bytes) {}
  void feed(std::span<const std::uint8_t> bytes);
  /// The next complete telegram, if any.
  std::optional<Telegram> next();
  std::size_t errors() const { return errors_; }
  const DecodeError& lastError() const { return last_error_; }
  std::size_t skippedBytes() const { return skipped_; }
  std::size_t buffered() const { return buffer_.size() - start_; }
  void clear();

 private:
  std::vector<std::uint8_t> buffer_;
  std::size_t start_ = 0;
  std::size_t max_frame_;
  std::size_t errors_ = 0;
  std::size_t skipped_ = 0;
  std::size_t stream_offset_ = 0;  ///< offset in the stream of buffer_[start_]
  DecodeError last_error_;
};

// --- Argument readers and writers ---------------------------------------------------------------
//
// SOPAS arguments are not self-describing: each command has a fixed schema. The readers give the
// same typed view of both dialects so that one decoder serves both.

/// Reads typed arguments from CoLa B bytes (big-endian). Views the bytes: they must outlive it.
class BinaryReader {
 public:
  explicit BinaryReader(std::span<const std::uint8_t> bytes) : bytes_(bytes) {}
  bool u8(std::uint8_t& v);
  bool u16(std::uint16_t& v);
  bool u32(std::uint32_t& v);
  bool i16(std::int16_t& v);
  bool i32(std::int32_t& v);
  bool f32(float& v);
  /// A string with a UInt16 length prefix.
  bool string16(std::string& v);
  /// A string with a UInt8 length prefix.
  bool string8(std::string& v);
  /// Exactly `n` characters (fixed-width names such as "DIST1").
  bool fixed(std::size_t n, std::string& v);
  std::size_t offset() const { return pos_; }
  std::size_t remaining() const { return bytes_.size() - pos_; }
  const std::string& error() const { return error_; }

 private:
  bool need(std::size_t n, const char* what);
  std::span<const std::uint8_t> bytes_;
  std::size_t pos_ = 0;
  std::string error_;
};

/// Reads typed arguments from CoLa A text (a view: the text must outlive the reader): hex numbers (upper or lower case, no prefix), signed
/// decimals with '+' or '-', 32-bit two's complement for negative Int32, floats as 8 hex digits of
/// the IEEE-754 pattern, strings as a hex length, a space and that many characters (which may
/// contain spaces).
class AsciiReader {
 public:
  explicit AsciiReader(std::span<const std::uint8_t> text) : text_(text) {}
  bool u8(std::uint8_t& v);
  bool u16(std::uint16_t& v);
  bool u32(std::uint32_t& v);
  bool i16(std::int16_t& v);
  bool i32(std::int32_t& v);
  bool f32(float& v);
  bool string16(std::string& v) { return lengthString(v); }
  bool string8(std::string& v) { return lengthString(v); }
  bool fixed(std::size_t n, std::string& v);
  std::size_t offset() const { return pos_; }
  std::size_t remaining() const { return text_.size() - pos_; }
  const std::string& error() const { return error_; }

 private:
  bool token(std::string_view& out, const char* what);
  bool number(std::uint64_t max, bool allow_negative, std::int64_t& out, const char* what);
  bool lengthString(std::string& v);
  std::span<const std::uint8_t> text_;
  std::size_t pos_ = 0;
  std::string error_;
};

/// Writes typed arguments in CoLa B.
class BinaryWriter {
 public:
  void u8(std::uint8_t v) { out_.push_back(v); }
  void u16(std::uint16_t v);
  void u32(std::uint32_t v);
  void i16(std::int16_t v) { u16(static_cast<std::uint16_t>(v)); }
  void i32(std::int32_t v) { u32(static_cast<std::uint32_t>(v)); }
  void f32(float v);
  void string16(std::string_view s);
  void string8(std::string_view s);
  void fixed(std::string_view s) { out_.insert(out_.end(), s.begin(), s.end()); }
  std::vector<std::uint8_t>& bytes() { return out_; }

 private:
  std::vector<std::uint8_t> out_;
};

/// Writes typed arguments in CoLa A, the way the device answers: upper-case hex without leading
/// zeros, negative numbers as two's complement of their width.
class AsciiWriter {
 public:
  void u8(std::uint8_t v) { hex(v); }
  void u16(std::uint16_t v) { hex(v); }
  void u32(std::uint32_t v) { hex(v); }
  void i16(std::int16_t v) { hex(static_cast<std::uint16_t>(v)); }
  void i32(std::int32_t v) { hex(static_cast<std::uint32_t>(v)); }
  void f32(float v);
  void string16(std::string_view s) { lengthString(s); }
  void string8(std::string_view s) { lengthString(s); }
  void fixed(std::string_view s) { token(s); }
  /// A signed decimal with an explicit sign, as requests often carry ("+2500", "-450000").
  void signedDecimal(std::int64_t v);
  void token(std::string_view s);
  std::vector<std::uint8_t>& bytes() { return out_; }

 private:
  void hex(std::uint64_t v);
  void lengthString(std::string_view s);
  std::vector<std::uint8_t> out_;
};

/// SOPAS error code names (sFA), e.g. 8 -> "Sopas_Error_BUFFER_UNDERFLOW".
std::string_view sopasErrorName(std::uint16_t code);

/// Decodes an sFA telegram's error code (hex in CoLa A, UInt16 in CoLa B).
std::optional<std::uint16_t> sopasErrorCode(const Telegram& t);

}  // namespace agv::devices::sick
