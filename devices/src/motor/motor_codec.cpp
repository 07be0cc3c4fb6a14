#include "agv/devices/motor/motor_codec.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

namespace agv::devices::motor {

std::vector<std::string> faultNames(std::uint16_t bits) {
  static constexpr std::array<const char*, 11> kNames = {
      "over-voltage", "under-voltage", "over-current", "overload", "current out of tolerance",
      "encoder out of tolerance", "velocity out of tolerance", "reference voltage error", "EEPROM error",
      "Hall sensor error", "motor over-temperature"};
  std::vector<std::string> out;
  for (std::size_t i = 0; i < 16; ++i) {
    if ((bits & (1u << i)) == 0) continue;
    out.push_back(i < kNames.size() ? kNames[i] : "unknown fault bit " + std::to_string(i));
  }
  return out;
}

std::int16_t rpmForSpeed(double speed_m_s, const WheelGeometry& g, double max_rpm) {
  const double rpm = speed_m_s / (2.0 * std::numbers::pi * g.wheel_radius_m) * 60.0 * g.gear_ratio;
  return static_cast<std::int16_t>(std::lround(std::clamp(rpm, -max_rpm, max_rpm)));
}

double speedForRpm(double rpm, const WheelGeometry& g) {
  return rpm / g.gear_ratio / 60.0 * 2.0 * std::numbers::pi * g.wheel_radius_m;
}

double distanceForCounts(double counts, const WheelGeometry& g) {
  return counts / g.counts_per_rev / g.gear_ratio * 2.0 * std::numbers::pi * g.wheel_radius_m;
}

Feedback decodeFeedback(const std::uint16_t r[8]) {
  Feedback f;
  f.fault_left = r[0];
  f.fault_right = r[1];
  f.counts_left = static_cast<std::int32_t>((std::uint32_t{r[2]} << 16) | r[3]);
  f.counts_right = static_cast<std::int32_t>((std::uint32_t{r[4]} << 16) | r[5]);
  f.speed_left_decirpm = static_cast<std::int16_t>(r[6]);
  f.speed_right_decirpm = static_cast<std::int16_t>(r[7]);
  return f;
}

void encodeFeedback(const Feedback& f, std::uint16_t r[8]) {
  r[0] = f.fault_left;
  r[1] = f.fault_right;
  r[2] = static_cast<std::uint16_t>(static_cast<std::uint32_t>(f.counts_left) >> 16);
  r[3] = static_cast<std::uint16_t>(static_cast<std::uint32_t>(f.counts_left));
  r[4] = static_cast<std::uint16_t>(static_cast<std::uint32_t>(f.counts_right) >> 16);
  r[5] = static_cast<std::uint16_t>(static_cast<std::uint32_t>(f.counts_right));
  r[6] = static_cast<std::uint16_t>(f.speed_left_decirpm);
  r[7] = static_cast<std::uint16_t>(f.speed_right_decirpm);
}

}  // namespace agv::devices::motor
