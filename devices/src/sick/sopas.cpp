#include "agv/devices/sick/sopas.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>

namespace agv::devices::sick {

namespace {

constexpr std::uint8_t kStx = 0x02;
constexpr std::uint8_t kEtx = 0x03;
constexpr std::size_t kColaBHeader = 8;  // 02 02 02 02 + UInt32 length

bool isColaBStart(std::span<const std::uint8_t> b) {
  return b.size() >= 4 && b[0] == kStx && b[1] == kStx && b[2] == kStx && b[3] == kStx;
}

std::uint32_t readBE32(const std::uint8_t* p) {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) | p[3];
}

constexpr std::array<std::string_view, 27> kErrorNames = {
    "Sopas_Ok",
    "Sopas_Error_METHODIN_ACCESSDENIED",
    "Sopas_Error_METHODIN_UNKNOWNINDEX",
    "Sopas_Error_VARIABLE_UNKNOWNINDEX",
    "Sopas_Error_LOCALCONDITIONFAILED",
    "Sopas_Error_INVALID_DATA",
    "Sopas_Error_UNKNOWN_ERROR",
    "Sopas_Error_BUFFER_OVERFLOW",
    "Sopas_Error_BUFFER_UNDERFLOW",
    "Sopas_Error_ERROR_UNKNOWN_TYPE",
    "Sopas_Error_VARIABLE_WRITE_ACCESSDENIED",
    "Sopas_Error_UNKNOWN_CMD_FOR_NAMESERVER",
    "Sopas_Error_UNKNOWN_COLA_COMMAND",
    "Sopas_Error_METHODIN_SERVER_BUSY",
    "Sopas_Error_FLEX_OUT_OF_BOUNDS",
    "Sopas_Error_EVENTREG_UNKNOWNINDEX",
    "Sopas_Error_COLA_A_VALUE_OVERFLOW",
    "Sopas_Error_COLA_A_INVALID_CHARACTER",
    "Sopas_Error_OSAI_NO_MESSAGE",
    "Sopas_Error_OSAI_NO_ANSWER_MESSAGE",
    "Sopas_Error_INTERNAL",
    "Sopas_Error_HubAddressCorrupted",
    "Sopas_Error_HubAddressDecoding",
    "Sopas_Error_HubAddressAddressExceeded",
    "Sopas_Error_HubAddressBlankExpected",
    "Sopas_Error_AsyncMethodsAreSuppressed",
    "Sopas_Error_ComplexArraysNotSupported",
};

int hexDigit(std::uint8_t c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

}  // namespace

std::string_view toString(Dialect d) { return d == Dialect::ColaA ? "A" : "B"; }

std::string_view sopasErrorName(std::uint16_t code) {
  if (code < kErrorNames.size()) return kErrorNames[code];
  return "Sopas_Error_UNKNOWN_CODE";
}

std::uint8_t xorChecksum(std::span<const std::uint8_t> bytes) {
  std::uint8_t x = 0;
  for (std::uint8_t b : bytes) x ^= b;
  return x;
}

bool parsePayload(Dialect dialect, std::span<const std::uint8_t> payload, Telegram& out,
                  DecodeError& error) {
  out = Telegram{};
  out.dialect = dialect;
  if (payload.size() < 3) {
    error = {"payload of " + std::to_string(payload.size()) + " bytes is too short for a command type", 0};
    return false;
  }
  out.type.assign(payload.begin(), payload.begin() + 3);
  if (out.type[0] != 's' || !std::isalpha(static_cast<unsigned char>(out.type[1])) ||
      !std::isalpha(static_cast<unsigned char>(out.type[2]))) {
    error = {"command type '" + out.type + "' is not a SOPAS type (sRN, sRA, sMN, ...)", 0};
    return false;
  }
  if (out.type == "sFA") {
    // Error reply: no name; the code follows (after a space in CoLa A).
    std::size_t at = 3;
    if (dialect == Dialect::ColaA && at < payload.size() && payload[at] == ' ') ++at;
    out.args.assign(payload.begin() + static_cast<std::ptrdiff_t>(at), payload.end());
    return true;
  }
  if (payload.size() == 3) return true;  // a bare type
  if (payload[3] != ' ') {
    error = {"expected a space after the command type", 3};
    return false;
  }
  std::size_t name_end = 4;
  while (name_end < payload.size() && payload[name_end] != ' ') ++name_end;
  out.name.assign(payload.begin() + 4, payload.begin() + static_cast<std::ptrdiff_t>(name_end));
  if (out.name.empty()) {
    error = {"empty command name", 4};
    return false;
  }
  if (name_end < payload.size()) {
    out.args.assign(payload.begin() + static_cast<std::ptrdiff_t>(name_end + 1), payload.end());
    out.trailing_space = out.args.empty();
  }
  return true;
}

FrameResult decodeFrame(std::span<const std::uint8_t> bytes) {
  FrameResult r;
  if (bytes.empty()) return r;
  if (bytes[0] != kStx) {
    r.status = FrameStatus::Error;
    r.consumed = 1;
    r.error = {"expected STX (0x02) at the start of a telegram", 0};
    return r;
  }
  if (bytes.size() < 4) {
    // Could be the start of a CoLa B frame or a short CoLa A frame.
    const auto etx = std::find(bytes.begin() + 1, bytes.end(), kEtx);
    if (etx == bytes.end() || std::count(bytes.begin(), etx, kStx) > 1) return r;
  }
  if (isColaBStart(bytes)) {
    if (bytes.size() < kColaBHeader) return r;
    const std::uint32_t length = readBE32(bytes.data() + 4);
    const std::size_t total = kColaBHeader + std::size_t{length} + 1;
    if (bytes.size() < total) return r;
    const auto payload = bytes.subspan(kColaBHeader, length);
    const std::uint8_t expected = xorChecksum(payload);
    if (bytes[total - 1] != expected) {
      r.status = FrameStatus::Error;
      r.consumed = 1;  // resynchronise from the next byte
      char buf[96];
      std::snprintf(buf, sizeof buf, "CoLa B checksum 0x%02X, expected 0x%02X", bytes[total - 1], expected);
      r.error = {buf, total - 1};
      return r;
    }
    if (!parsePayload(Dialect::ColaB, payload, r.telegram, r.error)) {
      r.status = FrameStatus::Error;
      r.error.offset += kColaBHeader;
      r.consumed = total;
      return r;
    }
    r.status = FrameStatus::Ok;
    r.consumed = total;
    return r;
  }
  // CoLa A: STX payload ETX, neither byte inside an ASCII payload.
  for (std::size_t i = 1; i < bytes.size(); ++i) {
    if (bytes[i] == kEtx) {
      if (!parsePayload(Dialect::ColaA, bytes.subspan(1, i - 1), r.telegram, r.error)) {
        r.status = FrameStatus::Error;
        r.error.offset += 1;
        r.consumed = i + 1;
        return r;
      }
      r.status = FrameStatus::Ok;
      r.consumed = i + 1;
      return r;
    }
    if (bytes[i] == kStx) {
      r.status = FrameStatus::Error;
      r.consumed = i;
      r.error = {"CoLa A telegram interrupted by a new STX before its ETX", i};
      return r;
    }
    if (bytes[i] < 0x20 || bytes[i] > 0x7E) {
      r.status = FrameStatus::Error;
      r.consumed = i;
      char buf[80];
      std::snprintf(buf, sizeof buf, "byte 0x%02X is not printable ASCII inside a CoLa A telegram", bytes[i]);
      r.error = {buf, i};
      return r;
    }
  }
  return r;  // no ETX yet
}

std::vector<std::uint8_t> frameColaA(std::span<const std::uint8_t> payload) {
  std::vector<std::uint8_t> out;
  out.reserve(payload.size() + 2);
  out.push_back(kStx);
  out.insert(out.end(), payload.begin(), payload.end());
  out.push_back(kEtx);
  return out;
}

std::vector<std::uint8_t> frameColaB(std::span<const std::uint8_t> payload) {
  std::vector<std::uint8_t> out = {kStx, kStx, kStx, kStx};
  const auto n = static_cast<std::uint32_t>(payload.size());
  for (int shift = 24; shift >= 0; shift -= 8) out.push_back(static_cast<std::uint8_t>(n >> shift));
  out.insert(out.end(), payload.begin(), payload.end());
  out.push_back(xorChecksum(payload));
  return out;
}

std::vector<std::uint8_t> encodeFrame(const Telegram& t) {
  std::vector<std::uint8_t> payload(t.type.begin(), t.type.end());
  if (t.type == "sFA") {
    if (t.dialect == Dialect::ColaA) payload.push_back(' ');
  } else if (!t.name.empty()) {
    payload.push_back(' ');
    payload.insert(payload.end(), t.name.begin(), t.name.end());
    if (!t.args.empty() || t.trailing_space) payload.push_back(' ');
  }
  payload.insert(payload.end(), t.args.begin(), t.args.end());
  return t.dialect == Dialect::ColaA ? frameColaA(payload) : frameColaB(payload);
}

// --- SopasFramer ------------------------------------------------------------------------------------

void SopasFramer::feed(std::span<const std::uint8_t> bytes) {
  if (start_ > 0 && start_ >= buffer_.size() / 2) {
    buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(start_));
    start_ = 0;
  }
  buffer_.insert(buffer_.end(), bytes.begin(), bytes.end());
}

void SopasFramer::clear() {
  buffer_.clear();
  start_ = 0;
}

std::optional<Telegram> SopasFramer::next() {
  while (start_ < buffer_.size()) {
    // Skip garbage up to the next STX.
    if (buffer_[start_] != kStx) {
      const auto stx = std::find(buffer_.begin() + static_cast<std::ptrdiff_t>(start_), buffer_.end(), kStx);
      const auto skip = static_cast<std::size_t>(stx - buffer_.begin()) - start_;
      skipped_ += skip;
      stream_offset_ += skip;
      start_ += skip;
      ++errors_;
      last_error_ = {"skipped " + std::to_string(skip) + " bytes before a telegram start", stream_offset_ - skip};
      continue;
    }
    const auto view = std::span<const std::uint8_t>(buffer_).subspan(start_);
    // A CoLa B length beyond the limit is garbage that happens to start with 02 02 02 02.
    if (isColaBStart(view) && view.size() >= kColaBHeader && readBE32(view.data() + 4) > max_frame_) {
      ++errors_;
      last_error_ = {"CoLa B length " + std::to_string(readBE32(view.data() + 4)) + " exceeds the limit", stream_offset_ + 4};
      ++start_;
      ++stream_offset_;
      ++skipped_;
      continue;
    }
    FrameResult r = decodeFrame(view);
    if (r.status == FrameStatus::NeedMore) {
      if (view.size() > max_frame_ + kColaBHeader + 1) {  // a CoLa A frame that never ends
        ++errors_;
        last_error_ = {"no ETX within " + std::to_string(max_frame_) + " bytes", stream_offset_};
        ++start_;
        ++stream_offset_;
        continue;
      }
      return std::nullopt;
    }
    start_ += r.consumed;
    stream_offset_ += r.consumed;
    if (r.status == FrameStatus::Ok) return std::move(r.telegram);
    ++errors_;
    skipped_ += r.consumed;
    last_error_ = {r.error.message, stream_offset_ - r.consumed + r.error.offset};
  }
  return std::nullopt;
}

// --- BinaryReader -----------------------------------------------------------------------------------

bool BinaryReader::need(std::size_t n, const char* what) {
  if (remaining() >= n) return true;
  error_ = std::string("truncated: ") + what + " needs " + std::to_string(n) + " bytes, " +
           std::to_string(remaining()) + " left";
  return false;
}

bool BinaryReader::u8(std::uint8_t& v) {
  if (!need(1, "UInt8")) return false;
  v = bytes_[pos_++];
  return true;
}

bool BinaryReader::u16(std::uint16_t& v) {
  if (!need(2, "UInt16")) return false;
  v = static_cast<std::uint16_t>((bytes_[pos_] << 8) | bytes_[pos_ + 1]);
  pos_ += 2;
  return true;
}

bool BinaryReader::u32(std::uint32_t& v) {
  if (!need(4, "UInt32")) return false;
  v = readBE32(bytes_.data() + pos_);
  pos_ += 4;
  return true;
}

bool BinaryReader::i16(std::int16_t& v) {
  std::uint16_t u = 0;
  if (!u16(u)) return false;
  v = static_cast<std::int16_t>(u);
  return true;
}

bool BinaryReader::i32(std::int32_t& v) {
  std::uint32_t u = 0;
  if (!u32(u)) return false;
  v = static_cast<std::int32_t>(u);
  return true;
}

bool BinaryReader::f32(float& v) {
  std::uint32_t u = 0;
  if (!u32(u)) return false;
  v = std::bit_cast<float>(u);
  return true;
}

bool BinaryReader::string16(std::string& v) {
  std::uint16_t n = 0;
  return u16(n) && fixed(n, v);
}

bool BinaryReader::string8(std::string& v) {
  std::uint8_t n = 0;
  return u8(n) && fixed(n, v);
}

bool BinaryReader::fixed(std::size_t n, std::string& v) {
  if (!need(n, "string")) return false;
  v.assign(bytes_.begin() + static_cast<std::ptrdiff_t>(pos_), bytes_.begin() + static_cast<std::ptrdiff_t>(pos_ + n));
  pos_ += n;
  return true;
}

// --- AsciiReader ------------------------------------------------------------------------------------

bool AsciiReader::token(std::string_view& out, const char* what) {
  if (pos_ < text_.size() && text_[pos_] == ' ' && pos_ > 0) ++pos_;  // the separator
  const std::size_t begin = pos_;
  while (pos_ < text_.size() && text_[pos_] != ' ') ++pos_;
  if (begin == pos_) {
    error_ = std::string("missing ") + what + (pos_ >= text_.size() ? ": end of telegram" : ": empty token");
    return false;
  }
  out = std::string_view(reinterpret_cast<const char*>(text_.data()) + begin, pos_ - begin);
  return true;
}

bool AsciiReader::number(std::uint64_t max, bool allow_negative, std::int64_t& out, const char* what) {
  const std::size_t before = pos_;
  std::string_view t;
  if (!token(t, what)) return false;
  auto fail = [&](const std::string& why) {
    error_ = std::string(what) + " '" + std::string(t) + "': " + why;
    pos_ = before;
    return false;
  };
  if (t[0] == '+' || t[0] == '-') {
    // Signed decimal, as requests carry.
    if (t.size() == 1) return fail("sign without digits");
    std::int64_t v = 0;
    for (char c : t.substr(1)) {
      if (c < '0' || c > '9') return fail("not a decimal number");
      v = v * 10 + (c - '0');
      if (v > static_cast<std::int64_t>(max) + 1) return fail("out of range");
    }
    if (t[0] == '-') {
      if (!allow_negative && v != 0) return fail("negative value for an unsigned field");
      v = -v;
    } else if (v > static_cast<std::int64_t>(max)) {
      return fail("out of range");
    }
    out = v;
    return true;
  }
  if (t.size() > 16) return fail("too many hex digits");
  std::uint64_t v = 0;
  for (char c : t) {
    const int d = hexDigit(static_cast<std::uint8_t>(c));
    if (d < 0) return fail("not a hex number");
    v = (v << 4) | static_cast<std::uint64_t>(d);
  }
  if (v > max) return fail("out of range");
  out = static_cast<std::int64_t>(v);
  return true;
}

bool AsciiReader::u8(std::uint8_t& v) {
  std::int64_t n = 0;
  if (!number(0xFF, false, n, "UInt8")) return false;
  v = static_cast<std::uint8_t>(n);
  return true;
}

bool AsciiReader::u16(std::uint16_t& v) {
  std::int64_t n = 0;
  if (!number(0xFFFF, false, n, "UInt16")) return false;
  v = static_cast<std::uint16_t>(n);
  return true;
}

bool AsciiReader::u32(std::uint32_t& v) {
  std::int64_t n = 0;
  if (!number(0xFFFFFFFF, false, n, "UInt32")) return false;
  v = static_cast<std::uint32_t>(n);
  return true;
}

bool AsciiReader::i16(std::int16_t& v) {
  std::int64_t n = 0;
  if (!number(0xFFFF, true, n, "Int16")) return false;
  v = static_cast<std::int16_t>(static_cast<std::uint16_t>(n));  // hex is two's complement
  return true;
}

bool AsciiReader::i32(std::int32_t& v) {
  std::int64_t n = 0;
  if (!number(0xFFFFFFFF, true, n, "Int32")) return false;
  v = static_cast<std::int32_t>(static_cast<std::uint32_t>(n));
  return true;
}

bool AsciiReader::f32(float& v) {
  std::uint32_t u = 0;
  if (!u32(u)) return false;
  v = std::bit_cast<float>(u);
  return true;
}

bool AsciiReader::fixed(std::size_t n, std::string& v) {
  std::string_view t;
  if (!token(t, "name")) return false;
  if (n != 0 && t.size() != n) {
    error_ = "expected a " + std::to_string(n) + "-character name, got '" + std::string(t) + "'";
    return false;
  }
  v = std::string(t);
  return true;
}

bool AsciiReader::lengthString(std::string& v) {
  std::uint16_t n = 0;
  if (!u16(n)) return false;
  // Exactly n characters after one space; they may contain spaces.
  if (n == 0) {
    v.clear();
    return true;
  }
  if (pos_ >= text_.size() || text_[pos_] != ' ' || text_.size() - pos_ - 1 < n) {
    error_ = "string of length " + std::to_string(n) + " runs past the end of the telegram";
    return false;
  }
  ++pos_;
  v.assign(reinterpret_cast<const char*>(text_.data()) + pos_, n);
  pos_ += n;
  return true;
}

// --- writers ----------------------------------------------------------------------------------------

void BinaryWriter::u16(std::uint16_t v) {
  out_.push_back(static_cast<std::uint8_t>(v >> 8));
  out_.push_back(static_cast<std::uint8_t>(v));
}

void BinaryWriter::u32(std::uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8) out_.push_back(static_cast<std::uint8_t>(v >> shift));
}

void BinaryWriter::f32(float v) { u32(std::bit_cast<std::uint32_t>(v)); }

void BinaryWriter::string16(std::string_view s) {
  u16(static_cast<std::uint16_t>(s.size()));
  fixed(s);
}

void BinaryWriter::string8(std::string_view s) {
  u8(static_cast<std::uint8_t>(s.size()));
  fixed(s);
}

void AsciiWriter::token(std::string_view s) {
  if (!out_.empty()) out_.push_back(' ');
  out_.insert(out_.end(), s.begin(), s.end());
}

void AsciiWriter::hex(std::uint64_t v) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "%llX", static_cast<unsigned long long>(v));
  token(buf);
}

void AsciiWriter::f32(float v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%08X", std::bit_cast<std::uint32_t>(v));
  token(buf);
}

void AsciiWriter::signedDecimal(std::int64_t v) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "%+lld", static_cast<long long>(v));
  token(buf);
}

void AsciiWriter::lengthString(std::string_view s) {
  hex(s.size());
  if (!s.empty()) {
    out_.push_back(' ');
    out_.insert(out_.end(), s.begin(), s.end());
  }
}

std::optional<std::uint16_t> sopasErrorCode(const Telegram& t) {
  if (t.type != "sFA") return std::nullopt;
  std::uint16_t code = 0;
  if (t.dialect == Dialect::ColaB) {
    BinaryReader r(t.args);
    if (!r.u16(code)) return std::nullopt;
  } else {
    AsciiReader r(t.args);
    if (!r.u16(code)) return std::nullopt;
  }
  return code;
}

}  // namespace agv::devices::sick
