#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "agv/devices/link.hpp"
#include "agv/devices/motor/motor_codec.hpp"

namespace agv::devices::motor {

struct MotorConfig {
  /// tcp://host:port (Modbus TCP) or serial:///dev/ttyUSB0?baud=115200&parity=none (Modbus RTU)
  std::string endpoint = "tcp://127.0.0.1:502";
  int slave_id = 1;
  WheelGeometry geometry;
  double max_rpm = 3000.0;
  std::uint16_t accel_ms = 300;
  std::uint16_t decel_ms = 300;
  /// The board stops the wheels if not commanded for this long: 2.5 scan periods, so that a
  /// board that no longer hears the loop (a stalled link) stops within 0.1 m at 1 m/s.
  std::uint16_t watchdog_ms = 100;
  std::chrono::milliseconds response_timeout{200};
  std::chrono::milliseconds backoff_min{100};
  std::chrono::milliseconds backoff_max{1000};  ///< devices on the vehicle's own network
  LinkClock clock;  ///< the link policy's clock (empty: steady); see link.hpp
};

/// What the board reports, in SI units.
struct MotorState {
  double left_speed_m_s = 0.0;
  double right_speed_m_s = 0.0;  ///< already un-mirrored: positive = forward
  std::int32_t left_counts = 0;
  std::int32_t right_counts = 0;  ///< un-mirrored like the speed
  double left_distance_m = 0.0;   ///< since the driver connected
  double right_distance_m = 0.0;
  std::uint16_t left_fault = 0;
  std::uint16_t right_fault = 0;
  std::vector<std::string> faults;  ///< names, "left: over-current", ...
  bool enabled = false;
  bool watchdog_tripped = false;
  bool emergency_stop = false;
  /// The connection the reading came over (1, 2, ...): distances start again at 0 with each.
  std::uint64_t connection = 0;
  std::chrono::steady_clock::time_point received;
};

/// The motor board driver over Modbus RTU or TCP (libmodbus): velocity mode, enable, wheel speeds
/// in m/s out as r/min, feedback and odometry in, faults by name, and the board's command watchdog
/// armed at start-up. Reconnects with backoff. Synchronous, one thread.
class MotorDriver {
 public:
  explicit MotorDriver(MotorConfig config);
  ~MotorDriver();
  MotorDriver(const MotorDriver&) = delete;
  MotorDriver& operator=(const MotorDriver&) = delete;

  /// Commands both wheels (m/s, positive forward). Returns false if the link is down.
  bool setWheelSpeeds(double left_m_s, double right_m_s);
  /// Reads the feedback registers (connecting first if needed).
  std::optional<MotorState> poll();
  bool enable();
  bool stop();
  bool emergencyStop();
  bool clearAlarm();
  void shutdown();

  LinkState state() const { return state_; }
  const std::string& lastError() const { return last_error_; }
  std::uint64_t connects() const { return connects_; }

 private:
  bool ensureConnected();
  bool writeControl(Control c);
  void fail(const std::string& why);

  MotorConfig config_;
  void* ctx_ = nullptr;  ///< modbus_t*, kept out of the header
  LinkState state_ = LinkState::Down;
  std::string last_error_;
  Backoff backoff_;
  std::chrono::steady_clock::time_point next_attempt_{};
  std::uint64_t connects_ = 0;
  bool have_origin_ = false;
  std::int32_t origin_left_ = 0, origin_right_ = 0;
};

}  // namespace agv::devices::motor
