#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "agv/devices/sick/sopas.hpp"

namespace agv::devices::sick {

// Requests the LMS151 driver sends and the replies it expects, in either dialect
// (PROTOCOLS.md 1.5). Builders make the Telegram; parsers read a reply's arguments.

inline constexpr std::uint32_t kAuthorizedClientPassword = 0xF4724744;  ///< user level 3
inline constexpr std::int32_t kLms1xxStartAngle = -450000;              ///< -45 deg, 1/10000 deg
inline constexpr std::int32_t kLms1xxStopAngle = 2250000;               ///< +225 deg

/// Scan configuration: frequency in 1/100 Hz, angular resolution and angles in 1/10000 deg.
struct ScanConfig {
  std::uint32_t frequency = 2500;  ///< 25 Hz
  std::uint16_t sectors = 1;
  std::uint32_t resolution = 2500;  ///< 0.25 deg
  std::int32_t start_angle = kLms1xxStartAngle;
  std::int32_t stop_angle = kLms1xxStopAngle;
  friend bool operator==(const ScanConfig&, const ScanConfig&) = default;
};

/// What goes into each LMDscandata telegram (sWN LMDscandatacfg).
struct ScanDataConfig {
  std::uint8_t output_channel = 1;  ///< 1, 2 or 3 (both)
  bool remission = false;
  bool remission_16bit = false;
  bool encoder = false;
  bool position = false;
  bool device_name = false;
  bool comment = false;
  bool time = true;
  std::uint16_t output_interval = 1;  ///< every n-th scan
  friend bool operator==(const ScanDataConfig&, const ScanDataConfig&) = default;
};

/// Device status of sRA STlms: 7 = ready for measurement.
enum class LmsStatus : std::uint16_t {
  Undefined = 0, Initialisation = 1, Configuration = 2, Idle = 3, Rotating = 4,
  InPreparation = 5, Ready = 6, Measurement = 7,
};

Telegram setAccessMode(Dialect d, std::uint8_t level = 3, std::uint32_t password = kAuthorizedClientPassword);
Telegram setScanConfig(Dialect d, const ScanConfig& c);
Telegram readScanConfig(Dialect d);
Telegram setScanDataConfig(Dialect d, const ScanDataConfig& c);
Telegram startMeasurement(Dialect d);
Telegram stopMeasurement(Dialect d);
Telegram readStatus(Dialect d);
Telegram run(Dialect d);
Telegram enableScanStream(Dialect d, bool on);
Telegram readScan(Dialect d);
Telegram readVariable(Dialect d, const std::string& name);  ///< sRN NAME
Telegram saveToEeprom(Dialect d);                           ///< sMN mEEwriteall
Telegram standby(Dialect d);                                ///< sMN LMCstandby

/// A reply to mLMPsetscancfg: an error code (0 ok, 1 invalid frequency, 2 invalid resolution,
/// 3 invalid combination, 4 invalid scan area, 5 other) and the values actually applied.
struct ScanConfigReply {
  std::uint8_t error = 0;
  ScanConfig applied;
};

std::optional<ScanConfigReply> parseSetScanConfigReply(const Telegram& t, std::string& error);
std::optional<ScanConfig> parseScanConfig(const Telegram& t, std::string& error);  ///< sRA LMPscancfg
std::optional<ScanConfig> parseSetScanConfigRequest(const Telegram& t, std::string& error);
std::optional<ScanDataConfig> parseScanDataConfigRequest(const Telegram& t, std::string& error);
std::optional<LmsStatus> parseStatus(const Telegram& t, std::string& error);  ///< sRA STlms

/// Every field of sRA STlms: status, temperature flag, time and date strings, three LED words.
struct StatusReport {
  LmsStatus status = LmsStatus::Undefined;
  bool temperature_out_of_range = false;
  std::string time;  ///< "HH:MM:SS"
  std::string date;  ///< "DD.MM.YYYY"
};
std::optional<StatusReport> parseStatusReport(const Telegram& t, std::string& error);

/// sRA LMPoutputRange: sectors, then resolution, start and stop angle of the first (1/10000 deg).
struct OutputRange {
  std::uint16_t sectors = 1;
  std::uint32_t resolution = 0;
  std::int32_t start_angle = 0;
  std::int32_t stop_angle = 0;
};
std::optional<OutputRange> parseOutputRange(const Telegram& t, std::string& error);
/// sRA SCdevicestate: 0 busy, 1 ready, 2 error, 3 standby.
std::optional<std::uint8_t> parseDeviceState(const Telegram& t, std::string& error);
/// A variable holding one length-prefixed string: FirmwareVersion, LocationName, DeviceIdent.
std::optional<std::string> parseStringVariable(const Telegram& t, const char* name, std::string& error);
/// A variable holding one UInt32: ODoprh (operating hours x 0.1 h), ODpwrc (power-on count).
std::optional<std::uint32_t> parseU32Variable(const Telegram& t, const char* name, std::string& error);
/// The first argument of a method reply as a number (sAN SetAccessMode 1, sAN LMCstartmeas 0, ...).
std::optional<std::uint32_t> parseResultCode(const Telegram& t, std::string& error);
std::string describeScanConfigError(std::uint8_t code);

/// Replies, for the emulator.
Telegram reply(Dialect d, const std::string& type, const std::string& name);  ///< no arguments
Telegram replyCode(Dialect d, const std::string& type, const std::string& name, std::uint8_t code);
Telegram setScanConfigReply(Dialect d, const ScanConfigReply& r);
Telegram scanConfigReply(Dialect d, const ScanConfig& c);
Telegram statusReply(Dialect d, LmsStatus status);
Telegram errorReply(Dialect d, std::uint16_t sopas_error);

}  // namespace agv::devices::sick
