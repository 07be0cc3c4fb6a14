#include "agv/devices/sick/lms_scan.hpp"

#include <cstdio>

namespace agv::devices::sick {

std::string ScanTime::iso8601() const {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%04u-%02u-%02uT%02u:%02u:%02u.%06uZ", unsigned{year}, unsigned{month},
                unsigned{day}, unsigned{hour}, unsigned{minute}, unsigned{second},
                static_cast<unsigned>(microseconds));
  return buf;
}

const ScanChannel* ScanData::channel(std::string_view name) const {
  for (const auto* list : {&channels16, &channels8}) {
    for (const ScanChannel& c : *list) {
      if (c.name == name) return &c;
    }
  }
  return nullptr;
}

namespace {

constexpr std::uint16_t kMaxChannels = 16;
constexpr std::uint16_t kMaxEncoders = 8;

/// Reads every field; `Reader` is BinaryReader or AsciiReader.
template <typename Reader>
bool readScan(Reader& r, ScanData& s, std::string& where) {
  auto field = [&](const char* name, bool ok) {
    if (!ok) where = name;
    return ok;
  };
  std::uint16_t n = 0;
  if (!(field("version number", r.u16(s.version)) && field("device number", r.u16(s.device_number)) &&
        field("serial number", r.u32(s.serial_number)) && field("device status", r.u8(s.device_status[0])) &&
        field("device status", r.u8(s.device_status[1])) &&
        field("telegram counter", r.u16(s.telegram_counter)) && field("scan counter", r.u16(s.scan_counter)) &&
        field("time since start-up", r.u32(s.time_since_startup_us)) &&
        field("time of transmission", r.u32(s.time_of_transmission_us)) &&
        field("digital inputs", r.u8(s.inputs[0])) && field("digital inputs", r.u8(s.inputs[1])) &&
        field("digital outputs", r.u8(s.outputs[0])) && field("digital outputs", r.u8(s.outputs[1])) &&
        field("reserved", r.u16(s.reserved)) && field("scan frequency", r.u32(s.scan_frequency)) &&
        field("measurement frequency", r.u32(s.measurement_frequency)) &&
        field("number of encoders", r.u16(n)))) {
    return false;
  }
  if (n > kMaxEncoders) return field("number of encoders (at most 8)", false);
  s.encoders.resize(n);
  for (ScanEncoder& e : s.encoders) {
    if (!(field("encoder position", r.u32(e.position)) && field("encoder speed", r.u16(e.speed)))) return false;
  }
  for (int wide = 1; wide >= 0; --wide) {
    auto& channels = wide ? s.channels16 : s.channels8;
    if (!field(wide ? "number of 16-bit channels" : "number of 8-bit channels", r.u16(n))) return false;
    if (n > kMaxChannels) return field("number of channels (at most 16)", false);
    channels.resize(n);
    for (ScanChannel& c : channels) {
      std::uint16_t count = 0;
      if (!(field("channel name", r.fixed(5, c.name)) && field("scale factor", r.f32(c.scale)) &&
            field("scale offset", r.f32(c.offset)) && field("start angle", r.i32(c.start_angle)) &&
            field("angular step", r.u16(c.step)) && field("number of data", r.u16(count)))) {
        return false;
      }
      // Each value takes at least one byte (binary) or two characters (ASCII): refuse counts
      // that cannot fit before allocating.
      if (count > r.remaining()) return field("number of data (more than the telegram holds)", false);
      c.values.resize(count);
      for (std::uint16_t& v : c.values) {
        if (wide) {
          if (!field("data value", r.u16(v))) return false;
        } else {
          std::uint8_t b = 0;
          if (!field("data value", r.u8(b))) return false;
          v = b;
        }
      }
    }
  }
  std::uint16_t flag = 0;
  if (!field("position flag", r.u16(flag))) return false;
  if (flag != 0) {
    ScanPosition p;
    if (!(r.f32(p.x) && r.f32(p.y) && r.f32(p.z) && r.f32(p.rot_x) && r.f32(p.rot_y) && r.f32(p.rot_z) &&
          r.u8(p.rotation_type) && r.u8(p.transmit_name))) {
      return field("position block", false);
    }
    s.position = p;
  }
  if (!field("name flag", r.u16(flag))) return false;
  if (flag != 0) {
    std::string name;
    if (!field("device name", r.string8(name))) return false;
    s.device_name = name;
  }
  if (!field("comment flag", r.u16(flag))) return false;
  if (flag != 0) {
    std::string comment;
    if (!field("comment", r.string8(comment))) return false;
    s.comment = comment;
  }
  if (!field("time flag", r.u16(flag))) return false;
  if (flag != 0) {
    ScanTime t;
    if (!(r.u16(t.year) && r.u8(t.month) && r.u8(t.day) && r.u8(t.hour) && r.u8(t.minute) && r.u8(t.second) &&
          r.u32(t.microseconds))) {
      return field("time block", false);
    }
    s.time = t;
  }
  if (!field("event flag", r.u16(flag))) return false;
  if (flag != 0) {
    ScanEvent e;
    if (!(r.fixed(4, e.type) && r.u32(e.encoder_position) && r.u32(e.time_us) && r.i32(e.angle))) {
      return field("event block", false);
    }
    s.event = e;
  }
  return true;
}

template <typename Writer>
void writeScan(Writer& w, const ScanData& s) {
  w.u16(s.version);
  w.u16(s.device_number);
  w.u32(s.serial_number);
  w.u8(s.device_status[0]);
  w.u8(s.device_status[1]);
  w.u16(s.telegram_counter);
  w.u16(s.scan_counter);
  w.u32(s.time_since_startup_us);
  w.u32(s.time_of_transmission_us);
  w.u8(s.inputs[0]);
  w.u8(s.inputs[1]);
  w.u8(s.outputs[0]);
  w.u8(s.outputs[1]);
  w.u16(s.reserved);
  w.u32(s.scan_frequency);
  w.u32(s.measurement_frequency);
  w.u16(static_cast<std::uint16_t>(s.encoders.size()));
  for (const ScanEncoder& e : s.encoders) {
    w.u32(e.position);
    w.u16(e.speed);
  }
  for (int wide = 1; wide >= 0; --wide) {
    const auto& channels = wide ? s.channels16 : s.channels8;
    w.u16(static_cast<std::uint16_t>(channels.size()));
    for (const ScanChannel& c : channels) {
      w.fixed(c.name);
      w.f32(c.scale);
      w.f32(c.offset);
      w.i32(c.start_angle);
      w.u16(c.step);
      w.u16(static_cast<std::uint16_t>(c.values.size()));
      for (std::uint16_t v : c.values) {
        if (wide) {
          w.u16(v);
        } else {
          w.u8(static_cast<std::uint8_t>(v));
        }
      }
    }
  }
  w.u16(s.position ? 1 : 0);
  if (s.position) {
    const ScanPosition& p = *s.position;
    for (float f : {p.x, p.y, p.z, p.rot_x, p.rot_y, p.rot_z}) w.f32(f);
    w.u8(p.rotation_type);
    w.u8(p.transmit_name);
  }
  w.u16(s.device_name ? 1 : 0);
  if (s.device_name) w.string8(*s.device_name);
  w.u16(s.comment ? 1 : 0);
  if (s.comment) w.string8(*s.comment);
  w.u16(s.time ? 1 : 0);
  if (s.time) {
    const ScanTime& t = *s.time;
    w.u16(t.year);
    w.u8(t.month);
    w.u8(t.day);
    w.u8(t.hour);
    w.u8(t.minute);
    w.u8(t.second);
    w.u32(t.microseconds);
  }
  w.u16(s.event ? 1 : 0);
  if (s.event) {
    w.fixed(s.event->type);
    w.u32(s.event->encoder_position);
    w.u32(s.event->time_us);
    w.i32(s.event->angle);
  }
}

template <typename Reader>
std::optional<ScanData> decodeWith(Reader r, DecodeError& error) {
  ScanData s;
  std::string where;
  if (!readScan(r, s, where)) {
    error = {"LMDscandata " + where + ": " + (r.error().empty() ? "invalid" : r.error()), r.offset()};
    return std::nullopt;
  }
  if (r.remaining() != 0) {
    error = {"LMDscandata: " + std::to_string(r.remaining()) + " bytes left over after the event flag", r.offset()};
    return std::nullopt;
  }
  return s;
}

}  // namespace

std::optional<ScanData> decodeScanData(const Telegram& t, DecodeError& error) {
  if (t.name != "LMDscandata" || (t.type != "sRA" && t.type != "sSN")) {
    error = {"not an LMDscandata reply or event: '" + t.type + " " + t.name + "'", 0};
    return std::nullopt;
  }
  if (t.dialect == Dialect::ColaB) return decodeWith(BinaryReader(t.args), error);
  return decodeWith(AsciiReader(t.args), error);
}

std::vector<std::uint8_t> encodeScanDataArgs(const ScanData& scan, Dialect dialect) {
  if (dialect == Dialect::ColaB) {
    BinaryWriter w;
    writeScan(w, scan);
    return std::move(w.bytes());
  }
  AsciiWriter w;
  writeScan(w, scan);
  return std::move(w.bytes());
}

Telegram makeScanTelegram(const ScanData& scan, Dialect dialect, std::string type) {
  Telegram t;
  t.dialect = dialect;
  t.type = std::move(type);
  t.name = "LMDscandata";
  t.args = encodeScanDataArgs(scan, dialect);
  return t;
}

}  // namespace agv::devices::sick
