#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "agv/devices/io/worker.hpp"
#include "agv/devices/motor/motor_driver.hpp"
#include "agv/devices/nav200/nav200_driver.hpp"
#include "agv/devices/sick/lms151_driver.hpp"

namespace agv::server {

/// The state of one device link as the loop sees it: the driver's state and its last error.
struct LinkReport {
  devices::LinkState state = devices::LinkState::Down;
  std::string error;
};

/// A vehicle's three device drivers, arranged so that the navigation loop never waits on a
/// device. Threaded (the default): each driver runs in a thread of its own, where connecting,
/// start-up sequences, replies in flight, Modbus response timeouts and reconnect backoff happen;
/// the loop takes what they produced from mailboxes and leaves its wheel command in one. A scan
/// is waited for on a condition variable (the loop's pace), never on a socket.
/// Synchronous (a lockstep simulation): the loop's own thread polls the drivers, with the waits
/// the lockstep clock asks for, so that a run replays alike; the world stands still meanwhile.
class VehicleIo {
 public:
  VehicleIo(devices::sick::Lms151Config lms151, devices::nav200::Nav200Config nav200, devices::motor::MotorConfig motor,
            bool threaded);
  ~VehicleIo();
  VehicleIo(const VehicleIo&) = delete;
  VehicleIo& operator=(const VehicleIo&) = delete;

  /// The next scan after the last one taken, waiting up to `wait` for it.
  std::optional<devices::sick::LaserScan> nextScan(std::chrono::milliseconds wait);
  /// A position fix that came since the last call. Synchronous: polls the NAV200 for up to `wait`
  /// (a request in flight is kept for the next call).
  std::optional<devices::nav200::Nav200Pose> takeFix(std::chrono::milliseconds wait);
  void setVehicleSpeed(double vx_m_s, double omega_rad_s);
  /// The wheel speeds wanted now; the motor thread writes each new command at once.
  void command(double left_m_s, double right_m_s);
  /// Motor feedback that came since the last call.
  std::optional<devices::motor::MotorState> takeFeedback();
  /// Clears the board's alarms (ClearAlarm, then Enable) and reads the feedback right after:
  /// what the board says then (its fault bits), or nullopt if the link failed.
  std::optional<devices::motor::MotorState> clearMotorAlarm();

  LinkReport lms151() const;
  LinkReport nav200() const;
  LinkReport motor() const;
  /// Stops the wheels, ends the threads, closes the links.
  void shutdown();

 private:
  void runLaser(const std::stop_token& stop);
  void runPositioning(const std::stop_token& stop);
  void runMotor(const std::stop_token& stop);

  devices::sick::Lms151Driver lms_;
  devices::nav200::Nav200Driver nav_;
  devices::motor::MotorDriver motor_;
  const bool threaded_;

  mutable std::mutex mutex_;
  std::condition_variable scan_ready_;
  std::condition_variable_any motor_wake_;  ///< the motor worker's wait; it ends on stop too
  bool stopping_ = false;                   ///< ends the callers' waits (nextScan, clearMotorAlarm)
  std::optional<devices::sick::LaserScan> scan_;
  std::optional<devices::nav200::Nav200Pose> fix_;
  std::optional<devices::motor::MotorState> feedback_;
  LinkReport lms_link_, nav_link_, motor_link_;
  double vx_ = 0.0, omega_ = 0.0;
  std::optional<std::pair<double, double>> wheel_command_;  ///< not yet written
  std::chrono::steady_clock::time_point last_command_{};
  int clear_alarm_requests_ = 0, clear_alarm_done_ = 0;
  std::optional<devices::motor::MotorState> clear_alarm_result_;
  std::condition_variable alarm_cleared_;
  /// "lms151 io", "nav200 io", "motor io"; last, so they stop before the state they use goes.
  devices::io::Worker laser_worker_, positioning_worker_, motor_worker_;
};

}  // namespace agv::server
