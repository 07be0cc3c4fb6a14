#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "agv/devices/sick/sopas.hpp"

namespace agv::devices::sick {

/// One data channel of LMDscandata (DIST1/2, RSSI1/2, ...). Values stay raw: distance in mm is
/// value * scale + offset; angles in 1/10000 degree, 0 deg to the right, 90 deg straight ahead.
struct ScanChannel {
  std::string name;  ///< 5 characters: DIST1, DIST2, RSSI1, RSSI2, ...
  float scale = 1.0f;
  float offset = 0.0f;
  std::int32_t start_angle = 0;  ///< 1/10000 deg
  std::uint16_t step = 0;        ///< 1/10000 deg
  std::vector<std::uint16_t> values;  ///< 16-bit channels; 8-bit values widened
  double startAngleDeg() const { return start_angle / 10000.0; }
  double stepDeg() const { return step / 10000.0; }
};

struct ScanEncoder {
  std::uint32_t position = 0;  ///< ticks
  std::uint16_t speed = 0;     ///< ticks/mm
};

struct ScanPosition {
  float x = 0, y = 0, z = 0;
  float rot_x = 0, rot_y = 0, rot_z = 0;
  std::uint8_t rotation_type = 0;  ///< 0 none, 1 pitch, 2 roll, 3 free
  std::uint8_t transmit_name = 0;
};

struct ScanTime {
  std::uint16_t year = 1970;
  std::uint8_t month = 1, day = 1, hour = 0, minute = 0, second = 0;
  std::uint32_t microseconds = 0;
  /// "YYYY-MM-DDTHH:MM:SS.ffffffZ"
  std::string iso8601() const;
};

struct ScanEvent {
  std::string type;  ///< 4 characters, e.g. FDIN
  std::uint32_t encoder_position = 0;
  std::uint32_t time_us = 0;
  std::int32_t angle = 0;
};

/// Every field of an sRA/sSN LMDscandata telegram, in order (PROTOCOLS.md 1.6).
struct ScanData {
  std::uint16_t version = 1;
  std::uint16_t device_number = 1;
  std::uint32_t serial_number = 0;
  std::uint8_t device_status[2] = {0, 0};
  std::uint16_t telegram_counter = 0;
  std::uint16_t scan_counter = 0;
  std::uint32_t time_since_startup_us = 0;
  std::uint32_t time_of_transmission_us = 0;
  std::uint8_t inputs[2] = {0, 0};
  std::uint8_t outputs[2] = {0, 0};
  std::uint16_t reserved = 0;             ///< layer angle on multi-layer devices
  std::uint32_t scan_frequency = 0;       ///< 1/100 Hz
  std::uint32_t measurement_frequency = 0;  ///< 100 Hz
  std::vector<ScanEncoder> encoders;
  std::vector<ScanChannel> channels16;
  std::vector<ScanChannel> channels8;
  std::optional<ScanPosition> position;
  std::optional<std::string> device_name;
  std::optional<std::string> comment;
  std::optional<ScanTime> time;
  std::optional<ScanEvent> event;

  double scanFrequencyHz() const { return scan_frequency / 100.0; }
  const ScanChannel* channel(std::string_view name) const;
};

/// Decodes the arguments of an LMDscandata telegram (sRA or sSN) in either dialect. Returns
/// nothing and fills `error` (with the offset in the arguments) if a field is missing, malformed
/// or bytes are left over.
std::optional<ScanData> decodeScanData(const Telegram& telegram, DecodeError& error);

/// Encodes scan data as the arguments of an LMDscandata telegram in `dialect`.
std::vector<std::uint8_t> encodeScanDataArgs(const ScanData& scan, Dialect dialect);
/// The whole telegram (type sSN, or sRA for a polled scan).
Telegram makeScanTelegram(const ScanData& scan, Dialect dialect, std::string type = "sSN");

}  // namespace agv::devices::sick
