#include "agv/devices/sick/lms151_protocol.hpp"

#include <cstdio>
#include <type_traits>

namespace agv::devices::sick {

namespace {

Telegram make(Dialect d, std::string type, std::string name, std::vector<std::uint8_t> args = {},
              bool trailing_space = false) {
  Telegram t;
  t.dialect = d;
  t.type = std::move(type);
  t.name = std::move(name);
  t.args = std::move(args);
  t.trailing_space = trailing_space && d == Dialect::ColaB && t.args.empty();
  return t;
}

/// Writes with the right writer for the dialect.
template <typename Fn>
std::vector<std::uint8_t> args(Dialect d, Fn fn) {
  if (d == Dialect::ColaB) {
    BinaryWriter w;
    fn(w, std::false_type{});
    return std::move(w.bytes());
  }
  AsciiWriter w;
  fn(w, std::true_type{});
  return std::move(w.bytes());
}

/// Reads with the right reader for the dialect; false (and `error`) on a malformed reply.
template <typename Fn>
bool read(const Telegram& t, std::string& error, Fn fn) {
  bool ok = false;
  std::string why;
  std::size_t left = 0;
  if (t.dialect == Dialect::ColaB) {
    BinaryReader r(t.args);
    ok = fn(r);
    why = r.error();
    left = r.remaining();
  } else {
    AsciiReader r(t.args);
    ok = fn(r);
    why = r.error();
    left = r.remaining();
  }
  if (!ok) {
    error = t.type + " " + t.name + ": " + (why.empty() ? std::string("malformed arguments") : why);
    return false;
  }
  if (left != 0) {
    error = t.type + " " + t.name + ": " + std::to_string(left) + " unexpected bytes after the arguments";
    return false;
  }
  return true;
}

bool expect(const Telegram& t, const char* type, const char* name, std::string& error) {
  if (t.type == "sFA") {
    const auto code = sopasErrorCode(t);
    error = std::string(name) + ": device error " + (code ? std::to_string(*code) + " " + std::string(sopasErrorName(*code)) : "?");
    return false;
  }
  if (t.type != type || t.name != name) {
    error = std::string("expected '") + type + " " + name + "', got '" + t.type + " " + t.name + "'";
    return false;
  }
  return true;
}

template <typename Reader>
bool readConfig(Reader& r, ScanConfig& c) {
  return r.u32(c.frequency) && r.u16(c.sectors) && r.u32(c.resolution) && r.i32(c.start_angle) && r.i32(c.stop_angle);
}

template <typename Writer>
void writeConfig(Writer& w, const ScanConfig& c) {
  w.u32(c.frequency);
  w.u16(c.sectors);
  w.u32(c.resolution);
  w.i32(c.start_angle);
  w.i32(c.stop_angle);
}

}  // namespace

Telegram setAccessMode(Dialect d, std::uint8_t level, std::uint32_t password) {
  return make(d, "sMN", "SetAccessMode", args(d, [&](auto& w, auto ascii) {
    if constexpr (decltype(ascii)::value) {
      char buf[16];
      std::snprintf(buf, sizeof buf, "%02X", level);
      w.token(buf);
      std::snprintf(buf, sizeof buf, "%08X", static_cast<unsigned>(password));
      w.token(buf);
    } else {
      w.u8(level);
      w.u32(password);
    }
  }));
}

Telegram setScanConfig(Dialect d, const ScanConfig& c) {
  return make(d, "sMN", "mLMPsetscancfg", args(d, [&](auto& w, auto ascii) {
    if constexpr (decltype(ascii)::value) {  // requests carry signed decimals, as in the manual
      w.signedDecimal(c.frequency);
      w.signedDecimal(c.sectors);
      w.signedDecimal(c.resolution);
      w.signedDecimal(c.start_angle);
      w.signedDecimal(c.stop_angle);
    } else {
      writeConfig(w, c);
    }
  }));
}

Telegram readScanConfig(Dialect d) { return make(d, "sRN", "LMPscancfg"); }

Telegram setScanDataConfig(Dialect d, const ScanDataConfig& c) {
  return make(d, "sWN", "LMDscandatacfg", args(d, [&](auto& w, auto ascii) {
    w.u8(c.output_channel);
    w.u8(0);
    w.u8(c.remission ? 1 : 0);
    w.u8(c.remission_16bit ? 1 : 0);
    w.u8(0);  // unit: digits
    w.u8(c.encoder ? 1 : 0);
    w.u8(0);
    w.u8(c.position ? 1 : 0);
    w.u8(c.device_name ? 1 : 0);
    w.u8(c.comment ? 1 : 0);
    w.u8(c.time ? 1 : 0);
    if constexpr (decltype(ascii)::value) {
      w.signedDecimal(c.output_interval);
    } else {
      w.u16(c.output_interval);
    }
  }));
}

Telegram startMeasurement(Dialect d) { return make(d, "sMN", "LMCstartmeas"); }
Telegram stopMeasurement(Dialect d) { return make(d, "sMN", "LMCstopmeas"); }
Telegram readStatus(Dialect d) { return make(d, "sRN", "STlms"); }
Telegram run(Dialect d) { return make(d, "sMN", "Run"); }
Telegram readScan(Dialect d) { return make(d, "sRN", "LMDscandata"); }
Telegram readVariable(Dialect d, const std::string& name) { return make(d, "sRN", name); }
Telegram saveToEeprom(Dialect d) { return make(d, "sMN", "mEEwriteall"); }
Telegram standby(Dialect d) { return make(d, "sMN", "LMCstandby"); }
Telegram enableScanStream(Dialect d, bool on) {
  return make(d, "sEN", "LMDscandata", args(d, [&](auto& w, auto) { w.u8(on ? 1 : 0); }));
}

std::optional<ScanConfigReply> parseSetScanConfigReply(const Telegram& t, std::string& error) {
  if (!expect(t, "sAN", "mLMPsetscancfg", error)) return std::nullopt;
  ScanConfigReply r;
  if (!read(t, error, [&](auto& rd) { return rd.u8(r.error) && readConfig(rd, r.applied); })) return std::nullopt;
  return r;
}

std::optional<ScanConfig> parseScanConfig(const Telegram& t, std::string& error) {
  if (!expect(t, "sRA", "LMPscancfg", error)) return std::nullopt;
  ScanConfig c;
  if (!read(t, error, [&](auto& rd) { return readConfig(rd, c); })) return std::nullopt;
  return c;
}

std::optional<ScanConfig> parseSetScanConfigRequest(const Telegram& t, std::string& error) {
  if (!expect(t, "sMN", "mLMPsetscancfg", error)) return std::nullopt;
  ScanConfig c;
  if (!read(t, error, [&](auto& rd) { return readConfig(rd, c); })) return std::nullopt;
  return c;
}

std::optional<ScanDataConfig> parseScanDataConfigRequest(const Telegram& t, std::string& error) {
  if (!expect(t, "sWN", "LMDscandatacfg", error)) return std::nullopt;
  ScanDataConfig c;
  std::uint8_t b[11] = {};
  if (!read(t, error, [&](auto& rd) {
        for (std::uint8_t& x : b) {
          if (!rd.u8(x)) return false;
        }
        return rd.u16(c.output_interval);
      })) {
    return std::nullopt;
  }
  c.output_channel = b[0];
  c.remission = b[2] != 0;
  c.remission_16bit = b[3] != 0;
  c.encoder = b[5] != 0;
  c.position = b[7] != 0;
  c.device_name = b[8] != 0;
  c.comment = b[9] != 0;
  c.time = b[10] != 0;
  return c;
}

std::optional<LmsStatus> parseStatus(const Telegram& t, std::string& error) {
  if (!expect(t, "sRA", "STlms", error)) return std::nullopt;
  std::uint16_t status = 0;
  // Status first; the rest (temperature flag, time, date, LEDs) is informational.
  bool ok = false;
  if (t.dialect == Dialect::ColaB) {
    BinaryReader r(t.args);
    ok = r.u16(status);
  } else {
    AsciiReader r(t.args);
    ok = r.u16(status);
  }
  if (!ok) {
    error = "sRA STlms: missing status";
    return std::nullopt;
  }
  return static_cast<LmsStatus>(status);
}

std::optional<StatusReport> parseStatusReport(const Telegram& t, std::string& error) {
  if (!expect(t, "sRA", "STlms", error)) return std::nullopt;
  StatusReport r;
  std::uint16_t status = 0;
  std::uint8_t temperature = 0;
  std::uint32_t leds[3] = {};
  if (!read(t, error, [&](auto& rd) {
        return rd.u16(status) && rd.u8(temperature) && rd.string16(r.time) && rd.string16(r.date) &&
               rd.u32(leds[0]) && rd.u32(leds[1]) && rd.u32(leds[2]);
      })) {
    return std::nullopt;
  }
  r.status = static_cast<LmsStatus>(status);
  r.temperature_out_of_range = temperature != 0;
  return r;
}

std::optional<OutputRange> parseOutputRange(const Telegram& t, std::string& error) {
  if (!expect(t, "sRA", "LMPoutputRange", error)) return std::nullopt;
  OutputRange r;
  if (!read(t, error, [&](auto& rd) {
        if (!(rd.u16(r.sectors) && r.sectors >= 1)) return false;
        for (std::uint16_t i = 0; i < r.sectors; ++i) {
          std::uint32_t res = 0;
          std::int32_t start = 0, stop = 0;
          if (!(rd.u32(res) && rd.i32(start) && rd.i32(stop))) return false;
          if (i == 0) {
            r.resolution = res;
            r.start_angle = start;
            r.stop_angle = stop;
          }
        }
        return true;
      })) {
    return std::nullopt;
  }
  return r;
}

std::optional<std::uint8_t> parseDeviceState(const Telegram& t, std::string& error) {
  if (!expect(t, "sRA", "SCdevicestate", error)) return std::nullopt;
  std::uint8_t v = 0;
  if (!read(t, error, [&](auto& rd) { return rd.u8(v); })) return std::nullopt;
  return v;
}

std::optional<std::string> parseStringVariable(const Telegram& t, const char* name, std::string& error) {
  if (!expect(t, "sRA", name, error)) return std::nullopt;
  std::string v;
  if (!read(t, error, [&](auto& rd) { return rd.string16(v); })) return std::nullopt;
  return v;
}

std::optional<std::uint32_t> parseU32Variable(const Telegram& t, const char* name, std::string& error) {
  if (!expect(t, "sRA", name, error)) return std::nullopt;
  std::uint32_t v = 0;
  if (!read(t, error, [&](auto& rd) { return rd.u32(v); })) return std::nullopt;
  return v;
}

std::optional<std::uint32_t> parseResultCode(const Telegram& t, std::string& error) {
  if (t.type == "sFA") {
    expect(t, "sAN", t.name.c_str(), error);
    return std::nullopt;
  }
  std::uint32_t code = 0;
  bool ok = false;
  if (t.dialect == Dialect::ColaB) {
    BinaryReader r(t.args);
    std::uint8_t b = 0;
    ok = r.u8(b);
    code = b;
  } else {
    AsciiReader r(t.args);
    ok = r.u32(code);
  }
  if (!ok) {
    error = t.type + " " + t.name + ": missing result code";
    return std::nullopt;
  }
  return code;
}

std::string describeScanConfigError(std::uint8_t code) {
  switch (code) {
    case 0: return "no error";
    case 1: return "invalid frequency";
    case 2: return "invalid angular resolution";
    case 3: return "invalid combination of frequency and resolution";
    case 4: return "invalid scan area";
    default: return "other error (" + std::to_string(code) + ")";
  }
}

Telegram reply(Dialect d, const std::string& type, const std::string& name) { return make(d, type, name, {}, true); }

Telegram replyCode(Dialect d, const std::string& type, const std::string& name, std::uint8_t code) {
  return make(d, type, name, args(d, [&](auto& w, auto) { w.u8(code); }));
}

Telegram setScanConfigReply(Dialect d, const ScanConfigReply& r) {
  return make(d, "sAN", "mLMPsetscancfg", args(d, [&](auto& w, auto) {
    w.u8(r.error);
    writeConfig(w, r.applied);
  }));
}

Telegram scanConfigReply(Dialect d, const ScanConfig& c) {
  return make(d, "sRA", "LMPscancfg", args(d, [&](auto& w, auto) { writeConfig(w, c); }));
}

Telegram statusReply(Dialect d, LmsStatus status) {
  return make(d, "sRA", "STlms", args(d, [&](auto& w, auto) {
    w.u16(static_cast<std::uint16_t>(status));
    w.u8(0);  // temperature within range
    w.string16("00:00:00");
    w.string16("01.01.1970");
    w.u32(0);
    w.u32(0);
    w.u32(0);
  }));
}

Telegram errorReply(Dialect d, std::uint16_t sopas_error) {
  Telegram t;
  t.dialect = d;
  t.type = "sFA";
  t.args = args(d, [&](auto& w, auto) { w.u16(sopas_error); });
  return t;
}

}  // namespace agv::devices::sick
