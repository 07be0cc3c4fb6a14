#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace agv::devices::motor {

/// The dual-channel BLDC register map (ZLAC8015D style, PROTOCOLS.md section 3): holding
/// registers, L = motor 1, R = motor 2. The watchdog and status bits marked (agvd) are this
/// project's definitions; the vendor documents a communication timeout but its register was not
/// verified from a primary source.
namespace reg {
inline constexpr std::uint16_t kWatchdogMs = 0x2000;  ///< (agvd) command watchdog, ms; 0 = off
inline constexpr std::uint16_t kClearPosition = 0x2005;
inline constexpr std::uint16_t kMaxRpm = 0x2008;
inline constexpr std::uint16_t kOperatingMode = 0x200D;  ///< 3 = velocity
inline constexpr std::uint16_t kControl = 0x200E;
inline constexpr std::uint16_t kAccelLeft = 0x2080;  ///< ms
inline constexpr std::uint16_t kAccelRight = 0x2081;
inline constexpr std::uint16_t kDecelLeft = 0x2082;
inline constexpr std::uint16_t kDecelRight = 0x2083;
inline constexpr std::uint16_t kTargetRpmLeft = 0x2088;  ///< int16 r/min
inline constexpr std::uint16_t kTargetRpmRight = 0x2089;
inline constexpr std::uint16_t kStatus = 0x20A2;  ///< (agvd) bit 0 enabled, 1 watchdog tripped, 2 emergency stop
inline constexpr std::uint16_t kMotorTemperature = 0x20A4;
inline constexpr std::uint16_t kFaultLeft = 0x20A5;
inline constexpr std::uint16_t kFaultRight = 0x20A6;
inline constexpr std::uint16_t kPositionLeftHigh = 0x20A7;  ///< int32 encoder counts, hi then lo
inline constexpr std::uint16_t kPositionRightHigh = 0x20A9;
inline constexpr std::uint16_t kSpeedLeft = 0x20AB;  ///< int16, 0.1 r/min
inline constexpr std::uint16_t kSpeedRight = 0x20AC;
inline constexpr std::uint16_t kFirst = 0x2000;  ///< first register of the map
inline constexpr std::uint16_t kLast = 0x20AE;   ///< last register of the map
}  // namespace reg

enum class Control : std::uint16_t { EmergencyStop = 0x05, ClearAlarm = 0x06, Stop = 0x07, Enable = 0x08 };
inline constexpr std::uint16_t kVelocityMode = 3;

inline constexpr std::uint16_t kStatusEnabled = 1u << 0;
inline constexpr std::uint16_t kStatusWatchdog = 1u << 1;
inline constexpr std::uint16_t kStatusEmergencyStop = 1u << 2;

/// Fault bits of 0x20A5/0x20A6, by name ("over-voltage", "over-current", ...).
std::vector<std::string> faultNames(std::uint16_t fault_bits);

/// Wheel geometry for m/s <-> r/min: motor turns per wheel turn and encoder counts per motor turn.
struct WheelGeometry {
  double wheel_radius_m = 0.1;
  double gear_ratio = 1.0;
  double counts_per_rev = 4096.0;  ///< [UNVERIFIED for the ZLAC8015D]
  bool right_inverted = true;       ///< the right motor is mounted mirrored (differential cart)
};

/// Motor r/min for a wheel surface speed, rounded and clamped to +-max_rpm.
std::int16_t rpmForSpeed(double speed_m_s, const WheelGeometry& g, double max_rpm);
double speedForRpm(double rpm, const WheelGeometry& g);
double distanceForCounts(double counts, const WheelGeometry& g);

/// The 8 registers 0x20A5..0x20AC read in one go: faults, positions, speeds.
struct Feedback {
  std::uint16_t fault_left = 0, fault_right = 0;
  std::int32_t counts_left = 0, counts_right = 0;
  std::int16_t speed_left_decirpm = 0, speed_right_decirpm = 0;
};
Feedback decodeFeedback(const std::uint16_t regs[8]);
void encodeFeedback(const Feedback& f, std::uint16_t regs[8]);

}  // namespace agv::devices::motor
